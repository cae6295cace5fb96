# cnn=tuned with the alternative objective: the templates trained with a readout that
# predicts DRF from (pattern, action) (neffer.tuning.ReadoutObjective; docs/tuning.md).
defaults:
  - base_cnn
  - _self_

templates: tuned
feature: tanh
tuning:
  objective: readout
