# @package _global_
# Eq. (1) obstacle gamma doubled (y = 0.05 at half the range).
world:
  scaling:
    obstacle: 0.075
    target: 0.015
    orientation: 0.03333333333333333
