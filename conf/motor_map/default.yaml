# The motor map of §2.3: neffer.motor_map.MotorMap defaults (docs/learners.md says why).
defaults:
  - base_motor_map
  - _self_
