# @package _global_
# Explorative step of 10 px (the world's max_forward).
reflexes:
  explore_forward: 10.0
