# @package _global_
# The paper's navigator: the map acts wherever no US is sensed, learns turn and step, symmetric afferent map.
defaults:
  - override /navigation: paper
