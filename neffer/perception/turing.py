"""The hand-set Turing templates of the RD-CNN and the check of the Turing conditions
(paper §2.2: a two-layer RD-CNN with parameters that generate Turing patterns).

In the linear region the two-layer CNN with these templates is the Turing system (Goras & Chua)

    dx1/dt = -x1 + (1 + mu + eps) y1 - s y2 + D1 lap(y1)
    dx2/dt = -x2 + s y1 + (1 + mu - eps) y2 + D2 lap(y2)

with ``lap`` the 5-point discrete Laplacian: ``turing_templates`` builds its 3x3 templates,
``turing_analysis`` checks the conditions under which diffusion destabilises the homogeneous
state into a spatial pattern.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

__all__ = ["TemplateError", "TuringParams", "DEFAULT_TURING", "turing_templates",
           "TuringReport", "turing_analysis"]

_LAPLACIAN = ((0.0, 1.0, 0.0), (1.0, -4.0, 1.0), (0.0, 1.0, 0.0))


class TemplateError(ValueError):
    """Templates or Turing parameters from which no valid RD-CNN can be built."""


@dataclass(frozen=True)
class TuringParams:
    """The five scalars of the Turing form: ``a11 = mu + eps``, ``a12 = -s``, ``a21 = s``,
    ``a22 = mu - eps`` (linear-region gains less 1) and the diffusion constants D1, D2."""

    mu: float = -0.1
    eps: float = 1.1
    s: float = 1.2
    d1: float = 0.1
    d2: float = 3.0


DEFAULT_TURING = TuringParams()
"""The documented defaults (docs/perception.md, chosen with benchmarks/turing_sweep.py): the
classic Goras-Chua regime mu=-0.1, eps=1.1, s=1.2, D1=0.1 with D2=3, the least stiff D2 of
that regime that keeps its spatially extended Turing patterns: ~1300 distinct first-layer
patterns from 2000 sensor-like inputs, all settled."""


def turing_templates(mu: float, eps: float, s: float, d1: float, d2: float,
                     dtype: torch.dtype | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The hand-set Turing templates of the equations above.

    Returns ``A`` (2, 2, 3, 3), ``A[i, j]`` from layer j to layer i: ``A11 = D1 lap`` plus
    ``1 + mu + eps`` at the centre, ``A22 = D2 lap`` plus ``1 + mu - eps``, ``A12 = -s`` and
    ``A21 = s`` at the centre; and ``z`` (2,), zero bias.

    Raises:
        TemplateError: a parameter is not a finite number, or a diffusion constant is < 0.
    """
    values = {"mu": mu, "eps": eps, "s": s, "d1": d1, "d2": d2}
    for name, v in values.items():
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TemplateError(f"Turing parameter {name} must be a finite number, got {v!r}")
    for name in ("d1", "d2"):
        if values[name] < 0:
            raise TemplateError(f"diffusion constant {name} must be >= 0, got {values[name]}")
    lap = torch.tensor(_LAPLACIAN, dtype=dtype)
    a = torch.zeros(2, 2, 3, 3, dtype=dtype)
    a[0, 0] = d1 * lap
    a[1, 1] = d2 * lap
    a[0, 0, 1, 1] += 1 + mu + eps
    a[1, 1, 1, 1] += 1 + mu - eps
    a[0, 1, 1, 1] = -s
    a[1, 0, 1, 1] = s
    return a, torch.zeros(2, dtype=dtype)


@dataclass
class TuringReport:
    """Result of ``turing_analysis``: the Turing conditions 1-5 and the unstable modes.

    ``conditions`` maps each condition's description to whether it holds;
    ``unstable_modes`` lists ``(m, n, k2, growth)`` for each grid mode
    ``k2 = 4 sin^2(m pi / 2N) + 4 sin^2(n pi / 2N)`` whose linear growth rate is positive.
    """

    conditions: dict[str, bool]
    unstable_modes: list[tuple[int, int, float, float]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True where all five conditions hold."""
        return all(self.conditions.values())

    def __str__(self) -> str:
        lines = [f"  {'ok ' if v else 'FAIL'} {k}" for k, v in self.conditions.items()]
        modes = ", ".join(f"({m},{n})" for m, n, _, _ in self.unstable_modes) or "none"
        return "Turing conditions:\n" + "\n".join(lines) + f"\n  unstable grid modes: {modes}"


def turing_analysis(mu: float, eps: float, s: float, d1: float, d2: float,
                    size: int = 5) -> TuringReport:
    """Check the Turing conditions 1-5 in the linear region and list the unstable
    grid modes of the ``size`` x ``size`` zero-flux grid.

    With ``a11 = mu + eps``, ``a22 = mu - eps`` and ``det = mu^2 - eps^2 + s^2``:
    (1) ``2 mu < 0``: the homogeneous state is stable without diffusion; (2) ``det > 0``;
    (3) ``D2 a11 + D1 a22 > 0``; (4) ``(D2 a11 + D1 a22)^2 > 4 D1 D2 det``: diffusion
    destabilises a band of wave numbers; (5) some grid mode lies in that band. The growth rate
    of mode ``k2`` is the largest real part of the eigenvalues of
    ``[[a11 - D1 k2, -s], [s, a22 - D2 k2]]``.
    """
    turing_templates(mu, eps, s, d1, d2)  # validates the numbers
    a11, a22, det = mu + eps, mu - eps, mu * mu - eps * eps + s * s
    h = d2 * a11 + d1 * a22
    modes = []
    for m in range(size):
        for n in range(size):
            if m == 0 and n == 0:
                continue
            k2 = (4 * math.sin(m * math.pi / (2 * size)) ** 2
                  + 4 * math.sin(n * math.pi / (2 * size)) ** 2)
            jac = torch.tensor([[a11 - d1 * k2, -s], [s, a22 - d2 * k2]], dtype=torch.float64)
            growth = float(torch.linalg.eigvals(jac).real.max())
            if growth > 0:
                modes.append((m, n, k2, growth))
    conditions = {
        "1. trace 2 mu < 0": 2 * mu < 0,
        "2. det = mu^2 - eps^2 + s^2 > 0": det > 0,
        "3. D2 a11 + D1 a22 > 0": h > 0,
        "4. (D2 a11 + D1 a22)^2 > 4 D1 D2 det": h * h > 4 * d1 * d2 * det,
        "5. a grid mode lies in the unstable band": bool(modes),
    }
    return TuringReport(conditions, modes)
