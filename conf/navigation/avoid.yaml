# @package _global_
# The avoiding navigator (docs/learners.md, "A learner that avoids obstacles"): the target
# navigator whose map also acts in the near zone (an obstacle ahead nearer than 30 px, the
# designed controller's veer range) and also learns from the actions that lowered the RF
# (motor_map.two_sided: the winner's output moves away from them). Chosen on the tuning seeds
# 0..3 (docs/ablations.md, "A learner that avoids obstacles").
defaults:
  - base_navigation@navigation
  - _self_

navigation:
  map_acts: target_near
  near_range: 30.0
  turn_only: true
  afferent: sided
motor_map:
  two_sided: true
