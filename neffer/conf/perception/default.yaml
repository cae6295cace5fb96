# The RD-CNN of paper §2.2 (neffer.perception.RDCNN.from_turing): hand-set Turing templates.
# These defaults pass the Turing conditions and were chosen with benchmarks/turing_sweep.py
# (docs/perception.md says how).
mu: -0.1
eps: 1.1
s: 1.2
d1: 0.1
d2: 3.0
size: 5
settle:              # keyword arguments of RDCNN.settle
  t_max: 60.0        # time cap; a sample not settled by then is flagged
  dt_safety: 0.9     # fast-settle step as a fraction of the explicit stability bound
  method: fast       # "fast" or a torchdiffeq method name (dopri5, rk4, ...)
  on_unsettled: warn # warn | raise | ignore
  check_every: 16    # steps between two checks of the settle criterion
