"""What the motor map reads of a settled pattern: the feature ``v`` of §2.3 (eq. (7)'s input).

The paper's motor map reads the settled first-layer *output* ``y1`` (Fig. 1). At the hand-set
templates the first layer settles saturated, every output exactly +-1, so a loss on ``y1`` has
zero gradient with respect to the templates: gradient tuning (``neffer.tuning``) cannot use it.
The registry :data:`FEATURES` names the choices; the comparison of hand-set and tuned templates
runs both arms on the same feature, so that only the templates differ.

- ``"output"``: ``y1 = clamp(x1, -1, 1)``, (B, N^2): the paper's pattern (default);
- ``"state"``: the settled state of both layers ``x* = (x1, x2)``, (B, 2 N^2): differentiable
  wherever the settle is (saturated cells' states move with the templates);
- ``"tanh"``: ``tanh(x*)`` of both layers, (B, 2 N^2): the state squashed into (-1, 1), never
  flat, so that no cell dominates the motor map's distances.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from neffer._checks import check_one_of
from neffer.perception.settled import Settled

__all__ = ["FEATURES", "feature_dim", "pattern_feature"]


def _output(s: Settled) -> torch.Tensor:
    return s.output[:, 0].reshape(s.output.shape[0], -1)


def _state(s: Settled) -> torch.Tensor:
    return s.state.reshape(s.state.shape[0], -1)


def _tanh(s: Settled) -> torch.Tensor:
    return torch.tanh(_state(s))


FEATURES: dict[str, tuple[Callable[[Settled], torch.Tensor], int]] = {
    "output": (_output, 1),
    "state": (_state, 2),
    "tanh": (_tanh, 2),
}
"""Feature name -> (function of a :class:`Settled`, layers it reads)."""


def _check(name: str) -> None:
    check_one_of("perception", "feature", name, tuple(FEATURES))


def feature_dim(name: str, size: int) -> int:
    """Width of feature ``name`` on a ``size`` x ``size`` grid (N^2 or 2 N^2)."""
    _check(name)
    return FEATURES[name][1] * size * size


def pattern_feature(settled: Settled, name: str = "output") -> torch.Tensor:
    """The feature ``name`` of a batch of settled patterns, (B, feature_dim), differentiable
    through the settle where the settle was (``settle(net, x0)`` with autograd on)."""
    _check(name)
    return FEATURES[name][0](settled)
