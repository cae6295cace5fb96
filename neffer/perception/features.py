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

import numpy as np
import torch

from neffer.perception.rdcnn import Settled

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
    if name not in FEATURES:
        raise ValueError(f"feature must be one of {tuple(FEATURES)}, got {name!r}")


def feature_dim(name: str, size: int) -> int:
    """Width of feature ``name`` on a ``size`` x ``size`` grid (N^2 or 2 N^2)."""
    _check(name)
    return FEATURES[name][1] * size * size


def pattern_feature(settled: Settled, name: str = "output") -> torch.Tensor:
    """The feature ``name`` of a batch of settled patterns, (B, feature_dim), differentiable
    through the settle where the settle was (``RDCNN.settle`` with autograd on)."""
    _check(name)
    return FEATURES[name][0](settled)


_SELECTIONS: dict[str, str] = {"output": "output", "state": "state"}
"""Feature name -> the :class:`Settled` tensor whose leading ``feature_dim`` columns (of each
sample flattened) are the feature's values themselves, for the features that are such a
selection (no arithmetic)."""


def _feature_source(settled: Settled, name: str, output: np.ndarray | None = None
                    ) -> tuple[np.ndarray, int] | None:
    """For a selection feature (``_SELECTIONS``) of a settle without autograd: the numpy view
    (B, 2 N^2) of the tensor it selects from, and the feature's width (its leading columns);
    else None. ``output``: the numpy view of ``settled.output`` where the caller has it."""
    attr = _SELECTIONS.get(name)
    if attr is None:
        return None
    src = output if attr == "output" and output is not None else getattr(settled, attr).numpy()
    b, _, n, _ = src.shape
    return src.reshape(b, -1), FEATURES[name][1] * n * n


def _feature_array(settled: Settled, name: str) -> np.ndarray:
    """:func:`pattern_feature` of a settle without autograd as a float64 numpy array (B,
    feature_dim) (the loop's entry point): the same values, the cast to float64 exact; a
    selection feature by numpy views (at one robot the torch indexing and reshapes cost
    several times the copy), others through the tensor function."""
    source = _feature_source(settled, name)
    if source is not None:
        src, width = source
        return src[:, :width].astype(np.float64)
    return pattern_feature(settled, name).numpy().astype(np.float64)
