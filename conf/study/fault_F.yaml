# @package _global_
# The front contact sensor is broken (never fires), section 7 of the paper's robustness argument.
world:
  broken_contacts: [F]
