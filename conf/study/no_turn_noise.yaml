# @package _global_
# Deterministic escape turns (the reflexes' code default).
reflexes:
  turn_noise: 0.0
