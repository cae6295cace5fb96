# @package _global_
# Training on the heldout_hard layout instead of the Fig. 3 approximation.
defaults:
  - override /arena: heldout_hard
