# The perception demo: settle sensor-like inputs and report the pattern vocabulary.
defaults:
  - base_demo
  - _self_
