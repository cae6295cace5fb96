# cnn=tuned with the Turing scalars tuned through the map of the Turing region
# (neffer.tuning.RegionScalars; docs/tuning.md): every step keeps a Turing template in a box
# about the hand-set one where every input settles, so no penalty is needed. The objective is
# cnn=tuned's (policy): the arms differ in the parametrisation only.
defaults:
  - base_cnn
  - _self_

templates: tuned
feature: tanh
tuning:
  parametrisation: region
