# A high-gain Turing set (perception=highgain): settles in t ~ 3 instead of ~15 (a 3-4x better
# ratio to dopri5 at batch 1 than the default in benchmarks/turing_sweep.py), but its patterns
# stay close to a threshold of the input (less spatial fusion than the default's extended
# Turing patterns, fewer of them; docs/perception.md).
defaults:
  - base_perception
  - _self_

eps: 6.0
s: 6.1
d2: 6.0
