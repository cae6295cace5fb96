# @package _global_
# The target navigator whose map also acts where an obstacle ahead (F, FL, FR) is sensed.
defaults:
  - override /navigation: target
navigation:
  map_acts: target_front
