# Procedural layouts only: 16 per level (easy: 4 obstacles, hard: 9 obstacles 1.3x as large),
# each from 4 start poses; seeds from 2**31 on, never drawn by training.
defaults:
  - base_eval
  - _self_

name: procedural
starts: 4
arenas: []
layouts: 16
