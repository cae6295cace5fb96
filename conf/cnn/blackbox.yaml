# The comparison's black-box arm: Optuna (TPE) trials over the five Turing scalars during
# phase 2, one trial per cnn.blackbox.segment iterations, scored by the robot's mean RF; the
# best trial's templates are evaluated. Same feature as cnn=tuned (docs/tuning.md).
# Against hand-set templates, compare with cnn=handset cnn.feature=tanh: then the templates are
# the only difference (experiments/compare.py runs every arm so).
defaults:
  - base_cnn
  - _self_

templates: blackbox
feature: tanh
