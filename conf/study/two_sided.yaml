# @package _global_
# The target navigator whose map also moves its output away from actions with DRF < 0.
defaults:
  - override /navigation: target
motor_map:
  two_sided: true
