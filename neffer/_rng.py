"""One random stream per robot, so that a robot's run depends on its own seed only and not on
the batch it runs in (the loop draws every iteration's random numbers here)."""

from __future__ import annotations

from collections.abc import Sequence

import torch


class RobotRNG:
    """B ``torch.Generator`` streams, one per robot, seeded from ``seeds`` (B ints)."""

    def __init__(self, seeds: Sequence[int]) -> None:
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ValueError("RobotRNG needs at least one seed")
        self.seeds = seeds
        self._gens = [torch.Generator().manual_seed(s) for s in seeds]

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, n: int) -> torch.Tensor:
        """(B, n) float64 uniform in [0, 1): row b from robot b's stream."""
        if len(self._gens) == 1:  # the same numbers without the stack (one robot's loop)
            return torch.rand((1, n), generator=self._gens[0], dtype=torch.float64)
        return torch.stack([torch.rand(n, generator=g, dtype=torch.float64) for g in self._gens])

    def get_state(self) -> list[torch.Tensor]:
        """The streams' states (for a checkpoint)."""
        return [g.get_state() for g in self._gens]

    def set_state(self, states: Sequence[torch.Tensor]) -> None:
        """Restore states saved by :meth:`get_state`."""
        if len(states) != len(self._gens):
            raise ValueError(f"RobotRNG: {len(states)} saved states for {len(self._gens)} robots")
        for g, s in zip(self._gens, states, strict=True):
            g.set_state(s)
