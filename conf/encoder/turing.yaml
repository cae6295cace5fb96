# The paper's code (default): the settled Turing pattern's feature (cnn.feature), §2.3.
defaults:
  - base_encoder
  - _self_
