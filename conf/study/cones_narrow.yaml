# @package _global_
# Obstacle sensor cones of +-5 degrees instead of +-15.
world:
  cone_half_angle: 5.0
