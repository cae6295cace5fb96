# @package _global_
# The approach reflex turns 30% of the bearing per iteration instead of all of it.
reflexes:
  approach_gain: 0.3
