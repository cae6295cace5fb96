# @package _global_
# Appetitive US on proximity (the paper's), the literal eq. (4) window, approach_gain 0.3.
reward:
  appetitive: proximity
  include_us_reading: true
reflexes:
  approach_gain: 0.3
