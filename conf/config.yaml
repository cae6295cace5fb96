# neffer: `python -m neffer` (make run). Each config group mirrors a block of the paper and is
# backed by a structured config (neffer/config/schemas.py) whose defaults live in the block's
# code; the group files below name that schema and set only what differs from it.
defaults:
  - base_config
  - task: experiment      # experiment (the paper's, §3) | demo (perception demo)
  - cnn: handset          # where the templates come from
  - perception: default   # RD-CNN templates and settle (§2.2)
  - sensing: default      # sensor-like inputs of the demo (eq. (1) gammas: world.scaling)
  - world: default        # robot body, sensors, physics (§2.1)
  - reflexes: default     # unconditioned responses (§2.3)
  - arena: training       # the training layout (Fig. 3)
  - reward: default       # the learned reward function, eqs. (2)-(6)
  - motor_map: default    # the motor map (§2.3)
  - navigation: target    # where and how the map acts: target | paper (docs/learners.md)
  - designed: default     # the hand-designed controller, the ceiling row
  - protocol: default     # phases, evaluation, control, checkpoints (§3)
  - _self_

seed: 0          # an int, or a list of ints: one learner (and one control) per seed, in lockstep
resume: null     # a run directory: continue it from its last checkpoint, with its own overrides

hydra:
  help:
    app_name: neffer
    header: |
      python -m neffer [key=value ...]: the paper's experiment (task=experiment, the default) or
      the perception demo (task=demo), into outputs/<date_time>-<us>-<pid>/.
      resume=<run dir> continues an interrupted run with the overrides it was started with.
  job:
    chdir: false
  run:
    dir: ${neffer_run_dir:${resume}}   # outputs/<date_time>-<microseconds>-<pid>, or the resumed one
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
  callbacks:
    check:                             # builds every group before anything is written
      _target_: neffer.app.ConfigCheck
