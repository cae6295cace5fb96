# @package world
# As front_pair, with the two extra front sensors aimed at +-22.5 degrees: with F and the
# corners, five cones fan over the front half.
sensors:
  FML: {place: [1.0, 0.5], aim: 22.5, cell: [0, 1], role: FL}
  FMR: {place: [1.0, -0.5], aim: -22.5, cell: [0, 3], role: FR}
contact_sectors: 16
