# @package _global_
# The turing code of an RD-CNN without diffusion (perception.d1 = d2 = 0): each cell's own dynamics, no spatial coupling.
defaults:
  - base_encoder@encoder
  - _self_

encoder:
  name: no_diffusion
perception:
  d1: 0.0
  d2: 0.0
