# @package _global_
# The target's CSs on both of their cells (the paper's afferent map), the target navigator otherwise.
defaults:
  - override /navigation: target
navigation:
  afferent: symmetric
