# Held-out layout, hard: two partition walls leave 60 px doorways (3 robot sides), convex
# polygons and circles make oblique surfaces, and the targets sit in pockets behind obstacles,
# so they are often in target-sensor range but not in a straight line. Never used for training.
defaults:
  - base_arena
  - _self_

name: heldout_hard
description: "640 x 480 px, partitions with doorways, 8 obstacles of all kinds, 4 targets"
size: [640, 480]
obstacles:
  - box: [0, 300, 200, 30]        # partition from the left wall
  - box: [260, 300, 380, 30]      # partition to the right wall (doorway x 200..260)
  - box: [300, 0, 30, 200]        # partition from the bottom wall (passage y 200..300)
  - polygon: [[420, 120], [520, 80], [560, 180], [460, 220]]
  - circle: [150, 160, 40]
  - circle: [500, 400, 30]
  - box: [120, 380, 60, 60]
  - polygon: [[40, 30], [120, 30], [80, 80]]
targets:
  - [40, 440]
  - [600, 440]
  - [600, 40]
  - [230, 40]
start: [80, 250, 0]
