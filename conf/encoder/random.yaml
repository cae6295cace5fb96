# A fixed random projection of the CS vector to the turing code's width, entries N(0, 1/C) from encoder.seed: no settle.
defaults:
  - base_encoder
  - _self_

name: random
