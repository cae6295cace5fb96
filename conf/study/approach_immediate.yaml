# @package _global_
# The approach reflex faces the target in one iteration (approach_gain 1, the code default).
reflexes:
  approach_gain: 1.0
