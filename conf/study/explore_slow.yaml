# @package _global_
# Explorative step of 4 px instead of 8.
reflexes:
  explore_forward: 4.0
