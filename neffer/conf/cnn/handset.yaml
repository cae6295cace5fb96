# The paper's hand-set Turing templates (the perception group's scalars), not tuned.
defaults:
  - base_cnn
  - _self_
