"""The perception block (paper §2.2): a two-layer reaction-diffusion CNN that settles to a
Turing pattern.

The RD-CNN is the Chua-Yang CNN in its general space-invariant form (DESIGN.md §2)::

    dx/dt = -x + A * y + z,        y = clamp(x, -1, 1) = 0.5 (|x + 1| - |x - 1|)

on a two-layer N x N grid, with one 3x3 feedback template per layer pair (A11, A12, A21, A22)
and one bias per layer, zero-flux (Neumann) boundaries: the edge cell is copied into the ghost
cell. The hand-set Turing templates (Goras & Chua) are the instance

    dx1/dt = -x1 + (1 + mu + eps) y1 - s y2 + D1 lap(y1)
    dx2/dt = -x2 + s y1 + (1 + mu - eps) y2 + D2 lap(y2)

``RDCNN.forward(t, x)`` is the vector field, usable as is with ``torchdiffeq.odeint``;
``RDCNN.settle`` runs a batch of initial states to their settled patterns and makes the settled
state differentiable (see ``settle`` for the settle criterion and the three gradient modes).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "RDCNN", "Settled", "NotSettledError", "TemplateError", "TuringParams", "TuringReport",
    "DEFAULT_TURING", "turing_analysis", "turing_templates",
]

_LAPLACIAN = ((0.0, 1.0, 0.0), (1.0, -4.0, 1.0), (0.0, 1.0, 0.0))
_GRAD_MODES = ("implicit", "unrolled", "adjoint")
_BACKOFF = 0.15
# Above this batch the batched BLAS addmm of the torch loop beats the compiled per-sample loop
# (benchmarks/bench_settle.py measures both).
_NUMBA_MAX_BATCH = 64
_TORCHDIFFEQ_METHODS = ("dopri5", "dopri8", "bosh3", "fehlberg2", "adaptive_heun", "euler",
                        "midpoint", "heun2", "heun3", "rk4", "explicit_adams", "implicit_adams")


class TemplateError(ValueError):
    """Templates or Turing parameters from which no valid RD-CNN can be built."""


class NotSettledError(RuntimeError):
    """Raised by ``settle(..., on_unsettled="raise")`` when samples did not settle by t_max."""

    def __init__(self, count: int, total: int, t_max: float):
        self.count, self.total, self.t_max = count, total, t_max
        super().__init__(f"{count} of {total} samples did not settle by t_max={t_max:g}; raise "
                         f"t_max, or pass on_unsettled='warn' to keep their last state")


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
    """The hand-set Turing templates: ``A`` (2, 2, 3, 3) and ``z`` (2,) (zero bias)."""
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
    """Result of ``turing_analysis``: conditions 1-5 of DESIGN.md §2 and the unstable modes.

    ``unstable_modes`` lists ``(m, n, k2, growth)`` for each grid mode
    ``k2 = 4 sin^2(m pi / 2N) + 4 sin^2(n pi / 2N)`` whose linear growth rate is positive.
    """

    conditions: dict[str, bool]
    unstable_modes: list[tuple[int, int, float, float]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(self.conditions.values())

    def __str__(self) -> str:
        lines = [f"  {'ok ' if v else 'FAIL'} {k}" for k, v in self.conditions.items()]
        modes = ", ".join(f"({m},{n})" for m, n, _, _ in self.unstable_modes) or "none"
        return "Turing conditions:\n" + "\n".join(lines) + f"\n  unstable grid modes: {modes}"


def turing_analysis(mu: float, eps: float, s: float, d1: float, d2: float,
                    size: int = 5) -> TuringReport:
    """Check the Turing conditions 1-5 (DESIGN.md §2) in the linear region and list the unstable
    grid modes of the ``size`` x ``size`` zero-flux grid.

    With ``a11 = mu + eps``, ``a22 = mu - eps`` and ``det = mu^2 - eps^2 + s^2``:
    (1) ``2 mu < 0``: the homogeneous state is stable without diffusion; (2) ``det > 0``;
    (3) ``D2 a11 + D1 a22 > 0``; (4) ``(D2 a11 + D1 a22)^2 > 4 D1 D2 det``: diffusion
    destabilises a band of wave numbers; (5) some grid mode lies in that band.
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


@dataclass
class Settled:
    """The settled patterns of a batch.

    Attributes:
        state: (B, 2, N, N) settled state x (the equilibrium where ``converged``).
        output: (B, 2, N, N) settled output ``y = clamp(x, -1, 1)``; ``output[:, 0]`` is the
            first-layer pattern the motor map reads.
        time: (B,) time at which each sample stopped (``t_max`` where it did not settle).
        converged: (B,) bool, True where the settle criterion held.
    """

    state: torch.Tensor
    output: torch.Tensor
    time: torch.Tensor
    converged: torch.Tensor

    @property
    def pattern(self) -> torch.Tensor:
        """(B, N, N) first-layer output: the perceptual state of §2.2."""
        return self.output[:, 0]


class RDCNN(nn.Module):
    """The two-layer reaction-diffusion Chua-Yang CNN of §2.2 as a torch ODE module.

    Args:
        A: (2, 2, 3, 3) feedback templates, ``A[i, j]`` from layer j to layer i
            (None: the Turing templates of ``DEFAULT_TURING``).
        z: (2,) biases (None: zero).
        size: grid side N.

    ``A`` and ``z`` are ``nn.Parameter``s: gradient tuning trains them through ``settle``.
    """

    def __init__(self, A: torch.Tensor | None = None, z: torch.Tensor | None = None,
                 size: int = 5):
        super().__init__()
        if not isinstance(size, int) or isinstance(size, bool) or size < 2:
            raise TemplateError(f"size must be an int >= 2, got {size!r}")
        if A is None:
            p = DEFAULT_TURING
            A, z0 = turing_templates(p.mu, p.eps, p.s, p.d1, p.d2)
            z = z0 if z is None else z
        A = torch.as_tensor(A, dtype=torch.get_default_dtype()).detach().clone()
        z = (torch.zeros(2) if z is None else torch.as_tensor(z)).to(A.dtype).detach().clone()
        if A.shape != (2, 2, 3, 3):
            raise TemplateError(f"A must have shape (2, 2, 3, 3) (layer pairs x 3x3 template), "
                                f"got {tuple(A.shape)}")
        if z.shape != (2,):
            raise TemplateError(f"z must have shape (2,) (one bias per layer), "
                                f"got {tuple(z.shape)}")
        if not (torch.isfinite(A).all() and torch.isfinite(z).all()):
            raise TemplateError("templates A and bias z must be finite")
        self.size = size
        self._cache: dict = {}  # derived matrices, keyed on the parameters' version
        self.A = nn.Parameter(A)
        self.z = nn.Parameter(z)

    @classmethod
    def from_turing(cls, mu: float, eps: float, s: float, d1: float, d2: float,
                    size: int = 5) -> RDCNN:
        """The hand-set Turing templates of DESIGN.md §2 (no check of the Turing conditions:
        use ``turing_analysis`` for that)."""
        A, z = turing_templates(mu, eps, s, d1, d2)
        return cls(A, z, size=size)

    def extra_repr(self) -> str:
        return f"size={self.size}"

    # ----------------------------------------------------------------------------- vector field
    def forward(self, t: torch.Tensor | float, x: torch.Tensor) -> torch.Tensor:
        """The vector field ``dx/dt = -x + A * y + z``; ``x`` and the result are (B, 2, N, N)."""
        y = x.clamp(-1.0, 1.0)
        # Replicate padding is the zero-flux boundary: the ghost cell copies the edge cell.
        ay = F.conv2d(F.pad(y, (1, 1, 1, 1), mode="replicate"), self.A.to(x.dtype))
        return ay - x + self.z.to(x.dtype).view(1, 2, 1, 1)

    def operator(self, dtype: torch.dtype | None = None) -> torch.Tensor:
        """The template map as a dense (D, D) matrix ``MT``, D = 2 N^2, such that for flattened
        states ``A * y == y @ MT`` (built by applying ``forward``'s own convolution to the unit
        basis, so the two can never disagree). Differentiable in ``A``; without autograd the
        result is cached until ``A`` changes."""
        a = self.A if dtype is None else self.A.to(dtype)
        if torch.is_grad_enabled() and self.A.requires_grad:
            return self._build_operator(a)
        key = ("op", self.A._version, self.A.data_ptr(), a.dtype, a.device)
        if self._cache.get("op_key") != key:
            self._cache.update(op_key=key, op=self._build_operator(a.detach()))
        return self._cache["op"]

    def _flat(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """The flattened field's parts: ``MT`` (D, D) and the bias per cell ``z`` (D,)."""
        return self.operator(dtype), self.z.to(dtype).repeat_interleave(self.size * self.size)

    def _build_operator(self, a: torch.Tensor) -> torch.Tensor:
        d = 2 * self.size * self.size
        basis = torch.eye(d, dtype=a.dtype, device=a.device).view(d, 2, self.size, self.size)
        return F.conv2d(F.pad(basis, (1, 1, 1, 1), mode="replicate"), a).reshape(d, d)

    def stability_bound(self) -> float:
        """Largest step of the fast settle's SSP-RK3 scheme that keeps every decaying mode
        stable: the largest h with ``|R(h l)| <= 1``, ``R(q) = 1 + q + q^2/2 + q^3/6``, for all
        eigenvalues ``l`` of the linear-region Jacobian ``-I + MT^T`` with ``Re l < 0``, for
        ``l = -1`` (saturated cells) and for the most negative Gershgorin bound over all
        regions (partly saturated regions can be a little stiffer than the linear one)."""
        key = (self.A._version, self.A.data_ptr())
        if self._cache.get("bound_key") != key:
            with torch.no_grad():
                mt = self._build_operator(self.A.detach().to("cpu", torch.float64))
                jac = mt.T - torch.eye(mt.shape[0], dtype=mt.dtype)
                eig = torch.linalg.eigvals(jac)
                gersh = (jac.diagonal() - (jac.abs().sum(1) - jac.diagonal().abs())).min()
                lams = torch.cat([eig[eig.real < 0], torch.tensor([-1.0, min(float(gersh), -1.0)],
                                                                   dtype=eig.dtype)])
                bound = _rk3_bound(lams)
            self._cache.update(bound_key=key, bound=bound)
        return self._cache["bound"]

    # ---------------------------------------------------------------------------------- settle
    def settle(self, x0: torch.Tensor, *, dt: float | None = None, dt_safety: float = 0.9,
               t_max: float = 60.0, method: str = "fast", grad: str = "implicit",
               on_unsettled: str = "warn", check_every: int = 16, rtol: float = 1e-5,
               atol: float = 1e-7, check_interval: float = 0.25,
               grad_tol: float | None = None, kernel: str = "auto") -> Settled:
        """Run each initial state to its settled pattern.

        Args:
            x0: (B, 2, N, N) initial states (float32 or float64, finite), e.g. from
                ``neffer.sensing.afferent_map``.
            dt: step of the fast settle's explicit SSP-RK3 scheme (None: ``dt_safety`` times
                ``stability_bound()``); above the bound is an error.
            t_max: time cap; samples not settled by then are flagged in ``converged``.
            method: ``"fast"`` (the project's batched SSP-RK3 settle) or any
                torchdiffeq method name (``"dopri5"``, ...), integrated with ``rtol``/``atol``
                on a grid of spacing ``check_interval`` at which the criterion is checked.
            grad: how the settled state is made differentiable w.r.t. ``A``, ``z`` and ``x0``
                (only matters where autograd is on and something requires grad):
                ``"implicit"``: the implicit function theorem at the equilibrium,
                ``dx*/dtheta = -J^-1 df/dtheta``, one (D x D) solve per sample;
                ``"unrolled"``: backprop through the RK3 steps, which run on for
                ``2 ln(1/grad_tol)`` time units past the settle (None: 1e-4 in float32, 1e-8
                in float64) so that the state and its derivative reach the equilibrium's;
                ``"adjoint"``: the adjoint ODE of the equilibrium,
                ``da/dtau = J^T a + g``, integrated to its steady state with torchdiffeq's
                dopri5 (``torchdiffeq.odeint_adjoint`` through the trajectory is not offered:
                reconstructing this stiff, dissipative flow backwards in time is unstable,
                see docs/perception.md). All three give ``dL/dx0 = 0`` (unrolled: to about
                ``grad_tol``): a stable equilibrium does not move when x0 moves a little.
            on_unsettled: ``"warn"``, ``"raise"`` (``NotSettledError`` with the count) or
                ``"ignore"``.
            check_every: steps between two checks of the criterion.
            rtol, atol, check_interval: torchdiffeq tolerances and check grid (method != fast).
            grad_tol: tolerance of the unrolled and adjoint gradients (see ``grad``).
            kernel: the fast settle's inner loop: ``"torch"`` (batched tensor ops, any device,
                autograd), ``"numba"`` (the same steps compiled, CPU, no autograd through the
                steps) or ``"auto"``: numba for CPU batches up to 64 unless unrolling.

        Returns:
            ``Settled`` with state, output (B, 2, N, N), time (B,), converged (B,).

        Settle criterion, a certificate that the pattern cannot change any more: the clamp
        splits state space into regions (each cell saturated high, saturated low, or linear)
        and inside one region the field is affine, ``dx/dt = J x + b``, with the region's
        equilibrium ``x_e = x - J^-1 f(x)``. Let ``Jhat`` be J with its off-diagonal entries
        replaced by their magnitudes. If ``-Jhat`` is a nonsingular M-matrix
        (``w = (-Jhat)^-1 1 > 0``), the weighted distance ``|x(t) - x_e|_w``,
        ``|v|_w = max_i |v_i| / w_i``, never grows; if moreover the box
        ``x_e +- w |x - x_e|_w`` lies inside the region, the trajectory never leaves the region
        and converges to ``x_e``, which is returned as the settled state: the saturated cells'
        outputs are final and the linear cells' outputs are their limits. A state with
        ``dx/dt == 0`` exactly (the all-zero input) is an equilibrium and has settled too.
        """
        x0 = self._check_x0(x0)
        if kernel not in ("auto", "torch", "numba"):
            raise ValueError(f"kernel must be 'auto', 'torch' or 'numba', got {kernel!r}")
        if grad not in _GRAD_MODES:
            raise ValueError(f"grad must be one of {_GRAD_MODES}, got {grad!r}")
        if on_unsettled not in ("warn", "raise", "ignore"):
            raise ValueError(f"on_unsettled must be 'warn', 'raise' or 'ignore', "
                             f"got {on_unsettled!r}")
        if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
            raise ValueError(f"t_max must be a finite number > 0, got {t_max!r}")
        if not isinstance(check_every, int) or check_every < 1:
            raise ValueError(f"check_every must be an int >= 1, got {check_every!r}")
        bound = self.stability_bound()
        if dt is None:
            if not 0 < dt_safety <= 1:
                raise ValueError(f"dt_safety must be in (0, 1], got {dt_safety}")
            dt = dt_safety * bound
        elif not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= bound):
            raise ValueError(f"dt={dt!r} is outside (0, {bound:.4g}]: above the explicit "
                             f"stability bound of these templates the fast settle diverges")

        if grad_tol is None:
            grad_tol = 1e-4 if x0.dtype == torch.float32 else 1e-8
        tracking = torch.is_grad_enabled() and (
            x0.requires_grad or self.A.requires_grad or self.z.requires_grad)
        if method == "fast":
            with torch.set_grad_enabled(tracking and grad == "unrolled"):
                # ln(1/tol) for the state plus as much again for the transient's sensitivity,
                # which can exceed the state's distance to equilibrium by as much.
                horizon = 2 * math.log(1 / grad_tol) if (tracking and grad == "unrolled") else None
                if kernel == "auto":
                    kernel = "numba" if (x0.device.type == "cpu" and horizon is None
                                         and x0.shape[0] <= _NUMBA_MAX_BATCH) else "torch"
                elif kernel == "numba" and (x0.device.type != "cpu" or horizon is not None):
                    raise ValueError("kernel='numba' runs on CPU tensors without autograd "
                                     "through the steps (not with grad='unrolled')")
                state, time, conv = _fast_settle(self, x0, dt, t_max, check_every, horizon,
                                                 kernel)
        elif method in _TORCHDIFFEQ_METHODS:
            if tracking and grad == "unrolled":
                raise ValueError("grad='unrolled' backpropagates through the fast settle's steps:"
                                 " use method='fast' with it")
            with torch.no_grad():
                state, time, conv = _odeint_settle(self, x0, method, t_max, rtol, atol,
                                                   check_interval, dt)
        else:
            raise ValueError(f"method must be 'fast' or a torchdiffeq method "
                             f"{_TORCHDIFFEQ_METHODS}, got {method!r}")

        if tracking and grad != "unrolled":
            state = _attach_equilibrium_grad(self, x0, state, conv, grad, grad_tol)

        n_bad = int((~conv).sum())
        if n_bad:
            if on_unsettled == "raise":
                raise NotSettledError(n_bad, len(conv), t_max)
            if on_unsettled == "warn":
                warnings.warn(str(NotSettledError(n_bad, len(conv), t_max)), stacklevel=2)
        state = state.reshape(x0.shape)
        return Settled(state, state.clamp(-1.0, 1.0), time, conv)

    def _check_x0(self, x0: torch.Tensor) -> torch.Tensor:
        if not isinstance(x0, torch.Tensor):
            raise TypeError(f"x0 must be a torch.Tensor of shape (B, 2, {self.size}, "
                            f"{self.size}), got {type(x0).__name__}")
        if x0.dtype not in (torch.float32, torch.float64):
            raise TypeError(f"x0 must be float32 or float64, got {x0.dtype}")
        n = self.size
        if x0.dim() != 4 or x0.shape[1:] != (2, n, n) or x0.shape[0] == 0:
            raise ValueError(f"x0 must have shape (B, 2, {n}, {n}) with B >= 1 (this CNN has "
                             f"size={n}), got {tuple(x0.shape)}")
        if not torch.isfinite(x0).all():
            raise ValueError("x0 contains non-finite values (NaN or inf)")
        return x0


# ------------------------------------------------------------------------ settle machinery
def _rk3_bound(lams: torch.Tensor) -> float:
    """Largest h such that ``|R(h' l)| <= 1`` for every h' <= h and every eigenvalue in
    ``lams`` (complex), for the stability polynomial of 3-stage 3rd-order Runge-Kutta."""
    h = torch.logspace(-5, math.log10(3.0 / float(lams.abs().min())), 4000, dtype=torch.float64)
    q = h.unsqueeze(1) * lams.unsqueeze(0)
    unstable = ((1 + q + q * q / 2 + q * q * q / 6).abs() > 1 + 1e-12).any(1)
    first = int(unstable.to(torch.int8).argmax()) if bool(unstable.any()) else len(h)
    return float(h[first - 1]) if first > 0 else 0.0


def _field_flat(x: torch.Tensor, mt: torch.Tensor, zf: torch.Tensor) -> torch.Tensor:
    """(b, D) flattened vector field ``-x + y @ MT + z``."""
    return torch.addmm(zf, x.clamp(-1.0, 1.0), mt) - x


def _region(x: torch.Tensor) -> torch.Tensor:
    """(b, D) int8 region code: +1 saturated high, -1 saturated low, 0 linear."""
    return (x >= 1).to(torch.int8) - (x <= -1).to(torch.int8)


def _region_jacobian(mt: torch.Tensor, region: torch.Tensor) -> torch.Tensor:
    """(b, D, D) Jacobian of the affine field in each region: ``-I + MT^T diag(linear)``."""
    lin = (region == 0).to(mt.dtype)
    eye = torch.eye(mt.shape[0], dtype=mt.dtype, device=mt.device)
    return mt.T.unsqueeze(0) * lin.unsqueeze(1) - eye


def _certify(x: torch.Tensor, region: torch.Tensor, mt: torch.Tensor,
             zf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The settle certificate of ``RDCNN.settle`` for (b, D) states in the given regions.

    Returns ``ok`` (b,) bool and ``x_e`` (b, D), the region equilibria.
    """
    b, d = x.shape
    f = _field_flat(x, mt, zf)
    jac = _region_jacobian(mt, region)
    eye = torch.eye(d, dtype=x.dtype, device=x.device)
    # -Jhat: the negated Metzler majorant of J (off-diagonal entries replaced by magnitudes).
    neg_jhat = -(jac.abs() * (1 - eye) + jac * eye)
    sol, info = torch.linalg.solve_ex(torch.cat([jac, neg_jhat]),
                                      torch.cat([f, torch.ones_like(f)]).unsqueeze(-1))
    sol = sol.squeeze(-1)
    x_e, w = x - sol[:b], sol[b:]
    # w > 0 makes -Jhat a nonsingular M-matrix (and rules out a failed solve, which gives
    # garbage or non-finite values with info != 0).
    valid = (info.view(2, b) == 0).all(0) & (w > 0).all(1) & torch.isfinite(x_e).all(1)
    # Distance of each cell's equilibrium to the border of its region: the box x_e +- w r,
    # r = |x - x_e|_w, must fit inside it.
    margin = torch.where(region == 0, 1 - x_e.abs(), x_e * region - 1)
    r = ((x - x_e).abs() / w).amax(1, keepdim=True)
    ok = valid & (w * r <= margin).all(1)
    exact = (f == 0).all(1)  # an exact equilibrium (e.g. the zero input) cannot move
    return ok | exact, torch.where(exact.unsqueeze(1), x, x_e)


class _Tracker:
    """Bookkeeping of a batch that settles sample by sample: the active subset shrinks as
    samples settle, so late steps only pay for the slow samples; certificates (a D x D solve
    each) are tried on a schedule, not at every check.

    With ``horizon`` (grad="unrolled") a certified sample is not replaced by its equilibrium
    but integrated on for ``horizon`` more time units, so that the state and its derivative,
    which contract towards the equilibrium's at rate >= 1, are the equilibrium's to within
    ``exp(-horizon)`` of the transient's sensitivity."""

    def __init__(self, x: torch.Tensor, t_max: float, mt: torch.Tensor, zf: torch.Tensor,
                 horizon: float | None = None):
        b = x.shape[0]
        self.t_max = t_max  # certificates count up to here; unrolled samples then run on
        self.mt, self.zf = mt.detach(), zf.detach()
        # The gate's constants (see check): cells whose self-gain rules a certificate out
        # while linear, and whether the zero state is an equilibrium.
        self.gain_ge1 = self.mt.diagonal() >= 1
        self.zero_settles = not bool(self.zf.any())
        self.idx = torch.arange(b, device=x.device)
        self.rows: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.time = torch.full((b,), float(t_max), dtype=x.dtype, device=x.device)
        self.conv = torch.zeros(b, dtype=torch.bool, device=x.device)
        self.next_try = torch.zeros(b, dtype=x.dtype, device=x.device)
        self.release = torch.full((b,), math.inf, dtype=x.dtype, device=x.device)
        self.horizon = horizon
        self.prev: torch.Tensor | None = None
        self.earliest = 0.0

    def check(self, x: torch.Tensor, t: float,
              gate: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
              certify=None) -> torch.Tensor:
        """Finalise the samples of ``x`` (the active ones) that settled; return the rest.
        ``gate`` = (region, same, hopeless) and ``certify`` come from the compiled kernel
        when it runs the loop (default: computed here, ``_certify``)."""
        if t < self.earliest:
            return x
        done, values = [], []
        # A certified trajectory never leaves its region, so a sample whose region changed
        # since the last check cannot be certified yet: the region test gates the solve.
        # A nonsingular M-matrix has a positive diagonal: a linear cell with a self-gain
        # MT_ii >= 1 (every linear first-layer cell of the Turing templates) rules the
        # certificate out without a solve too. Only the zero state (an equilibrium when z = 0,
        # e.g. an input that sensed nothing) can then still have settled.
        if gate is None:
            region = _region(x.detach())
            same = (region == self.prev).all(1) if self.prev is not None else None
            if same is not None:
                hopeless = ((region == 0) & self.gain_ge1).any(1)
                if self.zero_settles:
                    hopeless &= (x.detach() != 0).any(1)
        else:
            region, same, hopeless = gate
            same = same if self.prev is not None else None
        self.prev = region
        cand = (same & ~hopeless & (self.next_try <= t)).nonzero().squeeze(1) \
            if same is not None and t <= self.t_max else None
        if cand is not None and cand.numel():
            with torch.no_grad():
                ok, x_e = (certify or _certify)(x.detach()[cand], region[cand], self.mt,
                                                self.zf)
            # A failed try mostly means the region's equilibrium lies outside it (the region
            # must still change): back off by a fraction of t; detection is late by at most that.
            self.next_try[cand] = t + _BACKOFF * t
            good = cand[ok]
            self.time[self.idx[good]] = t
            self.conv[self.idx[good]] = True
            if self.horizon is None:
                done.append(good)
                values.append(x_e[ok])
            else:
                self.release[good] = t + self.horizon
                self.next_try[good] = math.inf
        if self.horizon is not None:
            due = (self.release <= t).nonzero().squeeze(1)
            done.append(due)
            values.append(x[due])
        done = torch.cat(done) if done else None
        if done is not None and done.numel():
            self.rows.append((self.idx[done], torch.cat(values)))
            keep = torch.ones(x.shape[0], dtype=torch.bool, device=x.device)
            keep[done] = False
            self.idx, x, self.prev = self.idx[keep], x[keep], self.prev[keep]
            self.next_try, self.release = self.next_try[keep], self.release[keep]
        self.earliest = (float(torch.minimum(self.next_try, self.release).min())
                         if x.shape[0] else math.inf)
        return x

    def finished(self, t: float) -> bool:
        """Past t_max with no certified sample still running on: nothing can change."""
        return t >= self.t_max and not bool(torch.isfinite(self.release).any())

    def result(self, x_left: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        idx = torch.cat([i for i, _ in self.rows] + [self.idx])
        val = torch.cat([v for _, v in self.rows] + [x_left])
        return val[torch.argsort(idx)], self.time, self.conv


def _fast_settle(net: RDCNN, x0: torch.Tensor, dt: float, t_max: float, check_every: int,
                 horizon: float | None, kernel: str):
    """Batched SSP-RK3 on flattened states (B, D): three ``addmm`` per step for the whole
    batch (``kernel="torch"``) or the same steps compiled (``"numba"``, CPU, no autograd), the
    settle criterion every ``check_every`` steps on the samples still active.

    Returns (state (B, D), time (B,), converged (B,))."""
    mt, zf = net._flat(x0.dtype)
    b, d = x0.shape[0], mt.shape[0]
    x = x0.reshape(b, d)
    tracker = _Tracker(x, t_max, mt, zf, horizon)
    if horizon is not None:
        t_max += horizon  # certified samples integrate on for the horizon
    # Shu-Osher SSP-RK3: three Euler stages E(u) = u + dt f(u) = (1 - dt) u + y(u) (dt MT)
    # + dt z, each a single addmm, blended by two lerps. Third order keeps the patterns those
    # of the exact flow at steps near the stability bound, where Euler's first-order error
    # changes a few percent of them (benchmarks/bench_schemes.py measures it).
    w, c = dt * mt, dt * zf
    n_steps = max(1, math.ceil(t_max / dt))
    if kernel == "numba":
        return _fast_settle_numba(x, w, c, dt, t_max, n_steps, check_every, tracker)
    biased = zf.requires_grad or bool((zf != 0).any())
    for step in range(1, n_steps + 1):
        e1 = torch.addmm(x, x.clamp(-1.0, 1.0), w, beta=1.0 - dt)
        if biased:
            e1 = e1 + c
        e2 = torch.addmm(e1, e1.clamp(-1.0, 1.0), w, beta=1.0 - dt)
        u = torch.lerp(x, e2 + c if biased else e2, 0.25)
        e3 = torch.addmm(u, u.clamp(-1.0, 1.0), w, beta=1.0 - dt)
        x = torch.lerp(x, e3 + c if biased else e3, 2.0 / 3.0)
        if step % check_every == 0 or step == n_steps:
            x = tracker.check(x, min(step * dt, t_max))
            if x.shape[0] == 0 or tracker.finished(step * dt):
                break
    return tracker.result(x)


def _fast_settle_numba(x, w, c, dt, t_max, n_steps, check_every, tracker):
    """The loop of ``_fast_settle`` with the steps and the gate in ``neffer._kernel``."""
    from neffer._kernel import advance, certify

    mt64, z64 = tracker.mt.double().numpy(), tracker.zf.double().numpy()

    def certify_np(xs, region, _mt, _zf):
        ok, x_e = certify(xs.numpy(), region.numpy(), mt64, z64)
        return torch.from_numpy(ok), torch.from_numpy(x_e)

    x_np = x.detach().numpy().copy()
    w_np, c_np = w.detach().numpy(), c.detach().numpy()
    gain_ge1 = tracker.gain_ge1.numpy()
    step = 0
    while step < n_steps:
        k = min(check_every, n_steps - step)
        prev = tracker.prev.numpy() if tracker.prev is not None else \
            np.full(x_np.shape, 2, np.int8)
        region, same, hopeless = advance(x_np, w_np, c_np, dt, k, prev, gain_ge1,
                                         tracker.zero_settles)
        step += k
        if tracker.prev is not None and step < n_steps and not (same & ~hopeless).any():
            tracker.prev = torch.from_numpy(region)  # no candidate: skip the tensor bookkeeping
            continue
        gate = (torch.from_numpy(region), torch.from_numpy(same), torch.from_numpy(hopeless))
        x = tracker.check(torch.from_numpy(x_np), min(step * dt, t_max), gate, certify_np)
        if x.shape[0] == 0:
            break
        x_np = x.numpy()  # compaction made a fresh, contiguous tensor (or kept x_np itself)
    return tracker.result(torch.from_numpy(x_np) if x.shape[0] else x)


def _odeint_settle(net: RDCNN, x0: torch.Tensor, method: str, t_max: float, rtol: float,
                   atol: float, interval: float, dt: float):
    """The settle with a torchdiffeq solver: integrate the whole batch on a grid of spacing
    ``interval`` and apply the same criterion at each grid time."""
    from torchdiffeq import odeint

    if not (math.isfinite(interval) and interval > 0):
        raise ValueError(f"check_interval must be a finite number > 0, got {interval!r}")
    n = max(1, math.ceil(t_max / interval))
    grid = torch.linspace(0.0, n * interval, n + 1, dtype=x0.dtype, device=x0.device)
    # Fixed-grid solvers take the fast settle's step; Euler and the 2-stage methods have a
    # smaller stability region than RK3 (2 against 2.51 on the real axis), so half of it.
    fixed = {"euler": 0.5, "midpoint": 0.5, "heun2": 0.5, "heun3": 1.0, "rk4": 1.0}
    options = {"step_size": dt * fixed[method]} if method in fixed else {}
    traj = odeint(net, x0, grid, method=method, rtol=rtol, atol=atol, options=options)
    mt, zf = net._flat(x0.dtype)
    b = x0.shape[0]
    tracker = _Tracker(x0.reshape(b, -1), t_max, mt, zf)
    x = None
    for k in range(1, n + 1):
        x = traj[k].reshape(b, -1)[tracker.idx]
        x = tracker.check(x, min(float(grid[k]), t_max))
        if x.shape[0] == 0:
            break
    return tracker.result(x)


def _attach_equilibrium_grad(net: RDCNN, x0: torch.Tensor, state: torch.Tensor,
                             conv: torch.Tensor, mode: str, tol: float) -> torch.Tensor:
    """Make the settled states differentiable by the implicit function theorem.

    At an equilibrium ``f(x*, theta) = 0`` with Jacobian J, ``dx*/dtheta = -J^-1 df/dtheta``.
    The Newton step ``x* - J^-1 f(x*, theta)`` (J held constant) has the value x* and exactly
    that derivative; ``mode`` says whether ``J^-1`` is a direct solve ("implicit") or the
    steady state of the adjoint ODE ("adjoint")."""
    mt, zf = net._flat(x0.dtype)
    b = state.shape[0]
    x_star = state.detach()
    idx = conv.nonzero().squeeze(1)
    xs = x_star[idx]
    jac = _region_jacobian(mt.detach(), _region(xs))
    f = _field_flat(xs, mt, zf)
    if mode == "implicit":
        step = torch.linalg.solve(jac, f)
    else:
        step = _AdjointSolve.apply(jac, f, tol)
    out = x_star.index_put((idx,), xs - step)
    # The equilibrium is locally independent of x0: connect x0 with an exactly-zero derivative
    # so that autograd returns zeros for dL/dx0 rather than failing on an unused input.
    if x0.requires_grad:
        out = out + 0.0 * x0.reshape(b, -1)
    return out


class _AdjointSolve(torch.autograd.Function):
    """``J^-1 f`` whose backward gets ``J^-T g`` from the adjoint ODE ``da/dtau = J^T a + g``,
    integrated with torchdiffeq's dopri5 to its steady state ``a = -J^-T g``."""

    @staticmethod
    def forward(ctx, jac: torch.Tensor, f: torch.Tensor, tol: float) -> torch.Tensor:
        ctx.save_for_backward(jac)
        ctx.tol = tol
        return torch.linalg.solve(jac, f)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        from torchdiffeq import odeint

        (jac,) = ctx.saved_tensors
        jt = jac.transpose(1, 2)
        # J is Hurwitz on a certified region, so a(tau) -> -J^-T g; the slowest decay rate sets
        # how long the pseudo-time integration must run to reach the tolerance.
        rate = float((-torch.linalg.eigvals(jac).real).amin())
        horizon = math.log(1.0 / ctx.tol) / max(rate, 1e-3)

        def adjoint_field(tau, a):
            return torch.bmm(jt, a.unsqueeze(-1)).squeeze(-1) + g

        tau = torch.tensor([0.0, horizon], dtype=g.dtype, device=g.device)
        a = odeint(adjoint_field, torch.zeros_like(g), tau, method="dopri5",
                   rtol=ctx.tol, atol=ctx.tol)[-1]
        # a = -J^-T g, and d(J^-1 f)/df^T g = J^-T g = -a
        return None, -a, None
