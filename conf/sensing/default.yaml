# The CSs the robot does without (pruned: []) and the perception demo's sensor-like inputs
# (neffer.sensing.sensor_like).
defaults:
  - base_sensing
  - _self_
