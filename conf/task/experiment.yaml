# The paper's experiment (§3): two phases, frozen evaluation, reflex-only control.
defaults:
  - base_experiment
  - _self_
