# The RD-CNN's initial state x0 (the afferent map of Fig. 2b), flattened: no dynamics, no settle.
defaults:
  - base_encoder
  - _self_

name: afferent
