# Reflexes defaults (neffer/reflexes.py): the unconditioned responses of paper §2.3.
# Used as Reflexes.from_kwargs(**cfg.reflexes). Actions are [turn_deg, forward_px].
escape:
  F: [180.0, 6.0]    # hit in front: turn around, drive off
  FL: [-90.0, 6.0]   # front corners: turn 90 degrees away, drive
  FR: [90.0, 6.0]
  L: [-45.0, 6.0]    # sides: veer 45 degrees away
  R: [45.0, 6.0]
  BL: [-20.0, 8.0]   # back corners: veer slightly away, drive forward
  BR: [20.0, 8.0]
priority: [F, FL, FR, L, R, BL, BR]
approach_gain: 1.0
approach_max_turn: 90.0
approach_forward: 8.0
approach_align: 45.0
explore_forward: 8.0
turn_noise: 0.0
