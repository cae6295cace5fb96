# The full suite (the docs): the three named arenas and 16 procedural layouts per level (32 in
# all), each from 4 start poses: 140 episodes of 1000 iterations. The procedural seeds start at
# 2**31, above every seed that training on random layouts draws (0 .. 2**31 - 1).
defaults:
  - base_eval
  - _self_

name: full
starts: 4
layouts: 16
