"""What a settle returns: the settled patterns of a batch (``Settled``) and the error of a batch
that did not settle (``NotSettledError``).

The result types of ``neffer.perception.settle.settle``, in a module of their own so that what
reads a settled pattern (``features``, ``encoders``, a user's loss) imports the result and not
the solver, and the solver imports the model, one way.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


def unsettled_message(count: int, total: int, t_max: float, mode: str) -> str:
    """What ``settle`` says about samples not settled by ``t_max``, in ``on_unsettled`` mode
    ``"raise"`` (nothing is returned) or ``"warn"`` (their last state is returned)."""
    head = f"{count} of {total} samples did not settle by t_max={t_max:g}"
    if mode == "raise":
        return (f"{head}; raise t_max, or pass on_unsettled='warn' to keep their last state "
                f"(flagged converged=False)")
    return (f"{head}; their last state was kept (flagged converged=False): raise t_max to "
            f"settle them")


class NotSettledError(RuntimeError):
    """Raised by ``settle(..., on_unsettled="raise")`` when samples did not settle by t_max.

    Attributes: ``count`` (samples not settled), ``total`` (batch size), ``t_max``.
    """

    def __init__(self, count: int, total: int, t_max: float):
        self.count, self.total, self.t_max = count, total, t_max
        super().__init__(unsettled_message(count, total, t_max, "raise"))


@dataclass
class Settled:
    """The settled patterns of a batch.

    Attributes:
        state: (B, 2, N, N) settled state x (the equilibrium where ``converged``).
        output: (B, 2, N, N) settled output ``y = clamp(x, -1, 1)``; ``output[:, 0]`` is the
            first-layer pattern the motor map reads.
        time: (B,) time at which each sample stopped (``t_max`` where it did not settle).
        converged: (B,) bool, True where the settle criterion held.
        stable: (B,) bool where the settle was differentiable (autograd on, something
            requiring grad), else None: True where the sample settled to a *stable*
            equilibrium. Only these carry the equilibrium gradient; a settled but unstable
            one (the all-zero input is the uniform state, an exact equilibrium that the
            Turing templates destabilise) and an unsettled one get none from the
            ``implicit`` and ``adjoint`` modes, and a loss should leave both out (the
            ``unrolled`` mode differentiates the steps whatever they reached).
    """

    state: torch.Tensor
    output: torch.Tensor
    time: torch.Tensor
    converged: torch.Tensor
    stable: torch.Tensor | None = None

    @property
    def pattern(self) -> torch.Tensor:
        """(B, N, N) first-layer output: the perceptual state of §2.2."""
        return self.output[:, 0]
