# The target navigator (Navigation.target(), docs/learners.md): the map acts only where a target
# is sensed, learns the turn only (the step stays the explorative one), and the pattern shows
# the target's side (the sided afferent map). The default of the experiment; each choice is a
# departure from the paper, measured in docs/reproduction.md.
defaults:
  - base_navigation
  - _self_

map_acts: target
turn_only: true
afferent: sided
