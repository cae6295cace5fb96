# The paper's hand-set Turing templates (the perception group's scalars), not tuned; the motor
# map reads the first-layer output (the paper's pattern). For the comparison with cnn=tuned,
# run it on the same feature: cnn=handset cnn.feature=tanh.
defaults:
  - base_cnn
  - _self_
