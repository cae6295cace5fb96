# @package _global_
# Obstacle sensors reach 160 px (gammas follow the range).
world:
  obstacle_range: 160.0
