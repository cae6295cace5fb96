"""One random stream per robot, so that a robot's run depends on its own seed only and not on
the batch it runs in (the loop draws every iteration's random numbers here)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

# Values drawn from each stream at once. ``torch.rand`` on a CPU generator gives the same
# sequence in one call of n values as in any split of it into smaller calls (tests/test_loop.py
# checks it), so drawing ahead is invisible in the numbers; it turns B small draws per
# iteration (~1.7 us each) into B draws every ~60 iterations of 3 values.
_CHUNK = 192


class RobotRNG:
    """B ``torch.Generator`` streams, one per robot, seeded from ``seeds`` (B ints), drawn
    ahead in chunks of ``_CHUNK`` values per stream."""

    def __init__(self, seeds: Sequence[int]) -> None:
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ValueError("RobotRNG needs at least one seed")
        self.seeds = seeds
        self._gens = [torch.Generator().manual_seed(s) for s in seeds]
        self._buf = np.empty((len(seeds), 0))  # (B, drawn ahead) float64
        self._pos = 0  # the first value of the buffer not yet handed out

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, n: int) -> torch.Tensor:
        """(B, n) float64 uniform in [0, 1): row b the next n values of robot b's stream (a
        read-only view)."""
        return torch.from_numpy(self._uniform_array(n))

    def _uniform_array(self, n: int) -> np.ndarray:
        """:meth:`uniform` as a numpy view (the loop's entry point)."""
        if self._pos + n > self._buf.shape[1]:
            size = max(_CHUNK, n)
            fresh = torch.stack([torch.rand(size, generator=g, dtype=torch.float64)
                                 for g in self._gens]).numpy()
            self._buf = np.concatenate([self._buf[:, self._pos:], fresh], axis=1)
            self._pos = 0
        out = self._buf[:, self._pos:self._pos + n]
        self._pos += n
        return out

    def get_state(self) -> dict[str, Any]:
        """The streams' states and the values drawn ahead but not handed out (for a
        checkpoint)."""
        return {"generators": [g.get_state() for g in self._gens],
                "ahead": torch.from_numpy(self._buf[:, self._pos:].copy())}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state saved by :meth:`get_state`."""
        gens, ahead = state["generators"], state["ahead"]
        if len(gens) != len(self._gens) or ahead.shape[0] != len(self._gens):
            raise ValueError(f"RobotRNG: {len(gens)} saved states for {len(self._gens)} robots")
        for g, s in zip(self._gens, gens, strict=True):
            g.set_state(s)
        self._buf, self._pos = ahead.numpy().copy(), 0
