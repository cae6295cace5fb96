# @package world
# The paper's seven, with the front corners aimed straight ahead instead of at +-45 degrees.
sensors:
  FL: {aim: 0.0}
  FR: {aim: 0.0}
