"""The replay buffer of gradient tuning: what the motor map did in phase 2 and what it earned.

One entry per motor-map action that DRF rated (§2.3: the action chosen on pattern ``v(t)``,
rated by ``DRF(t+1)``, eq. (7)): the RD-CNN's initial state ``x0`` (so that the pattern can be
settled again with the current templates), the action ``u`` and ``drf``. A ring buffer of
``capacity`` entries, newest overwriting oldest; its tensors are buffers, so ``state_dict``
checkpoints it.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["ReplayBuffer"]


class ReplayBuffer(nn.Module):
    """``capacity`` entries of ``(x0 (2, N, N), u (2,), drf)``, float64.

    Buffers: ``x0`` (C, 2, N, N), ``u`` (C, 2), ``drf`` (C,), ``count`` (): entries ever
    pushed (the ring position is ``count % C``).
    """

    x0: torch.Tensor
    u: torch.Tensor
    drf: torch.Tensor
    count: torch.Tensor

    def __init__(self, capacity: int, size: int) -> None:
        super().__init__()
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"ReplayBuffer.capacity must be an int >= 1, got {capacity!r}")
        self.capacity = capacity
        f64 = torch.float64
        self.register_buffer("x0", torch.zeros(capacity, 2, size, size, dtype=f64))
        self.register_buffer("u", torch.zeros(capacity, 2, dtype=f64))
        self.register_buffer("drf", torch.zeros(capacity, dtype=f64))
        self.register_buffer("count", torch.zeros((), dtype=torch.int64))

    def __len__(self) -> int:
        return min(int(self.count), self.capacity)

    @torch.no_grad()
    def push(self, x0: torch.Tensor, u: torch.Tensor, drf: torch.Tensor) -> None:
        """Append ``k`` entries: ``x0`` (k, 2, N, N), ``u`` (k, 2), ``drf`` (k,)."""
        k = x0.shape[0]
        if x0.shape[1:] != self.x0.shape[1:] or u.shape != (k, 2) or drf.shape != (k,):
            cells = ", ".join(map(str, self.x0.shape[1:]))
            raise ValueError(f"ReplayBuffer.push: x0 must be (k, {cells}), u (k, 2), drf (k,); "
                             f"got {tuple(x0.shape)}, {tuple(u.shape)}, "
                             f"{tuple(drf.shape)}")
        if k == 0:
            return
        at = (int(self.count) + torch.arange(k)) % self.capacity
        self.x0[at] = x0.to(self.x0)
        self.u[at] = u.to(self.u)
        self.drf[at] = drf.to(self.drf)
        self.count += k

    def sample(self, n: int, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``n`` entries drawn uniformly with replacement (all of them, in order, when the
        buffer holds at most ``n``): ``(x0 (n, 2, N, N), u (n, 2), drf (n,))``."""
        size = len(self)
        if size == 0:
            raise ValueError("ReplayBuffer.sample: the buffer is empty")
        idx = (torch.arange(size) if size <= n
               else torch.randint(size, (n,), generator=generator))
        return self.x0[idx], self.u[idx], self.drf[idx]
