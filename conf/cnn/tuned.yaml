# The hand-set templates tuned by gradient during phase 2 (neffer.tuning; docs/tuning.md).
# The motor map reads tanh of both layers' settled state: the first-layer output settles
# saturated and has no gradient. The gradient mode is perception.settle.grad
# (implicit | unrolled | adjoint); cnn.tuning.parametrisation=full tunes A and z.
# Against hand-set templates, compare with cnn=handset cnn.feature=tanh: then the templates are
# the only difference (experiments/compare.py runs every arm so).
defaults:
  - base_cnn
  - _self_

templates: tuned
feature: tanh
