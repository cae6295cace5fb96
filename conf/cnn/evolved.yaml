# Templates evolved for learnability (neffer.evolution; docs/comparison.md): CMA-ES over the
# five numbers of the Turing region about the hand-set templates, each candidate scored by
# what robots learn with it (phases 1 and 2 from scratch, then the frozen normalised score on
# procedural training layouts, apart from the evaluation suite's); the candidates of a
# generation learn as one lockstep batch, with common random numbers. Selected on validation
# layouts, then the run's seeds learn with the selected templates, in lockstep. The search's
# size and layouts: cnn.evolution (EvolutionConfig).
defaults:
  - base_cnn
  - _self_

templates: evolved
feature: tanh
