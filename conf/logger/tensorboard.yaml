# logger=tensorboard: the same metrics as TensorBoard event files, one TensorBoard run per robot
# under <run dir>/tensorboard/ (neffer.protocol.loggers.TensorBoardLogger); needs the extra
# `tb` (pip install 'neffer[tb]'). Watch a sweep with: tensorboard --logdir multirun/<dir>
defaults:
  - base_logger
  - _self_

name: tensorboard
