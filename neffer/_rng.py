"""One random stream per robot, so that a robot's run depends on its own seed only and not on
the batch it runs in (the loop draws every iteration's random numbers here)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch


class RobotRNG:
    """B ``torch.Generator`` streams, one per robot, seeded from ``seeds`` (B ints). Each call
    draws from every stream what it hands out: a draw-ahead buffer bought under 5% of a loop
    iteration (``benchmarks/bench_paths.py``, docs/performance.md), so the state is the
    generators' alone."""

    def __init__(self, seeds: Sequence[int]) -> None:
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ValueError("RobotRNG needs at least one seed")
        self.seeds = seeds
        self._gens = [torch.Generator().manual_seed(s) for s in seeds]

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, n: int) -> torch.Tensor:
        """(B, n) float64 uniform in [0, 1): row b the next n values of robot b's stream."""
        return torch.stack([torch.rand(n, generator=g, dtype=torch.float64)
                            for g in self._gens])

    def reseed(self, index: int, seed: int) -> None:
        """Restart robot ``index``'s stream from ``seed`` (a new episode of the environment);
        the other streams go on as they were."""
        if not 0 <= index < len(self._gens):
            raise IndexError(f"RobotRNG.reseed: index {index} out of range for "
                             f"{len(self._gens)} streams")
        self.seeds[index] = int(seed)
        self._gens[index].manual_seed(int(seed))

    def get_state(self) -> dict[str, Any]:
        """The streams' states (for a checkpoint)."""
        return {"generators": [g.get_state() for g in self._gens]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state saved by :meth:`get_state`. A state of an older version with values
        drawn ahead and not handed out (``ahead``) is refused: its streams cannot go back."""
        gens = state["generators"]
        if len(gens) != len(self._gens):
            raise ValueError(f"RobotRNG: {len(gens)} saved states for {len(self._gens)} robots")
        ahead = state.get("ahead")
        if ahead is not None and ahead.numel():
            raise ValueError("RobotRNG: the state holds values drawn ahead, a checkpoint of an "
                             "earlier neffer that drew its streams ahead; resume it with the "
                             "version that wrote it")
        for g, s in zip(self._gens, gens, strict=True):
            g.set_state(s)
