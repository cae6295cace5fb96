# The unconditioned responses of §2.3: neffer.reflexes.Reflexes defaults, except as set here.
defaults:
  - base_reflexes
  - _self_

# Escape turns are multiples of 45-90 degrees in an axis-aligned arena: without noise every
# robot falls into an exactly periodic path (docs/reproduction.md, "loops"). 30 degrees of
# uniform noise on escape turns breaks them.
turn_noise: 30.0
