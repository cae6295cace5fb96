"""One random stream per robot, so that a robot's run depends on its own seed only and not on
the batch it runs in (the loop draws every iteration's random numbers here)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

# Values drawn from each stream at once. ``torch.rand`` on a CPU generator gives the same
# sequence in one call of n values as in any split of it into smaller calls (tests/test_loop.py
# checks it), so drawing ahead is invisible in the numbers; it turns B small draws per
# iteration into B draws every ~60 iterations of 3 values.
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
        self._buf = torch.empty(len(seeds), 0, dtype=torch.float64)  # drawn ahead
        self._pos = 0  # the first column of the buffer not yet handed out

    def __len__(self) -> int:
        return len(self._gens)

    def uniform(self, n: int) -> torch.Tensor:
        """(B, n) float64 uniform in [0, 1): row b the next n values of robot b's stream."""
        if self._pos + n > self._buf.shape[1]:
            fresh = torch.stack([torch.rand(max(_CHUNK, n), generator=g, dtype=torch.float64)
                                 for g in self._gens])
            self._buf = torch.cat([self._buf[:, self._pos:], fresh], dim=1)
            self._pos = 0
        out = self._buf[:, self._pos:self._pos + n]
        self._pos += n
        return out

    def reseed(self, index: int, seed: int) -> None:
        """Restart robot ``index``'s stream from ``seed`` (a new episode of the environment);
        the other streams go on as they were."""
        if not 0 <= index < len(self._gens):
            raise IndexError(f"RobotRNG.reseed: index {index} out of range for "
                             f"{len(self._gens)} streams")
        self.seeds[index] = int(seed)
        rows = list(self._buf[:, self._pos:].unbind(0))
        gen = self._gens[index].manual_seed(int(seed))
        # the values drawn ahead for this robot come from its new stream
        rows[index] = torch.rand(rows[index].shape[0], generator=gen, dtype=torch.float64)
        self._buf, self._pos = torch.stack(rows), 0

    def get_state(self) -> dict[str, Any]:
        """The streams' states and the values drawn ahead but not handed out (for a
        checkpoint)."""
        return {"generators": [g.get_state() for g in self._gens],
                "ahead": self._buf[:, self._pos:].clone()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state saved by :meth:`get_state`."""
        gens, ahead = state["generators"], state["ahead"]
        if len(gens) != len(self._gens) or ahead.shape[0] != len(self._gens):
            raise ValueError(f"RobotRNG: {len(gens)} saved states for {len(self._gens)} robots")
        for g, s in zip(self._gens, gens, strict=True):
            g.set_state(s)
        self._buf, self._pos = ahead.clone(), 0
