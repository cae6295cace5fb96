# Held-out layout, easy: open space, three well-separated obstacles of the three kinds, three
# targets away from everything. Never used for training.
defaults:
  - base_arena
  - _self_

name: heldout_easy
description: "open 640 x 480 px arena, 3 obstacles (box, circle, triangle), 3 targets"
size: [640, 480]
obstacles:
  - box: [280, 200, 80, 80]
  - circle: [140, 130, 30]
  - polygon: [[470, 300], [560, 300], [515, 370]]
targets:
  - [80, 400]
  - [560, 420]
  - [560, 80]
start: [320, 80, 90]
