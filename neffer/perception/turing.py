"""The hand-set Turing templates of the RD-CNN and the check of the Turing conditions
(paper §2.2: a two-layer RD-CNN with parameters that generate Turing patterns).

In the linear region the two-layer CNN with these templates is the Turing system (Goras & Chua)

    dx1/dt = -x1 + (1 + mu + eps) y1 - s y2 + D1 lap(y1)
    dx2/dt = -x2 + s y1 + (1 + mu - eps) y2 + D2 lap(y2)

with ``lap`` the 5-point discrete Laplacian: ``turing_templates`` builds its 3x3 templates,
``turing_analysis`` checks the conditions under which diffusion destabilises the homogeneous
state into a spatial pattern, and ``region_scalars`` / ``TuringRegion`` map unconstrained
numbers onto templates that meet them (the Turing region, for training templates that stay
Turing templates).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

__all__ = ["TemplateError", "TuringParams", "DEFAULT_TURING", "turing_templates",
           "TuringReport", "turing_analysis", "SCALARS", "turing_form", "read_turing",
           "REGION_COORDINATES", "REGION_FACTORS", "region_scalars", "region_theta",
           "random_region_scalars", "TuringRegion"]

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

    def tensor(self, dtype: torch.dtype = torch.float64,
               device: torch.device | str | None = None) -> torch.Tensor:
        """The scalars as a (5,) tensor in the order of :data:`SCALARS`."""
        return torch.tensor([getattr(self, k) for k in SCALARS], dtype=dtype, device=device)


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


# ---------------------------------------------------------------------------- the region
SCALARS: tuple[str, ...] = ("mu", "eps", "s", "d1", "d2")
"""The order of the five scalars in a (..., 5) tensor of them."""


def turing_form(scalars: torch.Tensor) -> torch.Tensor:
    """The templates ``A`` (..., 2, 2, 3, 3) of ``scalars`` (..., 5) = (mu, eps, s, D1, D2),
    as :func:`turing_templates` builds them, differentiable in the scalars (``A`` is affine in
    them) and batched over the leading dimensions."""
    if scalars.shape[-1:] != (5,):
        raise ValueError(f"turing_form: scalars must have shape (..., 5) in the order "
                         f"{SCALARS}, got {tuple(scalars.shape)}")
    const, basis = _form_basis(scalars.dtype, scalars.device)
    return const + torch.tensordot(scalars, basis, dims=1)


@functools.lru_cache(maxsize=8)
def _form_basis(dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """``A = C + sum_k scalar_k B_k``: ``C`` (2, 2, 3, 3) and ``B`` (5, 2, 2, 3, 3), made once
    per dtype and device (a layer's forward builds its templates from them)."""
    const = turing_templates(0.0, 0.0, 0.0, 0.0, 0.0, dtype=dtype)[0]
    basis = torch.stack([turing_templates(*(float(i == k) for i in range(5)), dtype=dtype)[0]
                         - const for k in range(5)])
    return const.to(device), basis.to(device)


def read_turing(A: torch.Tensor, z: torch.Tensor | None = None,
                owner: str = "read_turing") -> TuringParams:
    """The five scalars of templates ``A`` (2, 2, 3, 3) of the Turing form (and ``z`` (2,),
    zero): ``D1 = A11[0, 1]``, ``D2 = A22[0, 1]``, ``s = A21`` centre, ``mu`` and ``eps`` from
    the centres of ``A11`` and ``A22``. Raises ``TemplateError`` naming ``owner`` and the first
    entry that is not of the form."""
    a = A.detach().to(torch.float64)
    d1, d2, s = float(a[0, 0, 0, 1]), float(a[1, 1, 0, 1]), float(a[1, 0, 1, 1])
    c11, c22 = float(a[0, 0, 1, 1]) + 4 * d1, float(a[1, 1, 1, 1]) + 4 * d2
    values = ((c11 + c22) / 2 - 1, (c11 - c22) / 2, s, d1, d2)
    if not all(math.isfinite(v) for v in values):
        raise TemplateError(f"{owner}: the templates are not finite")
    zz = torch.zeros(2, dtype=torch.float64) if z is None else z.detach().to(torch.float64)
    back = torch.cat([turing_form(torch.tensor(values, dtype=torch.float64)).flatten(),
                      torch.zeros(2, dtype=torch.float64)])
    here = torch.cat([a.flatten(), zz])
    if not torch.allclose(back, here, rtol=1e-9, atol=1e-12):
        k = int((back - here).abs().argmax())
        raise TemplateError(f"{owner} needs templates of the Turing form; entry {k} of "
                            f"(A.flatten(), z) is {float(here[k]):g}, the form gives "
                            f"{float(back[k]):g}")
    return TuringParams(*values)


def _ratio_bound(a11: torch.Tensor, a22: torch.Tensor, det: torch.Tensor) -> torch.Tensor:
    """The least D2 / D1 of conditions 3 and 4: the larger root ``r+`` of
    ``(r a11 + a22)^2 = 4 r det``."""
    return (2 * det - a11 * a22 + 2 * torch.sqrt(det * (det - a11 * a22))) / a11.square()


REGION_COORDINATES: tuple[str, ...] = ("-mu", "mu + eps", "det", "d1", "d2 / d1 - r+")
"""The five positive numbers the Turing region is spanned by (:func:`region_scalars`)."""

REGION_FACTORS: tuple[tuple[float, float], ...] = (
    (1 / 1.5, 1.5), (0.95, 1.5), (1 / 1.5, 1.5), (1 / 1.5, 1.5), (1 / 1.5, 1.5))
"""The box of the region about its reference, per coordinate of :data:`REGION_COORDINATES`:
the lowest and highest factor of the reference's value. A default chosen so that every
template in it settles: on a grid of 3 values per coordinate about the hand-set templates
(243 templates, 128 sensor-like inputs each) every input settles by t_max = 60 in this box,
while a box of factors 1/2 to 2 (``mu + eps`` 1 to 2) leaves inputs unsettled with 25 of its
243 templates and a box symmetric in ``mu + eps`` fails at a factor 1.3 already, in each case
where the activator's gain ``mu + eps`` is low and D1 raised (docs/tuning.md;
``benchmarks/turing_region.py`` measures it)."""


def _coordinates(p: torch.Tensor) -> torch.Tensor:
    """(..., 5) scalars -> (..., 5) coordinates of :data:`REGION_COORDINATES`."""
    mu, eps, s, d1, d2 = p.unbind(-1)
    a11, a22 = mu + eps, mu - eps
    det = mu * mu - eps * eps + s * s
    return torch.stack([-mu, a11, det, d1, d2 / d1 - _ratio_bound(a11, a22, det)], dim=-1)


def _scalars(q: torch.Tensor) -> torch.Tensor:
    """The inverse of :func:`_coordinates`."""
    m, a11, det, d1, excess = q.unbind(-1)
    mu = -m
    a22 = 2 * mu - a11
    d2 = d1 * (_ratio_bound(a11, a22, det) + excess)
    return torch.stack([mu, a11 - mu, torch.sqrt(det - a11 * a22), d1, d2], dim=-1)


def _box(reference: torch.Tensor, factors: Sequence[tuple[float, float]]
         ) -> tuple[torch.Tensor, torch.Tensor]:
    """(log lower bound, log upper bound) (5,) of the coordinates about ``reference``."""
    q = _coordinates(reference)
    if not bool((q > 0).all()):
        k = int((q <= 0).nonzero()[0])
        raise TemplateError(f"the Turing region's reference is outside the region: "
                            f"{REGION_COORDINATES[k]} = {float(q[k]):g} must be > 0 "
                            "(conditions 1-4, and the activator's gain mu + eps > 0)")
    f = torch.tensor(factors, dtype=q.dtype, device=q.device).log()  # (5, 2)
    return q.log() + f[:, 0], q.log() + f[:, 1]


def region_scalars(theta: torch.Tensor, reference: torch.Tensor,
                   factors: Sequence[tuple[float, float]] = REGION_FACTORS) -> torch.Tensor:
    """The map of the Turing region: unconstrained ``theta`` (..., 5) -> the scalars
    (..., 5) = (mu, eps, s, D1, D2) of a template that meets the Turing conditions 1-4
    (:func:`turing_analysis`) strictly and lies in a box about ``reference`` (5,) (scalars in
    the region), differentiably. The region is spanned by five positive coordinates
    (:data:`REGION_COORDINATES`):

    - ``-mu`` (condition 1: ``2 mu < 0``);
    - ``a11 = mu + eps``, the activator's own gain less 1 (and ``a22 = 2 mu - a11 < 0``);
    - ``det`` (condition 2), which with ``a11``, ``a22`` gives ``s = sqrt(det - a11 a22)``;
    - ``D1``;
    - ``D2 / D1 - r+``, with ``r+`` the least ratio of conditions 3 and 4 (they hold exactly
      for ``D2 / D1 > r+``).

    Coordinate ``k`` is ``q_k = ref_k exp(lo_k + (hi_k - lo_k) sigmoid(theta_k))`` with
    ``factors[k] = (exp lo_k, exp hi_k)`` (default :data:`REGION_FACTORS`): a log scale
    inside the box, so a step moves each by a fraction of itself and never out of it.
    Condition 5 (a grid mode in the unstable band) depends on the grid and is checked, not
    built in. :func:`region_theta` is the inverse."""
    if theta.shape[-1:] != (5,):
        raise ValueError(f"region_scalars: theta must have shape (..., 5), "
                         f"got {tuple(theta.shape)}")
    lo, hi = _box(reference.to(theta.dtype), factors)
    return _scalars(torch.exp(lo + (hi - lo) * torch.sigmoid(theta)))


def region_theta(scalars: torch.Tensor, reference: torch.Tensor,
                 factors: Sequence[tuple[float, float]] = REGION_FACTORS) -> torch.Tensor:
    """The inverse of :func:`region_scalars`: ``theta`` (..., 5) of Turing scalars (..., 5)
    strictly inside the box about ``reference``; raises ``TemplateError`` naming the
    coordinate that is not."""
    lo, hi = _box(reference.to(scalars.dtype), factors)
    q = _coordinates(scalars)
    frac = (q.log() - lo) / (hi - lo)
    inside = (q > 0) & (frac > 0) & (frac < 1)
    if not bool(inside.all()):
        k = int((~inside).reshape(-1, 5).any(0).nonzero()[0])
        raise TemplateError(f"region_theta: the scalars are outside the Turing region's box: "
                            f"{REGION_COORDINATES[k]} must lie strictly between "
                            f"{factors[k][0]:g} and {factors[k][1]:g} times the reference's")
    return torch.logit(frac)


def random_region_scalars(reference: torch.Tensor, generator: torch.Generator,
                          factors: Sequence[tuple[float, float]] = REGION_FACTORS
                          ) -> torch.Tensor:
    """Turing scalars (5,) drawn in the region's box about ``reference`` (5,): each coordinate
    log-uniform between its factors (``sigmoid(theta)`` uniform in (0, 1)), from
    ``generator``: random templates that meet conditions 1-4 and settle."""
    u = torch.rand(5, generator=generator, dtype=torch.float64).clamp(1e-6, 1 - 1e-6)
    return region_scalars(torch.logit(u), reference.to(torch.float64), factors)


class TuringRegion(torch.nn.Module):
    """The templates ``A`` (2, 2, 3, 3) of the Turing region about ``reference`` (the
    scalars of the templates it starts from) as a function of an unconstrained ``theta`` (5,):
    ``turing_form(region_scalars(theta, reference, factors))``. A parametrization in
    ``torch.nn.utils.parametrize``'s sense (``forward(theta) -> A``,
    ``right_inverse(A) -> theta``), so that a module's ``A`` trains inside the region:
    ``parametrize.register_parametrization(cnn, "A", TuringRegion(read_turing(cnn.A)))``
    (what ``TuringLayer(templates="region")`` does).

    Raises ``TemplateError`` where ``reference`` is outside the region or ``factors`` is not
    five pairs ``0 < lower < 1 < upper``."""

    def __init__(self, reference: TuringParams = DEFAULT_TURING,
                 factors: Sequence[tuple[float, float]] = REGION_FACTORS) -> None:
        super().__init__()
        factors = tuple((float(lo), float(hi)) for lo, hi in factors)
        if len(factors) != 5 or not all(0 < lo < 1 < hi and math.isfinite(hi)
                                        for lo, hi in factors):
            raise TemplateError(f"TuringRegion.factors must be 5 pairs (lower, upper) with "
                                f"0 < lower < 1 < upper, one per {REGION_COORDINATES}, "
                                f"got {factors}")
        self.factors = factors
        ref = reference.tensor()
        _box(ref, factors)  # refuses a reference outside the region
        self.register_buffer("reference", ref)

    def scalars(self, theta: torch.Tensor) -> torch.Tensor:
        """The Turing scalars (5,) of ``theta`` (5,)."""
        return region_scalars(theta, self.reference, self.factors)

    def forward(self, theta: torch.Tensor) -> torch.Tensor:
        """``A`` (2, 2, 3, 3) of ``theta`` (5,)."""
        return turing_form(self.scalars(theta))

    def theta(self, p: TuringParams) -> torch.Tensor:
        """``theta`` (5,), float64, of the scalars ``p`` inside the region."""
        return region_theta(p.tensor(), self.reference.double(), self.factors)

    def right_inverse(self, A: torch.Tensor) -> torch.Tensor:
        """``theta`` (5,) of templates ``A`` of the Turing form inside the region."""
        return self.theta(read_turing(A, owner="TuringRegion")).to(A)
