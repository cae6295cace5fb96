"""Gradient tuning of the RD-CNN's templates through the settled pattern (``cnn=tuned``).

One module per concept:

- ``parametrisation``: what is tuned, ``FullTemplates`` (A, z), ``TuringScalars``
  (mu, eps, s, D1, D2, kept Turing by a penalty) or ``RegionScalars`` (the same through the
  map of the Turing region: Turing by construction);
- ``objectives``: the losses, ``PolicyObjective`` (the motor map as a soft-winner policy,
  DRF-weighted likelihood of its actions; the default), ``ReadoutObjective`` (predict DRF)
  and ``ProbeObjective`` (keep what the navigator needs in the pattern, under noise);
- ``replay``: the ``ReplayBuffer`` of phase-2 motor-map actions;
- ``tuner``: the ``Tuner`` that steps the templates during phase 2, its ``TuningConfig``, and
  ``save_templates`` / ``load_templates`` (``templates.pt``);
- ``bank``: the ``TunerBank``, one tuner per learner of a lockstep run of several seeds, and
  the bank of their RD-CNNs;
- ``blackbox``: the comparison's black-box arm, ``BlackBoxTuner`` (Optuna trials over the
  Turing scalars during phase 2, same budget) and its ``BlackBoxConfig``.

The templates' outer search over whole protocol runs (``cnn=evolved``: CMA-ES, each candidate
scored by what robots learn with it) is ``neffer.evolution``, above this package: it composes
the protocol and the evaluation, which the tuners here sit below.
"""

from neffer.tuning.bank import TunerBank
from neffer.tuning.blackbox import BlackBoxConfig, BlackBoxTuner
from neffer.tuning.objectives import (
    OBJECTIVES,
    PolicyObjective,
    ProbeObjective,
    ReadoutObjective,
)
from neffer.tuning.parametrisation import (
    PARAMETRISATIONS,
    FullTemplates,
    RegionScalars,
    TuringScalars,
    unstable_modes,
)
from neffer.tuning.replay import ReplayBuffer
from neffer.tuning.tuner import (
    PolicyOptions,
    ProbeOptions,
    ReadoutOptions,
    Tuner,
    TuningConfig,
    load_templates,
    save_templates,
)

__all__ = [
    "BlackBoxConfig", "BlackBoxTuner", "OBJECTIVES", "PARAMETRISATIONS", "FullTemplates",
    "PolicyObjective", "PolicyOptions",
    "ProbeObjective", "ProbeOptions", "ReadoutObjective", "ReadoutOptions",
    "RegionScalars", "ReplayBuffer", "Tuner", "TunerBank", "TuningConfig",
    "TuringScalars", "load_templates", "save_templates", "unstable_modes",
]
