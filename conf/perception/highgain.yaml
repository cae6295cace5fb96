# A high-gain Turing set (perception=highgain): settles in t ~ 3 instead of ~15, about 3x the
# default's speed-up over dopri5 at batch 1, but its patterns stay close to a threshold of the
# input (less spatial fusion than the default's extended Turing patterns; docs/perception.md).
mu: -0.1
eps: 6.0
s: 6.1
d1: 0.1
d2: 6.0
size: 5
settle:
  t_max: 60.0
  dt_safety: 0.9
  method: fast
  on_unsettled: warn
  check_every: 16
