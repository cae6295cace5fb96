# neffer: `python -m neffer` (make run). Each config group mirrors a block of the paper and is
# backed by a structured config (neffer/config/schemas.py) whose defaults live in the block's
# code; the group files below name that schema and set only what differs from it.
defaults:
  - base_config
  - task: experiment      # experiment (the paper's, §3) | demo (perception demo)
  - cnn: handset          # where the templates come from
  - perception: default   # RD-CNN templates and settle (§2.2)
  - encoder: turing       # what the motor map reads: turing (the settled pattern) | afferent | cs | random | no_diffusion (after perception: it sets perception.d1, d2)
  - sensing: default      # sensor-like inputs of the demo (eq. (1) gammas: world.scaling)
  - world: default        # robot body, sensors, physics (§2.1)
  - reflexes: default     # unconditioned responses (§2.3)
  - arena: training       # the training layout (Fig. 3)
  - reward: default       # the learned reward function, eqs. (2)-(6)
  - motor_map: default    # the motor map (§2.3)
  - navigation: target    # where and how the map acts: target | paper | avoid (docs/learners.md)
  - designed: default     # the hand-designed controller, the ceiling row
  - protocol: default     # phases, evaluation, control, checkpoints (§3)
  - logger: csv           # where the metrics go: csv (metrics.csv) | tensorboard (event files)
  - eval: light           # the suite the trained robots are evaluated on: light | full | heldout | procedural | none
  - _self_

seed: 0          # an int, or a list of ints: one learner (and one control) per seed, in lockstep
resume: null     # a run directory: continue it from its last checkpoint, with its own overrides
threads: 1       # torch's intra-op threads: 1 suits a sweep whose jobs share the cores (docs/performance.md)
figures: true    # write the run's PNGs (false: only its data files, as the study scripts run it)

hydra:
  help:
    app_name: neffer
    # `python -m neffer --help`; ${neffer_options:<group>} lists the group's options in the
    # config search path (a --config-dir's too), * on the one this command line selects
    template: |
      python -m neffer [--multirun] [group=option ...] [key=value ...]     (or: neffer ...)

      neffer reimplements "Learning efference in CNNs for perception-based navigation control"
      in PyTorch: a simulated robot's sensor readings set the initial state of a reaction-
      diffusion CNN whose settled Turing pattern is its perceptual state; a motor map learns
      which action to take for each pattern, driven by a reward function the robot learns from
      its collisions and the targets it finds. task=experiment (the default) runs the paper's
      experiment (phase 1, phase 2, frozen evaluation on three arenas) beside a reflex-only
      control and a hand-designed controller, and says per arena whether learning paid;
      task=demo settles sensor-like inputs and shows the pattern vocabulary.

      == Config groups: group=option (* the option this command line selects) ==
        task           what runs
                       ${neffer_options:task}
        cnn            where the RD-CNN's templates come from: hand-set, gradient-tuned, Optuna, random
                       ${neffer_options:cnn}
        perception     the RD-CNN's Turing templates and its settle (§2.2)
                       ${neffer_options:perception}
        encoder        what the motor map reads: the settled pattern, or a code without it
                       ${neffer_options:encoder}
        sensing        the CSs the robot does without (pruned); the demo's sensor-like inputs
                       ${neffer_options:sensing}
        world          the robot's body, sensors (places, aims, cells) and physics (§2.1)
                       ${neffer_options:world}
        reflexes       the unconditioned responses to contacts and targets (§2.3)
                       ${neffer_options:reflexes}
        arena          the training layout (Fig. 3); your own: --config-dir DIR arena=NAME
                       ${neffer_options:arena}
        reward         the learned reward function, eqs. (2)-(6)
                       ${neffer_options:reward}
        motor_map      the motor map (§2.3)
                       ${neffer_options:motor_map}
        navigation     where and how the motor map acts (docs/learners.md)
                       ${neffer_options:navigation}
        designed       the hand-designed controller, the ceiling row
                       ${neffer_options:designed}
        protocol       phase lengths, evaluation arenas, control, logging, checkpoints (§3)
                       ${neffer_options:protocol}
        logger         where the metrics go: metrics.csv, or TensorBoard event files
                       ${neffer_options:logger}
        eval           the suite (layouts x start poses) the trained robots are evaluated on
                       ${neffer_options:eval}
        study          a variant of the study of what decides each claim, added: +study=NAME
                       ${neffer_options:study}
        hydra/launcher how a --multirun's jobs run (joblib: extra study; slurm, ray: cluster)
                       ${neffer_options:hydra/launcher}

      == Common overrides ==
        seed=3  seed=[0,1,2]             one seed, or several robots in lockstep in one run
        protocol.phase2_iterations=5000  any value, as key=value (--cfg job prints them all)
        navigation=paper cnn=tuned       an option of a group
        --multirun seed=0,1,2 cnn=handset,tuned cnn.feature=tanh
                                         a sweep: one job per combination (in parallel:
                                         hydra/launcher=joblib); cnn.feature=tanh makes
                                         the templates the only difference (cnn=tuned
                                         reads tanh, cnn=handset the output)
        logger=tensorboard               TensorBoard event files instead of metrics.csv
                                         (pip install 'neffer[tb]')
        --config-dir DIR arena=NAME      train on your own arena, DIR/arena/NAME.yaml (the
                                         format of conf/arena/*.yaml); evaluate on it with
                                         protocol.eval_arenas=[NAME]
        sensing.pruned=[BL,BR]           a robot without those CSs; protocol.prune_lowest=3:
                                         without the 3 lowest-weighted after phase 1
        world.sensors.FL.aim=0           where a sensor sits and looks (docs/world.md)
        world/sensors=front_pair         a sensor layout of conf/world/sensors (here two
                                         extra front sensors, nine in all)
        resume=RUN_DIR                   continue an interrupted run with its own overrides
        --cfg job                        print the composed config and exit
        --version                        neffer's version; --hydra-help: Hydra's own flags

      == Outputs ==
        a run        outputs/<date_time>-<us>-<pid>/: summary.json, metrics.csv (or
                     tensorboard/), rf_weights.png, trajectory.png, eval_<arena>.png,
                     evaluation.json and evaluation_paths.png (the eval suite; again on
                     another: python -m neffer.evaluate RUN_DIR eval=full), checkpoint.pt,
                     .hydra/ (the composed config and the overrides)
        --multirun   multirun/<date_time>/<job number>/, the same per job, and results.csv,
                     results.md: one row per job (python -m neffer.collect DIR makes them again)
        README.md    the whole story; docs/ the details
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
    collect:                           # a sweep's results.csv / results.md, one row per job
      _target_: neffer.collect.CollectSweep
