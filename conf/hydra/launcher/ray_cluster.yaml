# The sweep on a running Ray cluster through Hydra's Ray launcher (extra `cluster`): start the
# cluster (`ray start --head` on the head node, `ray start --address=<head>:6379` on the
# others), then from a node of it:
#   RAY_USAGE_STATS_ENABLED=0 python -m neffer --multirun hydra/launcher=ray_cluster seed=0,1,2
# (`hydra/launcher=ray` alone starts a local Ray instance instead).
defaults:
  - ray

ray:
  init:
    address: auto
  remote:
    num_cpus: 1
