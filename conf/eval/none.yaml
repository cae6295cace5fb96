# No suite evaluation after training (the protocol's own per-arena evaluation still runs).
defaults:
  - base_eval
  - _self_

name: none
arenas: []
layouts: 0
