"""The RD-CNN module of paper §2.2: the two-layer Chua-Yang CNN as a torch ODE module.

The vector field (DESIGN.md §2), on a two-layer N x N grid with zero-flux boundaries::

    dx/dt = -x + A * y + z,        y = clamp(x, -1, 1) = 0.5 (|x + 1| - |x - 1|)

``RDCNN.forward(t, x)`` is this field (usable as is with ``torchdiffeq.odeint``);
``RDCNN.settle`` runs a batch to its settled patterns with one of the solvers of
``neffer.perception.settle`` and makes the settled state differentiable
(``neffer.perception.gradients``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from neffer.perception.gradients import _GRAD_MODES, _attach_equilibrium_grad, _stable
from neffer.perception.settle import _DRIVERS, FastSettle, OdeintSettle, _rk3_bound
from neffer.perception.turing import DEFAULT_TURING, TemplateError, turing_templates

__all__ = ["RDCNN", "Settled", "NotSettledError"]

_ON_UNSETTLED = ("warn", "raise", "ignore")


def _unsettled_message(count: int, total: int, t_max: float, mode: str) -> str:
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
        super().__init__(_unsettled_message(count, total, t_max, "raise"))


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
    def settle(self, x0: torch.Tensor, *, solver: FastSettle | OdeintSettle | None = None,
               t_max: float = 60.0, grad: str = "implicit", grad_tol: float | None = None,
               on_unsettled: str = "warn") -> Settled:
        """Run each initial state to its settled pattern.

        Args:
            x0: (B, 2, N, N) initial states (float32 or float64, finite), e.g. from
                ``neffer.sensing.afferent_map``.
            solver: ``FastSettle(...)`` (None: ``FastSettle()``, the project's batched
                SSP-RK3 settle: step, check schedule, inner loop) or ``OdeintSettle(...)``
                (a torchdiffeq method, its tolerances and check grid). Each holds only its own
                options; see their docstrings.
            t_max: time cap; samples not settled by then are flagged in ``converged``.
            grad: how the settled state is made differentiable w.r.t. ``A``, ``z`` and ``x0``
                (only matters where autograd is on and something requires grad):
                ``"implicit"``: the implicit function theorem at the equilibrium,
                ``dx*/dtheta = -J^-1 df/dtheta``, one (D x D) solve per sample;
                ``"unrolled"``: backprop through the RK3 steps (``FastSettle`` only), which
                run on for ``2 ln(1/grad_tol)`` time units past the settle so that the state
                and its derivative reach the equilibrium's;
                ``"adjoint"``: the adjoint ODE of the equilibrium,
                ``da/dtau = J^T a + g``, integrated to its steady state with torchdiffeq's
                dopri5 (``torchdiffeq.odeint_adjoint`` through the trajectory is not offered:
                reconstructing this stiff, dissipative flow backwards in time is unstable,
                see docs/perception.md). All three give ``dL/dx0 = 0`` (unrolled: to about
                ``grad_tol``): a stable equilibrium does not move when x0 moves a little.
            grad_tol: tolerance of the unrolled and adjoint gradients, in (0, 1) (None: 1e-4
                in float32, 1e-8 in float64).
            on_unsettled: ``"warn"`` (keep their last state, warn with the count),
                ``"raise"`` (``NotSettledError`` with the count) or ``"ignore"``.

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
        solver, grad_tol = _check_settle_inputs(self, x0, solver, t_max, grad, grad_tol,
                                                on_unsettled)
        tracking = torch.is_grad_enabled() and (
            x0.requires_grad or self.A.requires_grad or self.z.requires_grad)
        state, time, conv = _DRIVERS[type(solver)](self, x0, solver, t_max, tracking, grad,
                                                   grad_tol)
        stable = None
        if tracking:
            stable = _stable(self, state.detach().reshape(len(conv), -1), conv)
            if _GRAD_MODES[grad] is not None:
                state = _attach_equilibrium_grad(self, x0, state, stable, grad, grad_tol)

        n_bad = int((~conv).sum())
        if n_bad:
            if on_unsettled == "raise":
                raise NotSettledError(n_bad, len(conv), t_max)
            if on_unsettled == "warn":
                warnings.warn(_unsettled_message(n_bad, len(conv), t_max, "warn"),
                              stacklevel=2)
        state = state.reshape(x0.shape)
        return Settled(state, state.clamp(-1.0, 1.0), time, conv, stable)


def _check_settle_inputs(net: RDCNN, x0: torch.Tensor, solver: FastSettle | OdeintSettle | None,
                         t_max: float, grad: str, grad_tol: float | None,
                         on_unsettled: str) -> tuple[FastSettle | OdeintSettle, float]:
    """Check the arguments of ``RDCNN.settle`` (the option objects checked themselves when they
    were built); return the solver and ``grad_tol`` with their defaults filled in."""
    if not isinstance(x0, torch.Tensor):
        raise TypeError(f"x0 must be a torch.Tensor of shape (B, 2, {net.size}, "
                        f"{net.size}), got {type(x0).__name__}")
    if x0.dtype not in (torch.float32, torch.float64):
        raise TypeError(f"x0 must be float32 or float64, got {x0.dtype}")
    n = net.size
    if x0.dim() != 4 or x0.shape[1:] != (2, n, n) or x0.shape[0] == 0:
        raise ValueError(f"x0 must have shape (B, 2, {n}, {n}) with B >= 1 (this CNN has "
                         f"size={n}), got {tuple(x0.shape)}")
    if not torch.isfinite(x0).all():
        raise ValueError("x0 contains non-finite values (NaN or inf)")
    solver = check_settle_options(solver, t_max, grad, grad_tol, on_unsettled)
    if grad_tol is None:
        grad_tol = 1e-4 if x0.dtype == torch.float32 else 1e-8
    return solver, grad_tol


def check_settle_options(solver: FastSettle | OdeintSettle | None, t_max: float, grad: str,
                         grad_tol: float | None, on_unsettled: str
                         ) -> FastSettle | OdeintSettle:
    """Check the keyword arguments of ``RDCNN.settle`` that do not depend on the input (the
    option objects checked themselves when they were built); return the solver (None:
    ``FastSettle()``). Configs are checked with it before any run starts."""
    if solver is None:
        solver = FastSettle()
    elif type(solver) not in _DRIVERS:
        hint = ""
        if isinstance(solver, str):
            hint = (" (use solver=FastSettle())" if solver == "fast" else
                    f" (use solver=OdeintSettle(method={solver!r}) for a torchdiffeq method)")
        raise TypeError(f"solver must be FastSettle(...), OdeintSettle(...) or None, "
                        f"got {solver!r}{hint}")
    if grad not in _GRAD_MODES:
        raise ValueError(f"grad must be one of {tuple(_GRAD_MODES)}, got {grad!r}")
    if on_unsettled not in _ON_UNSETTLED:
        raise ValueError(f"on_unsettled must be 'warn', 'raise' or 'ignore', "
                         f"got {on_unsettled!r}")
    if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"t_max must be a finite number > 0, got {t_max!r}")
    if grad_tol is not None and not (isinstance(grad_tol, (int, float))
                                     and math.isfinite(grad_tol) and 0 < grad_tol < 1):
        raise ValueError(f"grad_tol must be None or a number in (0, 1), got {grad_tol!r}")
    return solver
