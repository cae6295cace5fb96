# @package _global_
# The target navigator: the map acts only where a target is sensed, turns only, sided afferent map.
defaults:
  - override /navigation: target
