# @package _global_
# Obstacle sensor cones of +-30 degrees.
world:
  cone_half_angle: 30.0
