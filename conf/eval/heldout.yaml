# The named arenas only (training, heldout_easy, heldout_hard), each from 4 start poses.
defaults:
  - base_eval
  - _self_

name: heldout
starts: 4
layouts: 0
