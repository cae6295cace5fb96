# The hand-set Turing templates of §2.2 (neffer.perception.TuringParams defaults, chosen with
# benchmarks/turing_sweep.py; docs/perception.md) and the settle options.
defaults:
  - base_perception
  - _self_
