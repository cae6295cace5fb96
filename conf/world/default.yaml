# Robot body, sensors and physics: neffer.world.WorldConfig defaults (docs/world.md says why).
# The eq. (1) gammas follow the sensor ranges unless world.scaling sets them.
defaults:
  - base_world
  - _self_
