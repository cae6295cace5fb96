# @package _global_
# Eq. (1) obstacle gamma halved.
world:
  scaling:
    obstacle: 0.01875
    target: 0.015
    orientation: 0.03333333333333333
