# Gradient tuning with the arena-invariant objective (neffer.tuning.ProbeObjective;
# docs/tuning.md): the pattern keeps what the navigator acts on (the target's side and
# distance, the nearest obstacle's sector) and keeps it under 2% sensor noise (the basin
# term), through the map of the Turing region. Differs from cnn=tuned_region in the objective
# only.
defaults:
  - base_cnn
  - _self_

templates: tuned
feature: tanh
tuning:
  parametrisation: region
  objective: probe
