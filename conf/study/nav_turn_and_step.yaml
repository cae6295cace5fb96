# @package _global_
# The map learns both turn and step (the paper's), the target navigator otherwise.
defaults:
  - override /navigation: target
navigation:
  turn_only: false
