"""One world (paper §2.1, §3, Fig. 3): :class:`World`, a :class:`~neffer.world.WorldBatch` of
one robot without the batch dimension."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from neffer.world.batch import WorldBatch, _as_actions
from neffer.world.config import WorldConfig
from neffer.world.layout import Layout
from neffer.world.sensors import Reading, StepResult

__all__ = ["World"]


class World:
    """One world: the arena of ``layout`` with one robot (a :class:`WorldBatch` of size 1).

    ``World(layout, **config)``: ``layout`` is a dict / DictConfig / Layout or the name of a
    shipped arena (``conf/arena``); ``config`` holds :class:`WorldConfig` fields. Readings and
    results are the batched ones without the batch dimension; :meth:`state_dict` is the
    batch's (leading dimension 1).
    """

    def __init__(self, layout: Any, *, config: WorldConfig | None = None, **kwargs: Any) -> None:
        self._batch = WorldBatch([layout], config=config, **kwargs)

    @property
    def config(self) -> WorldConfig:
        """The :class:`WorldConfig` in use."""
        return self._batch.config

    @property
    def layout(self) -> Layout:
        """The validated layout."""
        return self._batch.layouts[0]

    @property
    def batch(self) -> WorldBatch:
        """The underlying batch of one (for code written against :class:`WorldBatch`)."""
        return self._batch

    @property
    def pose(self) -> tuple[float, float, float]:
        """The robot's (x, y, heading_deg), heading in [-180, 180)."""
        x, y, h = self._batch.poses[0].tolist()
        return x, y, h

    @property
    def enabled(self) -> torch.Tensor:
        """(T,) bool: which targets the target sensors can see."""
        return self._batch.enabled[0, : len(self.layout.targets)]

    @property
    def substep_px(self) -> float:
        """The largest move of any point of the robot within one physics substep, in px."""
        return float(self._batch.substep_px[0])

    def reset(self) -> None:
        """Robot back to the layout's start pose; all targets enabled."""
        self._batch.reset()

    def place_robot(self, x: float, y: float, heading_deg: float) -> None:
        """Put the robot at (x, y) with the heading; raises ``ValueError`` naming the argument
        if one is not a finite number, ``LayoutError`` if the robot would overlap an obstacle
        or leave the arena."""
        self._batch.place_robot(x, y, heading_deg, index=0)

    def sense(self) -> Reading:
        """All sensors (:class:`Reading` with shapes (S,), (S,), (), (), (), (S + 2,); S = 7
        for the paper's sensors)."""
        return self._batch.sense()[0]

    def step(self, u: Any) -> StepResult:
        """Apply one action ``u = (turn_deg, forward_px)``, shape (2,); returns the
        :class:`StepResult`. Raises ``ValueError`` if ``u`` is not numeric, of shape (2,) and
        finite."""
        return self._batch.step(_as_actions(u, (2,))[None])[0]

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The batch's :meth:`WorldBatch.state_dict`: ``poses`` (1, 3) float64, ``enabled``
        (1, T) bool, ``contact`` (1, S) bool."""
        return self._batch.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` (see :meth:`WorldBatch.load_state_dict`)."""
        self._batch.load_state_dict(state)
