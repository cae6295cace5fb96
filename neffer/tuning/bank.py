"""The tuners of a lockstep batch: one tuner per learner, each tuning templates of its own.

A tuned run of several seeds (``cnn=tuned seed=[1000,1001,...]``) trains its learners side by
side in one batch, as the hand-set arm does; what keeps them apart is that each learner's
templates are its own. ``TunerBank(tuners, index)`` holds one :class:`~neffer.tuning.Tuner` or
:class:`~neffer.tuning.BlackBoxTuner` per learner (tuner ``i`` tunes its own RD-CNN from robot
``i``'s actions, seeded by that learner's seed), and :attr:`TunerBank.net`, the
:class:`~neffer.perception.TemplateBank` of their RD-CNNs that the batch perceives with
(``index``: the tuner whose templates each robot of the batch settles with; a learner's
control and designed robot perceive with their learner's). It has a tuner's interface
(``observe``, ``finish``, ``checkpoint``, ``restore``), so the protocol composes it as it
composes one tuner. Each tuner reads only its robot's row and writes only its own templates,
and the bank settles each net's rows alone, so every seed of a lockstep run tunes and learns
as the same seed run alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from neffer.perception import TemplateBank

__all__ = ["TEMPLATES_DIR", "TunerBank"]

TEMPLATES_DIR = "templates"
"""Where a run of several tuned seeds keeps each seed's final templates, ``seed<seed>.pt``
(``neffer.tuning.save_templates``); a run of one template set keeps them in
``templates.pt``."""


class TunerBank:
    """One tuner per learner of a lockstep batch, and the bank of their RD-CNNs.

    Args:
        tuners: the tuners, tuner ``i`` tuning robot ``i`` (its ``robot``) and its own
            ``net``.
        index: (B,) int, the tuner whose templates robot ``b`` of the batch perceives with.
    """

    def __init__(self, tuners: Sequence[Any], index: torch.Tensor | Sequence[int]) -> None:
        self.tuners = list(tuners)
        robots = [t.robot for t in self.tuners]
        if robots != list(range(len(self.tuners))):
            raise ValueError(f"TunerBank: tuner i must tune robot i (learners first), got "
                             f"robots {robots}")
        self.net = TemplateBank([t.net for t in self.tuners], index)

    def __len__(self) -> int:
        return len(self.tuners)

    def observe(self, it: Any, motor_map: Any) -> None:
        """Each tuner takes its robot's part of one loop :class:`~neffer.loop.Iteration`."""
        for t in self.tuners:
            t.observe(it, motor_map)

    def finish(self) -> None:
        """Phase 2 is over for every learner."""
        for t in self.tuners:
            t.finish()

    def describe(self) -> list[dict[str, Any]]:
        """Each tuner's method, in the learners' order."""
        return [t.describe() for t in self.tuners]

    def checkpoint(self) -> dict[str, Any]:
        """Every tuner's checkpoint, in the learners' order."""
        return {"tuners": [t.checkpoint() for t in self.tuners]}

    def restore(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`checkpoint` of a bank of as many tuners."""
        saved = state["tuners"]
        if len(saved) != len(self.tuners):
            raise ValueError(f"TunerBank.restore: the checkpoint holds {len(saved)} tuners, "
                             f"this bank {len(self.tuners)}")
        for t, s in zip(self.tuners, saved, strict=True):
            t.restore(s)
