# The comparison's null arm: Turing templates drawn from the run's seed, log-uniformly in the
# box of the Turing region about the hand-set ones (neffer.perception.turing.
# random_region_scalars: conditions 1-4 hold and every input settles), not tuned. Same
# feature as the tuned arms; each seed of a run draws its own.
defaults:
  - base_cnn
  - _self_

templates: random
feature: tanh
