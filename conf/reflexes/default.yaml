# The unconditioned responses of §2.3: neffer.reflexes.Reflexes defaults, except as set here.
# Both values below are choices of the experiment, each resting on a study (docs/reproduction.md).
defaults:
  - base_reflexes
  - _self_

# Escape turns are multiples of 45-90 degrees in an axis-aligned arena: without noise every
# robot falls into an exactly periodic path (study variant no_turn_noise: 32 cells visited
# and no target found in phase 1). 30 degrees of uniform noise on escape turns breaks it.
turn_noise: 30.0
# Chosen to make the claim |h| > |p| hold (study variants approach_immediate, approach_gradual):
# an approach that faces the target in one iteration moves the orientation reading inside the
# five-S window of eq. (4) far more than the distance reading, and |p| comes out ~3 |h|.
approach_gain: 0.5
