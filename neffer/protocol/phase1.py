"""The end of phase 1 (paper §2.3, §4): when the RF learning stops, and which sensors the
robot keeps for phase 2.

* **Stop criteria** (``protocol.phase1_stop``, :data:`STOP_RULES`). The paper ends phase 1
  "after a prefixed number of RF weight updates" (``"updates"``) and names "a more precise
  stop criterium" as future work. ``"stable"`` is one: phase 1 ends once the RF weights'
  signs and rank order (:func:`signature`) have not changed for ``phase1_stable_window``
  updates in a row (:class:`Stability`).
* **Pruning** (``protocol.prune_lowest`` and the study's ``prune_highest``,
  ``prune_random``; :data:`PRUNE_RULES`). The paper proposes "a pruning of the low-weighted
  high level sensors": after phase 1 the n CSs with the smallest ``|m_i|`` are pruned for
  phase 2 and the evaluation (:func:`choose_pruned`). The other two rules are the study's
  references: the largest weights, and a random draw.

Everything is batched over the robots; the state is tensors (checkpointed by the protocol).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

__all__ = ["PRUNE_RULES", "STOP_RULES", "Stability", "choose_pruned", "signature"]

STOP_RULES: tuple[str, ...] = ("updates", "stable")
"""Values of ``protocol.phase1_stop``: a fixed number of RF updates (the paper's), or stable
signs and rank order of the weights."""


def signature(m: torch.Tensor, tol: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The signs and the rank order of RF weights ``m`` (B, 9): ``(sign (B, 9) int64, order
    (B, 9) int64)``. A weight with ``|m_i| <= tol * max_j |m_j|`` counts as 0 (sign 0), so
    that weights too small to matter cannot change the signature by trading places; the order
    is the stable argsort of the weights so rounded."""
    scale = m.abs().amax(dim=1, keepdim=True)
    small = m.abs() <= tol * scale
    rounded = m.masked_fill(small, 0.0)
    return rounded.sign().to(torch.int64), torch.argsort(rounded, dim=1, stable=True)


class Stability:
    """Per robot, the number of RF updates in a row after which the weights' :func:`signature`
    has not changed (``streak``), for the ``"stable"`` stop criterion.

    ``update(m, updated)`` after each iteration: the robots ``updated`` (B,) bool whose
    weights a US just changed compare their signature with the one they hold; the same one
    adds 1 to the streak, another one becomes the held one with a streak of 0."""

    def __init__(self, batch_size: int, n_weights: int, tol: float) -> None:
        self.tol = tol
        self.sign = torch.zeros(batch_size, n_weights, dtype=torch.int64)
        self.order = torch.zeros(batch_size, n_weights, dtype=torch.int64)
        self.streak = torch.full((batch_size,), -1, dtype=torch.int64)  # -1: none held yet

    def update(self, m: torch.Tensor, updated: torch.Tensor) -> torch.Tensor:
        """Take the robots ``updated`` (B,) bool's new weights ``m`` (B, 9); returns the
        streaks (B,) int64."""
        if bool(updated.any()):
            sign, order = signature(m, self.tol)
            same = (sign == self.sign).all(dim=1) & (order == self.order).all(dim=1)
            same &= self.streak >= 0
            self.streak = torch.where(updated, torch.where(same, self.streak + 1, 0),
                                      self.streak)
            keep = ~updated[:, None]
            self.sign = torch.where(keep, self.sign, sign)
            self.order = torch.where(keep, self.order, order)
        return self.streak

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"sign": self.sign.clone(), "order": self.order.clone(),
                "streak": self.streak.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.sign, self.order = state["sign"].clone(), state["order"].clone()
        self.streak = state["streak"].clone()


def _by_magnitude(largest: bool) -> Callable[..., torch.Tensor]:
    def rank(m: torch.Tensor, kept: torch.Tensor, seeds: Sequence[int], draw: int
             ) -> torch.Tensor:
        # kept CSs first, by |m| (ties by index: the stable sort keeps CS order)
        key = m.abs().masked_fill(~kept, -np.inf if largest else np.inf)
        return torch.argsort(key, dim=1, descending=largest, stable=True)
    return rank


def _at_random(m: torch.Tensor, kept: torch.Tensor, seeds: Sequence[int], draw: int
               ) -> torch.Tensor:
    # a stream of its own per seed and draw: the run's other random numbers do not move
    rows = []
    for i, seed in enumerate(seeds):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(draw), 17]))
        key = rng.random(m.shape[1])
        key[~kept[i].numpy()] = np.inf
        rows.append(np.argsort(key, kind="stable"))
    return torch.from_numpy(np.stack(rows))


PRUNE_RULES: dict[str, Callable[..., torch.Tensor]] = {
    "lowest": _by_magnitude(largest=False),
    "highest": _by_magnitude(largest=True),
    "random": _at_random,
}
"""Pruning rule -> ``rank(m, kept, seeds, draw)``: per robot the CS indices (B, 9), the ones
to prune first at the front (kept CSs only before the pruned ones)."""


def choose_pruned(rule: str, n: int, m: torch.Tensor, pruned: torch.Tensor,
                  seeds: Sequence[int], draw: int = 0) -> torch.Tensor:
    """The pruned CSs (B, 9) bool after pruning ``n`` more per robot by ``rule`` (a key of
    :data:`PRUNE_RULES`) from the weights ``m`` (B, 9); ``pruned`` (B, 9) bool the CSs
    already pruned (they stay pruned and are not counted); ``seeds`` (B,) and ``draw`` seed
    the random rule."""
    if rule not in PRUNE_RULES:
        raise ValueError(f"pruning rule must be one of {tuple(PRUNE_RULES)}, got {rule!r}")
    kept = ~pruned
    if n > int(kept.sum(dim=1).min()):
        raise ValueError(f"cannot prune {n} more CSs: a robot has only "
                         f"{int(kept.sum(dim=1).min())} left")
    order = PRUNE_RULES[rule](m.detach().cpu(), kept.cpu(), seeds, draw)
    out = pruned.clone()
    if n > 0:
        out.scatter_(1, order[:, :n].to(out.device), True)
    return out
