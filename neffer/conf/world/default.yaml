# WorldConfig defaults (neffer/world.py; docs/world.md says why). Lengths px, angles degrees.
# Used as World(layout, **cfg.world); every key is a WorldConfig field.
robot_side: 20.0
max_turn: 180.0
max_forward: 10.0
max_back: 10.0
obstacle_range: 80.0
cone_half_angle: 15.0
rays_per_cone: 5
target_range: 200.0
proximity_range: 40.0
found_radius: 12.0
contact_margin: 1.0
max_substep_px: 2.0
settle_substeps: 1
friction: 0.0
scaling:            # gammas of eq. (1): y = exp(-gamma * out); 0.05 at the edge of each range
  obstacle: 0.0375  # 3 / obstacle_range
  target: 0.015     # 3 / target_range
  orientation: 0.03333333333333333  # 3 / 90 degrees
