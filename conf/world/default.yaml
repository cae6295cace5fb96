# Robot body, sensors and physics: neffer.world.WorldConfig defaults (docs/world.md says why).
# The eq. (1) gammas follow the sensor ranges unless world.scaling sets them.
# world/sensors picks the obstacle sensors' layout (conf/world/sensors; docs/sensors.md).
defaults:
  - base_world
  - sensors: paper
  - _self_
