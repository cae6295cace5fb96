# neffer: the Hydra entry point (python -m neffer.app). Config groups mirror the paper's blocks.
# Until the paper's experiment lands, the app runs the perception demo: it settles a batch of
# sensor-like inputs on the RD-CNN and reports the pattern vocabulary.
defaults:
  - perception: default
  - sensing: default
  - world: default
  - reflexes: default
  - arena: training
  - _self_

seed: 0
demo:
  n_inputs: 2000     # sensor-like inputs to settle
  chunk: 250         # inputs per settle call (one progress-bar tick each)
  gallery: 24        # most frequent patterns drawn in patterns.png
  top: 10            # most frequent patterns listed on the console

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
