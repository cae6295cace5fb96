# The sweep on a Slurm cluster through Hydra's submitit launcher (extra `cluster`): one job per
# run of the sweep. Set partition (and account / qos where the cluster needs them) for yours:
#   python -m neffer --multirun hydra/launcher=slurm hydra.launcher.partition=<name> seed=0,1,2
# A run of the default experiment takes ~1 CPU-minute: one core and 4 GB are plenty.
defaults:
  - submitit_slurm

timeout_min: 30
cpus_per_task: 1
mem_gb: 4
tasks_per_node: 1
nodes: 1
partition: null
array_parallelism: 64
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
