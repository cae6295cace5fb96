# @package world
# The paper's seven and two extra front sensors, halfway between F and the front corners,
# aimed ahead, on the free cells of the first layer's front row. Their contacts escape as
# the corner beside them (role); 16 contact sectors give each its own.
sensors:
  FML: {place: [1.0, 0.5], aim: 0.0, cell: [0, 1], role: FL}
  FMR: {place: [1.0, -0.5], aim: 0.0, cell: [0, 3], role: FR}
contact_sectors: 16
