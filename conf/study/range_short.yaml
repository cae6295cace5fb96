# @package _global_
# Obstacle sensors reach 40 px instead of 80 (gammas follow the range).
world:
  obstacle_range: 40.0
