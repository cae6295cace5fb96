# The light suite (`make run`): the three named arenas and 2 procedural layouts per level,
# each from 2 start poses (14 episodes of 1000 iterations). neffer.evaluation.SuiteConfig.
defaults:
  - base_eval
  - _self_

name: light
