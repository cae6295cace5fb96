# The training environment of the paper (Fig. 3), approximated.
# The paper gives no coordinates; this keeps what the figure shows: a walled arena, several
# rectangular obstacles spread over it (walls count as obstacles too) and four targets in open
# areas, each reachable from at least two sides, whose 200 px distance-sensor regions overlap
# obstacles and each other while their 40 px proximity regions stay clear.
defaults:
  - base_arena
  - _self_

name: training
description: "Fig. 3 approximation: 640 x 480 px, 6 boxes, 4 targets"
size: [640, 480]
obstacles:
  - box: [120, 330, 120, 40]   # upper-left bar
  - box: [400, 340, 40, 140]   # upper-right pillar, joined to the top wall
  - box: [260, 180, 100, 80]   # central block
  - box: [80, 60, 40, 140]     # lower-left pillar
  - box: [440, 80, 140, 40]    # lower-right bar
  - box: [530, 220, 40, 60]    # right-hand block
targets:
  - [60, 420]
  - [580, 420]
  - [320, 60]
  - [470, 250]
start: [320, 300, 0]
