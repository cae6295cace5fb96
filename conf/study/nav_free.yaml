# @package _global_
# The map acts wherever no US is sensed (the paper's), the target navigator otherwise.
defaults:
  - override /navigation: target
navigation:
  map_acts: free
