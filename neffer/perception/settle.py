"""The settle: the solver that runs an RD-CNN's initial states to their settled patterns.

``settle(net, x0, ...)`` takes a net (``RDCNN``: the vector field and its operator) and a batch
of initial states, and integrates the field of §2.2 until each sample's pattern provably cannot
change any more (the certificate of ``neffer.perception.certificate``), then makes the settled
state differentiable (``neffer.perception.gradients``), and returns a ``Settled``
(``neffer.perception.settled``). The model never knows its solver: the settle is a function of
the net, and this module is the only one that imports both.

Each solver is a frozen option object holding only its own parameters, checked when it is
built, and a driver registered for its type in ``SOLVERS``; ``settle`` checks its inputs once
and looks the driver up:

- ``FastSettle``: the project's batched Shu-Osher SSP-RK3 settle of the flattened field
  ``dx/dt = f(x) = -x + y @ MT + z``, as a loop of torch ops (any device, autograd through the
  steps) or compiled whole (numba, CPU: ``neffer.perception._kernel``);
- ``OdeintSettle``: a torchdiffeq solver on a check grid.

Every driver runs a (B, 2, N, N) batch and returns ``(state (B, D), time (B,), converged (B,))``,
D = 2 N^2. What the drivers need of the templates (the operator in the batch's dtype, the RK3
stability bound, the compiled loop's sparse layouts) is derived once per set of template
values: a small cache keyed on the values of ``A`` and ``z`` (not on the tensors' identity),
so that a template changed in place, by an optimiser step or ``copy_``, is never served stale.
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from neffer.perception.bank import TemplateBank
from neffer.perception.certificate import certify, region
from neffer.perception.gradients import GRAD_MODES, equilibrium_grad, stable_equilibria
from neffer.perception.rdcnn import RDCNN
from neffer.perception.settled import NotSettledError, Settled, unsettled_message

__all__ = ["FastSettle", "OdeintSettle", "Settled", "NotSettledError", "SOLVERS", "settle",
           "check_settle_options", "stability_bound"]

_BACKOFF = 0.15
# kernel="auto" on CPU: the compiled loop runs on one thread at ~0.03 ms per pattern whatever
# the batch (sensor-like inputs, batches 64 to 16384), the torch loop at ~0.14 on one thread.
# Torch's ops only spread over threads from ~32k elements (batch ~650) on, and gain ~2x per
# doubling there (~0.07 at 1024 to 16384 on two threads): the compiled loop is taken up to
# _NUMBA_MAX_BATCH, and above while torch runs on fewer than _TORCH_MIN_THREADS threads
# (benchmarks/bench_settle.py measures both loops).
_NUMBA_MAX_BATCH = 512
_TORCH_MIN_THREADS = 4
_KERNELS = ("auto", "torch", "numba")
_TORCHDIFFEQ_METHODS = ("dopri5", "dopri8", "bosh3", "fehlberg2", "adaptive_heun", "euler",
                        "midpoint", "heun2", "heun3", "rk4", "explicit_adams", "implicit_adams")
# OdeintSettle's fixed-grid methods step at this fraction of the RK3 stability bound (the
# FastSettle default), scaled by their own stability region (see _settle_odeint).
_FIXED_STEP_SAFETY = 0.9
_ON_UNSETTLED = ("warn", "raise", "ignore")


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# ------------------------------------------------------------------------------ option objects
@dataclass(frozen=True)
class FastSettle:
    """The project's fast settle: batched explicit Shu-Osher SSP-RK3 on the flattened states,
    the settle certificate every ``check_every`` steps on the samples still active.

    Attributes:
        dt: the RK3 step (None: ``dt_safety * stability_bound(net)``); a step above the
            stability bound of the templates is rejected by ``settle``.
        dt_safety: the step as a fraction of the stability bound, in (0, 1] (used where
            ``dt`` is None).
        check_every: RK3 steps between two checks of the settle criterion, an int >= 1.
        kernel: the inner loop: ``"torch"`` (batched tensor ops, any device, autograd),
            ``"numba"`` (the whole settle compiled, the same steps with the templates as a
            sparse matrix, CPU, one thread, no autograd through the steps) or ``"auto"``:
            numba on CPU unless ``grad="unrolled"``, for batches up to 512 and for larger
            ones while torch has fewer than 4 threads (``torch.get_num_threads()``), else
            torch. Both are deterministic; they agree on patterns, times and flags (but for a
            sample on a knife edge, which rounding can tip) and on states to rounding.
    """

    dt: float | None = None
    dt_safety: float = 0.9
    check_every: int = 16
    kernel: str = "auto"

    def __post_init__(self) -> None:
        if self.dt is not None and not (_is_number(self.dt) and self.dt > 0):
            raise ValueError(f"FastSettle.dt must be None or a finite number > 0, "
                             f"got {self.dt!r}")
        if not (_is_number(self.dt_safety) and 0 < self.dt_safety <= 1):
            raise ValueError(f"FastSettle.dt_safety must be in (0, 1], got {self.dt_safety!r}")
        if (not isinstance(self.check_every, int) or isinstance(self.check_every, bool)
                or self.check_every < 1):
            raise ValueError(f"FastSettle.check_every must be an int >= 1, "
                             f"got {self.check_every!r}")
        if self.kernel not in _KERNELS:
            raise ValueError(f"FastSettle.kernel must be one of {_KERNELS}, got {self.kernel!r}")


@dataclass(frozen=True)
class OdeintSettle:
    """A torchdiffeq settle: ``torchdiffeq.odeint(net, x0, grid)`` on a grid of spacing
    ``check_interval``, the settle criterion at each grid time.

    Attributes:
        method: a torchdiffeq method name (``"dopri5"``, ``"rk4"``, ...; the fixed-grid
            methods euler, midpoint, heun2, heun3 and rk4 step at 0.9 of the RK3 stability
            bound, halved for the first three, whose stability region is smaller).
        rtol, atol: torchdiffeq's relative (> 0) and absolute (>= 0) tolerances.
        check_interval: spacing of the check grid, a finite number > 0.
    """

    method: str = "dopri5"
    rtol: float = 1e-5
    atol: float = 1e-7
    check_interval: float = 0.25

    def __post_init__(self) -> None:
        if self.method not in _TORCHDIFFEQ_METHODS:
            raise ValueError(f"OdeintSettle.method must be one of the torchdiffeq methods "
                             f"{_TORCHDIFFEQ_METHODS}, got {self.method!r}")
        if not (_is_number(self.rtol) and self.rtol > 0):
            raise ValueError(f"OdeintSettle.rtol must be a finite number > 0, got {self.rtol!r}")
        if not (_is_number(self.atol) and self.atol >= 0):
            raise ValueError(f"OdeintSettle.atol must be a finite number >= 0, "
                             f"got {self.atol!r}")
        if not (_is_number(self.check_interval) and self.check_interval > 0):
            raise ValueError(f"OdeintSettle.check_interval must be a finite number > 0, "
                             f"got {self.check_interval!r}")


# ------------------------------------------------------------------------------ the settle
def settle(net: RDCNN | TemplateBank, x0: torch.Tensor, *,
           solver: FastSettle | OdeintSettle | None = None,
           t_max: float = 60.0, grad: str = "implicit", grad_tol: float | None = None,
           on_unsettled: str = "warn", drive: torch.Tensor | None = None) -> Settled:
    """Run each initial state to its settled pattern under the field of ``net``.

    Args:
        net: the RD-CNN (its templates ``A``, biases ``z`` and grid size), or a
            ``TemplateBank`` of B robots' nets: each net settles the rows of the robots that
            perceive with it (one solver call per net, the rows in their order), and the
            results are put back in the batch's order.
        x0: (B, 2, N, N) initial states (float32 or float64, finite, on ``net``'s device),
            e.g. from ``neffer.sensing.afferent_map``.
        drive: None, or (B, 2, N, N) constant inputs of the field, one per sample, in
            ``x0``'s dtype and device: the Chua-Yang control term ``B * u``, so that the
            field is ``dx/dt = -x + A * y + z + drive`` (``neffer.TuringLayer`` builds it
            from its control template). The equilibrium moves with it, and the gradient
            modes differentiate the settled state with respect to it as to ``z``.
            Both of ``FastSettle``'s inner loops take it.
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
        ``Settled`` with state, output (B, 2, N, N), time (B,), converged (B,) and, where
        the settle was differentiable, stable (B,).

    Settle criterion (``neffer.perception.certificate``), a certificate that the pattern
    cannot change any more: the clamp splits state space into regions (each cell saturated
    high, saturated low, or linear) and inside one region the field is affine,
    ``dx/dt = J x + b``, with the region's equilibrium ``x_e = x - J^-1 f(x)``. If the
    negated Metzler majorant of J is a nonsingular M-matrix and the box it bounds around
    ``x_e`` lies inside the region, the trajectory never leaves the region and converges to
    ``x_e``, which is returned as the settled state: the saturated cells' outputs are final
    and the linear cells' outputs are their limits. A state with ``dx/dt == 0`` exactly (the
    all-zero input) is an equilibrium and has settled too.
    """
    solver, grad_tol = _check_inputs(net, x0, solver, t_max, grad, grad_tol, on_unsettled,
                                     drive)
    if isinstance(net, TemplateBank):
        out = _settle_bank(net, x0, drive, solver, t_max, grad, grad_tol)
    else:
        out = _settle_net(net, x0, drive, solver, t_max, grad, grad_tol)
    if not bool(out.converged.all()):
        n_bad = int((~out.converged).sum())
        if on_unsettled == "raise":
            raise NotSettledError(n_bad, len(out.converged), t_max)
        if on_unsettled == "warn":
            warnings.warn(unsettled_message(n_bad, len(out.converged), t_max, "warn"),
                          stacklevel=3)
    return out


def _settle_net(net: RDCNN, x0: torch.Tensor, drive: torch.Tensor | None,
                solver: FastSettle | OdeintSettle, t_max: float, grad: str, grad_tol: float
                ) -> Settled:
    """``settle`` of one net, its inputs checked: the solver's driver, then the gradient of
    the settled state where autograd tracks it."""
    tracking = torch.is_grad_enabled() and (
        x0.requires_grad or net.A.requires_grad or net.z.requires_grad
        or (drive is not None and drive.requires_grad))
    unrolled = tracking and GRAD_MODES[grad] is None
    ops = _operands(net, x0.dtype)
    # the bias per cell of every sample: (D,) shared, or (B, D) with a drive
    zb = ops.zf if drive is None else ops.zf + drive.detach().reshape(x0.shape[0], -1)
    state, time, conv = SOLVERS[type(solver)](net, ops, zb, x0, solver, t_max, unrolled,
                                              grad_tol, drive)
    stable = None
    if tracking:
        stable = stable_equilibria(ops.mt, zb, state.detach(), conv)
        if not unrolled:
            state = equilibrium_grad(net.operator(x0.dtype), _bias(net, x0, drive), x0, state,
                                     stable, grad, grad_tol)
    state = state.reshape(x0.shape)
    return Settled(state, net.output(state), time, conv, stable)


def _settle_bank(bank: TemplateBank, x0: torch.Tensor, drive: torch.Tensor | None,
                 solver: FastSettle | OdeintSettle, t_max: float, grad: str, grad_tol: float
                 ) -> Settled:
    """``settle`` of a bank, its inputs checked: each net's rows with that net
    (:func:`_settle_net`), put back in the batch's order."""
    if x0.shape[0] != bank.batch_size:
        raise ValueError(f"x0 has {x0.shape[0]} samples, the TemplateBank indexes "
                         f"{bank.batch_size} robots (one sample per robot)")
    parts = [(rows, _settle_net(net, x0.index_select(0, rows),
                                None if drive is None else drive.index_select(0, rows),
                                solver, t_max, grad, grad_tol))
             for net, rows in bank.groups()]

    def merged(name: str) -> torch.Tensor | None:
        values = [getattr(s, name) for _, s in parts]
        if any(v is None for v in values):
            return None
        out = values[0].new_zeros((x0.shape[0], *values[0].shape[1:]))
        for (rows, _), v in zip(parts, values, strict=True):
            out = out.index_copy(0, rows, v)
        return out

    return Settled(merged("state"), merged("output"), merged("time"), merged("converged"),
                   merged("stable"))


def _bias(net: RDCNN, x0: torch.Tensor, drive: torch.Tensor | None) -> torch.Tensor:
    """The differentiable bias per cell: ``net.bias`` (D,), plus the flattened drive
    (B, D) where there is one."""
    zf = net.bias(x0.dtype)
    return zf if drive is None else zf + drive.reshape(x0.shape[0], -1)


def check_settle_options(solver: FastSettle | OdeintSettle | None, t_max: float, grad: str,
                         grad_tol: float | None, on_unsettled: str
                         ) -> FastSettle | OdeintSettle:
    """Check the keyword arguments of ``settle`` that do not depend on the input (the option
    objects checked themselves when they were built); return the solver (None:
    ``FastSettle()``). Configs are checked with it before any run starts."""
    if solver is None:
        solver = FastSettle()
    elif type(solver) not in SOLVERS:
        hint = ""
        if isinstance(solver, str):
            hint = (" (use solver=FastSettle())" if solver == "fast" else
                    f" (use solver=OdeintSettle(method={solver!r}) for a torchdiffeq method)")
        raise TypeError(f"solver must be FastSettle(...), OdeintSettle(...) or None, "
                        f"got {solver!r}{hint}")
    if grad not in GRAD_MODES:
        raise ValueError(f"grad must be one of {tuple(GRAD_MODES)}, got {grad!r}")
    if on_unsettled not in _ON_UNSETTLED:
        raise ValueError(f"on_unsettled must be 'warn', 'raise' or 'ignore', "
                         f"got {on_unsettled!r}")
    if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"t_max must be a finite number > 0, got {t_max!r}")
    if grad_tol is not None and not (isinstance(grad_tol, (int, float))
                                     and math.isfinite(grad_tol) and 0 < grad_tol < 1):
        raise ValueError(f"grad_tol must be None or a number in (0, 1), got {grad_tol!r}")
    return solver


def _check_inputs(net: RDCNN | TemplateBank, x0: torch.Tensor,
                  solver: FastSettle | OdeintSettle | None,
                  t_max: float, grad: str, grad_tol: float | None,
                  on_unsettled: str, drive: torch.Tensor | None = None
                  ) -> tuple[FastSettle | OdeintSettle, float]:
    """The one check of ``settle``'s arguments; returns the solver and ``grad_tol`` with
    their defaults filled in."""
    if not isinstance(x0, torch.Tensor):
        raise TypeError(f"x0 must be a torch.Tensor of shape (B, 2, {net.size}, "
                        f"{net.size}), got {type(x0).__name__}")
    if x0.dtype not in (torch.float32, torch.float64):
        raise TypeError(f"x0 must be float32 or float64, got {x0.dtype}")
    n = net.size
    if x0.dim() != 4 or x0.shape[1:] != (2, n, n) or x0.shape[0] == 0:
        raise ValueError(f"x0 must have shape (B, 2, {n}, {n}) with B >= 1 (this CNN has "
                         f"size={n}), got {tuple(x0.shape)}")
    # the sum is finite for a finite x0 but where it overflows: one reduction settles it
    if not math.isfinite(float(x0.detach().sum())) and not bool(torch.isfinite(x0).all()):
        raise ValueError("x0 contains non-finite values (NaN or inf)")
    if drive is not None:
        if not isinstance(drive, torch.Tensor) or drive.shape != x0.shape:
            shape = tuple(drive.shape) if isinstance(drive, torch.Tensor) else type(drive)
            raise ValueError(f"drive must be None or a tensor of x0's shape {tuple(x0.shape)}, "
                             f"got {shape}")
        if drive.dtype != x0.dtype or drive.device != x0.device:
            raise TypeError(f"drive must have x0's dtype and device ({x0.dtype}, "
                            f"{x0.device}), got {drive.dtype} on {drive.device}")
        if not bool(torch.isfinite(drive).all()):
            raise ValueError("drive contains non-finite values (NaN or inf)")
    solver = check_settle_options(solver, t_max, grad, grad_tol, on_unsettled)
    if grad_tol is None:
        grad_tol = 1e-4 if x0.dtype == torch.float32 else 1e-8
    return solver, grad_tol


def stability_bound(net: RDCNN) -> float:
    """Largest step of the fast settle's SSP-RK3 scheme that keeps every decaying mode of
    ``net``'s field stable: the largest h with ``|R(h l)| <= 1``,
    ``R(q) = 1 + q + q^2/2 + q^3/6``, for all eigenvalues ``l`` of the linear-region Jacobian
    ``-I + MT^T`` with ``Re l < 0``, for ``l = -1`` (saturated cells) and for the most negative
    Gershgorin bound over all regions (partly saturated regions can be a little stiffer than
    the linear one)."""
    return _operands(net, net.A.dtype).bound


# ------------------------------------------------------------------------------ operands
@dataclass(frozen=True)
class _Operands:
    """What the drivers need of one set of template values in one dtype: ``mt`` (D, D) and
    ``zf`` (D,), the flattened field's operator and bias per cell (detached), ``bound`` the
    RK3 stability bound, and ``compiled``: the compiled loop's layouts per step
    (``_compiled_operands``)."""

    mt: torch.Tensor
    zf: torch.Tensor
    bound: float
    compiled: dict = field(default_factory=dict)


_OPERANDS: OrderedDict[tuple, _Operands] = OrderedDict()
# sets of template values kept: a tuner alternates between two or three, a TemplateBank
# settles with each of its nets every iteration (a CMA-ES generation: its candidates)
_OPERANDS_KEPT = 64
_OPERANDS_LOCK = threading.Lock()
_LAST_OPERANDS: dict[torch.dtype, tuple[int, torch.Tensor, torch.Tensor, _Operands]] = {}


def _operands(net: RDCNN, dtype: torch.dtype) -> _Operands:
    """The ``_Operands`` of ``net``'s current template values in ``dtype``, derived once per
    values (the least recently used set goes first)."""
    a, z = net.A.detach(), net.z.detach()
    device = a.device
    # the values of the last call in this dtype, compared in place: a settle per iteration
    # with the same templates costs two comparisons instead of a key built from their bytes
    last = _LAST_OPERANDS.get(dtype)
    if (last is not None and last[0] == net.size and last[1].dtype == a.dtype
            and last[1].device == device and last[1].shape == a.shape
            and last[2].dtype == z.dtype and last[2].shape == z.shape
            and torch.equal(last[1], a) and torch.equal(last[2], z)):
        return last[3]
    a_cpu, z_cpu = (a, z) if device.type == "cpu" else (a.cpu(), z.cpu())
    key = (net.size, dtype, device, a.dtype, a_cpu.numpy().tobytes(), z.dtype,
           z_cpu.numpy().tobytes())
    with _OPERANDS_LOCK:
        ops = _OPERANDS.get(key)
        if ops is not None:
            _OPERANDS.move_to_end(key)
    if ops is None:
        ops = _derive_operands(net, dtype, key)
    with torch.inference_mode(False):
        _LAST_OPERANDS[dtype] = (net.size, a.clone(), z.clone(), ops)
    return ops


def _derive_operands(net: RDCNN, dtype: torch.dtype, key: tuple) -> _Operands:
    # normal tensors even when the first settle of these values runs in inference mode: a
    # later differentiable settle reads them too
    with torch.inference_mode(False), torch.no_grad():
        mt, zf = net.operator(dtype), net.bias(dtype)
        mt64 = mt if dtype == torch.float64 else net.operator(torch.float64)
        ops = _Operands(mt, zf, _rk3_stability_bound(mt64.cpu()))
    with _OPERANDS_LOCK:
        _OPERANDS[key] = ops
        if len(_OPERANDS) > _OPERANDS_KEPT:
            _OPERANDS.popitem(last=False)
    return ops


def _rk3_stability_bound(mt: torch.Tensor) -> float:
    """``stability_bound`` of the field with the (D, D) float64 CPU operator ``mt``."""
    jac = mt.T - torch.eye(mt.shape[0], dtype=mt.dtype)
    eig = torch.linalg.eigvals(jac)
    gersh = (jac.diagonal() - (jac.abs().sum(1) - jac.diagonal().abs())).min()
    lams = torch.cat([eig[eig.real < 0],
                      torch.tensor([-1.0, min(float(gersh), -1.0)], dtype=eig.dtype)])
    return _rk3_bound(lams)


def _rk3_bound(lams: torch.Tensor) -> float:
    """Largest h such that ``|R(h' l)| <= 1`` for every h' <= h and every eigenvalue in
    ``lams`` (complex, any shape (K,)), for the stability polynomial
    ``R(q) = 1 + q + q^2/2 + q^3/6`` of 3-stage 3rd-order Runge-Kutta."""
    h = torch.logspace(-5, math.log10(3.0 / float(lams.abs().min())), 4000, dtype=torch.float64)
    q = h.unsqueeze(1) * lams.unsqueeze(0)
    unstable = ((1 + q + q * q / 2 + q * q * q / 6).abs() > 1 + 1e-12).any(1)
    first = int(unstable.to(torch.int8).argmax()) if bool(unstable.any()) else len(h)
    return float(h[first - 1]) if first > 0 else 0.0


# ------------------------------------------------------------------------------ drivers
_Result = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def _run_fast(net: RDCNN, ops: _Operands, zb: torch.Tensor, x0: torch.Tensor,
              opts: FastSettle, t_max: float, unrolled: bool, grad_tol: float,
              drive: torch.Tensor | None) -> _Result:
    """``FastSettle`` driver: pick the step and the inner loop, run it."""
    if opts.dt is None:
        dt = opts.dt_safety * ops.bound
    elif opts.dt <= ops.bound:
        dt = opts.dt
    else:
        raise ValueError(f"FastSettle.dt={opts.dt!r} is outside (0, {ops.bound:.4g}]: above "
                         f"the explicit stability bound of these templates the fast settle "
                         f"diverges")
    kernel = opts.kernel
    if kernel == "auto":
        kernel = "numba" if (x0.device.type == "cpu" and not unrolled and (
            x0.shape[0] <= _NUMBA_MAX_BATCH
            or torch.get_num_threads() < _TORCH_MIN_THREADS)) else "torch"
    elif kernel == "numba" and (x0.device.type != "cpu" or unrolled):
        raise ValueError("FastSettle(kernel='numba') runs on CPU tensors without autograd "
                         "through the steps (not with grad='unrolled')")
    if kernel == "numba":
        return _settle_compiled(ops, x0, dt, t_max, opts.check_every,
                                None if drive is None else zb)
    if unrolled:
        # ln(1/tol) for the state plus as much again for the transient's sensitivity,
        # which can exceed the state's distance to equilibrium by as much.
        return _settle_torch(x0, net.operator(x0.dtype), _bias(net, x0, drive), dt, t_max,
                             opts.check_every, 2 * math.log(1 / grad_tol))
    with torch.no_grad():
        return _settle_torch(x0, ops.mt, zb, dt, t_max, opts.check_every, None)


def _run_odeint(net: RDCNN, ops: _Operands, zb: torch.Tensor, x0: torch.Tensor,
                opts: OdeintSettle, t_max: float, unrolled: bool, grad_tol: float,
                drive: torch.Tensor | None) -> _Result:
    """``OdeintSettle`` driver: the torchdiffeq settle without autograd (the settled state
    gets its gradient from the equilibrium, ``grad="implicit"`` or ``"adjoint"``)."""
    if unrolled:
        raise ValueError("grad='unrolled' backpropagates through the fast settle's RK3 steps: "
                         "use solver=FastSettle() with it, or grad='implicit' or 'adjoint' "
                         "with OdeintSettle")
    with torch.no_grad():
        return _settle_odeint(net, ops, zb, x0, opts, t_max, _FIXED_STEP_SAFETY * ops.bound,
                              drive)


SOLVERS: dict[type, Callable[..., _Result]] = {FastSettle: _run_fast, OdeintSettle: _run_odeint}
"""The driver of each option type: ``(net, operands, bias per cell (D,) or (B, D), x0, options,
t_max, unrolled, grad_tol, drive) -> (state (B, D), time (B,), converged (B,))``."""


# ------------------------------------------------------------------------------ machinery
class _Tracker:
    """Bookkeeping of a batch that settles sample by sample: the active subset shrinks as
    samples settle, so late steps only pay for the slow samples; certificates (a D x D solve
    each) are tried on a schedule, not at every check.

    With ``horizon`` (grad="unrolled") a certified sample is not replaced by its equilibrium
    but integrated on for ``horizon`` more time units, so that the state and its derivative,
    which contract towards the equilibrium's at rate >= 1, are the equilibrium's to within
    ``exp(-horizon)`` of the transient's sensitivity.

    Args:
        x: (B, D) initial flattened states.
        t_max: time up to which certificates count.
        mt, zf: (D, D) operator ``MT`` and the bias per cell of the flattened field, (D,)
            for the whole batch or (B, D), one per sample (a drive).
        horizon: run-on time of certified samples (None: stop them at once)."""

    def __init__(self, x: torch.Tensor, t_max: float, mt: torch.Tensor, zf: torch.Tensor,
                 horizon: float | None = None):
        b = x.shape[0]
        self.t_max = t_max  # certificates count up to here; unrolled samples then run on
        self.mt, self.zf = mt.detach(), zf.detach()
        # The gate's constants (see check): cells whose self-gain rules a certificate out
        # while linear, and whether the zero state is an equilibrium.
        self.gain_ge1 = self.mt.diagonal() >= 1
        # per sample: whether the zero state is an equilibrium (its bias is zero)
        self.per_sample = self.zf.dim() == 2
        self.zero_settles = ~(self.zf != 0).any(-1) if self.per_sample else \
            torch.full((b,), not bool(self.zf.any()), device=x.device)
        self.idx = torch.arange(b, device=x.device)
        self.rows: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.time = torch.full((b,), float(t_max), dtype=x.dtype, device=x.device)
        self.conv = torch.zeros(b, dtype=torch.bool, device=x.device)
        self.next_try = torch.zeros(b, dtype=x.dtype, device=x.device)
        self.release = torch.full((b,), math.inf, dtype=x.dtype, device=x.device)
        self.horizon = horizon
        self.prev: torch.Tensor | None = None
        self.earliest = 0.0

    def check(self, x: torch.Tensor, t: float) -> torch.Tensor:
        """Finalise the samples of ``x`` (b, D) (the active ones) that settled; return the rest
        (b', D)."""
        if t < self.earliest:
            return x
        done, values = [], []
        # A certified trajectory never leaves its region, so a sample whose region changed
        # since the last check cannot be certified yet: the region test gates the solve.
        # A nonsingular M-matrix has a positive diagonal: a linear cell with a self-gain
        # MT_ii >= 1 (every linear first-layer cell of the Turing templates) rules the
        # certificate out without a solve too. Only the zero state (an equilibrium when z = 0,
        # e.g. an input that sensed nothing) can then still have settled.
        codes = region(x.detach())
        same = (codes == self.prev).all(1) if self.prev is not None else None
        if same is not None:
            hopeless = ((codes == 0) & self.gain_ge1).any(1)
            hopeless &= (x.detach() != 0).any(1) | ~self.zero_settles[self.idx]
        self.prev = codes
        cand = (same & ~hopeless & (self.next_try <= t)).nonzero().squeeze(1) \
            if same is not None and t <= self.t_max else None
        if cand is not None and cand.numel():
            zf = self.zf[self.idx[cand]] if self.per_sample else self.zf
            with torch.no_grad():
                ok, x_e = certify(x.detach()[cand], codes[cand], self.mt, zf)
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

    def result(self, x_left: torch.Tensor) -> _Result:
        """(state (B, D) in the original order, time (B,), converged (B,)), with ``x_left``
        (b', D) the samples still active."""
        idx = torch.cat([i for i, _ in self.rows] + [self.idx])
        val = torch.cat([v for _, v in self.rows] + [x_left])
        return val[torch.argsort(idx)], self.time, self.conv


def _settle_torch(x0: torch.Tensor, mt: torch.Tensor, zf: torch.Tensor, dt: float,
                  t_max: float, check_every: int, horizon: float | None) -> _Result:
    """The fast settle as batched torch ops on flattened states (B, D) (any device; autograd
    through the steps where ``mt``, ``zf`` or ``x0`` require grad): three ``addmm`` per step
    for the whole batch, the settle criterion every ``check_every`` steps on the samples
    still active (``_Tracker``).

    One step of the Shu-Osher SSP-RK3 scheme with Euler stages ``E(u) = u + dt f(u)``:
    ``u1 = E(x)``, ``u2 = 3/4 x + 1/4 E(u1)``, ``x' = 1/3 x + 2/3 E(u2)``."""
    b, d = x0.shape[0], mt.shape[0]
    x = x0.reshape(b, d)
    tracker = _Tracker(x, t_max, mt, zf, horizon)
    if horizon is not None:
        t_max += horizon  # certified samples integrate on for the horizon
    # Each Euler stage E(u) = (1 - dt) u + y(u) (dt MT) + dt z is a single addmm, the blends
    # two lerps. Third order keeps the patterns those of the exact flow at steps near the
    # stability bound, where Euler's first-order error changes a few percent of them
    # (benchmarks/bench_schemes.py measures it).
    w, c_all = dt * mt, dt * zf
    c = c_all  # (D,), or (b, D) of the active samples with a drive
    n_steps = max(1, math.ceil(t_max / dt))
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
            active = x.shape[0]
            x = tracker.check(x, min(step * dt, t_max))
            if x.shape[0] == 0 or tracker.finished(step * dt):
                break
            if c_all.dim() == 2 and x.shape[0] != active:
                c = c_all[tracker.idx]
    return tracker.result(x)


def _compiled_operands(ops: _Operands, dt: float) -> tuple[tuple, tuple]:
    """What ``_kernel.settle_loop`` needs of the templates, as numpy arrays: for the steps, the
    nonzeros of ``w = dt MT`` by column and by diagonal (``_kernel.template_slots``,
    ``_kernel.template_diagonals``), ``c = dt z`` and the stages' constants
    (``_kernel.stage_constants``); for the certificate, the nonzeros of ``MT`` by column and
    ``z`` in float64 and the gate's constants (the ``_Tracker``'s). Built once per operands
    and step (in ``ops.compiled``)."""
    hit = ops.compiled.get(dt)
    if hit is None:
        from neffer.perception._kernel import stage_constants, template_diagonals, template_slots

        mt, zf = ops.mt, ops.zf
        # the tensors of the torch loop: dt * MT and dt * z in x's dtype
        w, c = (dt * mt).numpy(), (dt * zf).numpy()
        starts, dia, margin = template_diagonals(w)
        c_pad = np.zeros(dia.shape[1], c.dtype)  # on the diagonals' padded cells
        c_pad[:len(c)] = c
        steps = (*template_slots(w), starts, dia, margin, c_pad,
                 stage_constants(w.dtype, dt, c))
        cert = (*template_slots(mt.double().numpy()), zf.double().numpy(),
                (mt.diagonal() >= 1).numpy(), not bool(zf.any()))
        hit = ops.compiled[dt] = (steps, cert)
    return hit


def _settle_compiled(ops: _Operands, x0: torch.Tensor, dt: float, t_max: float,
                     check_every: int, zb: torch.Tensor | None = None) -> _Result:
    """The fast settle in one compiled call (``_kernel.settle_loop``, CPU, no autograd through
    the steps): the steps of ``_settle_torch`` with the template map as a sparse matrix, and
    the ``_Tracker``'s gate, certificate and try schedule. At a check without a candidate it
    records the regions for the gate even where no try is due (the tracker skips such a
    check); both gates only rule out states that cannot be certified.

    ``zb`` (B, D): a bias per sample (a drive; None: the templates' ``z`` for all).

    Returns (state (B, D), time (B,), converged (B,))."""
    from neffer.perception._kernel import settle_loop, stage_constants

    steps, cert = _compiled_operands(ops, dt)
    x = x0.reshape(x0.shape[0], -1)
    x = (x.detach() if x.requires_grad else x).numpy().copy()
    n_steps = max(1, math.ceil(t_max / dt))
    dp = steps[3].shape[1]
    if zb is None:
        bias = (np.zeros((0, dp), x.dtype), np.zeros((0, x.shape[1])), np.zeros(0, np.bool_))
    else:
        # dt * z per sample in x's dtype, as the torch loop's c; no stage fuses it away
        c_rows = np.zeros((x.shape[0], dp), x.dtype)
        c_rows[:, :x.shape[1]] = (dt * zb).numpy()
        steps = (*steps[:6], stage_constants(x.dtype, dt, c_rows))
        bias = (c_rows, zb.double().numpy(), ~(zb != 0).any(1).numpy())
    time, conv = settle_loop(x, steps, cert, dt, n_steps, check_every, float(t_max), _BACKOFF,
                             bias)
    return torch.from_numpy(x), torch.from_numpy(time), torch.from_numpy(conv)


def _settle_odeint(net: RDCNN, ops: _Operands, zb: torch.Tensor, x0: torch.Tensor,
                   opts: OdeintSettle, t_max: float, dt: float,
                   drive: torch.Tensor | None) -> _Result:
    """The settle with a torchdiffeq solver: integrate the whole (B, 2, N, N) batch under
    ``net``'s field on a grid of spacing ``opts.check_interval`` and apply the same criterion
    at each grid time; fixed-grid methods step at ``dt`` scaled by their stability region.

    Returns (state (B, D), time (B,), converged (B,))."""
    from torchdiffeq import odeint

    interval = opts.check_interval
    n = max(1, math.ceil(t_max / interval))
    grid = torch.linspace(0.0, n * interval, n + 1, dtype=x0.dtype, device=x0.device)
    # Fixed-grid solvers take the fast settle's step; Euler and the 2-stage methods have a
    # smaller stability region than RK3 (2 against 2.51 on the real axis), so half of it.
    fixed = {"euler": 0.5, "midpoint": 0.5, "heun2": 0.5, "heun3": 1.0, "rk4": 1.0}
    options = {"step_size": dt * fixed[opts.method]} if opts.method in fixed else {}
    fieldf = net if drive is None else (lambda t, x: net(t, x) + drive.detach())
    traj = odeint(fieldf, x0, grid, method=opts.method, rtol=opts.rtol, atol=opts.atol,
                  options=options)
    b = x0.shape[0]
    tracker = _Tracker(x0.reshape(b, -1), t_max, ops.mt, zb)
    x = None
    for k in range(1, n + 1):
        x = traj[k].reshape(b, -1)[tracker.idx]
        x = tracker.check(x, min(float(grid[k]), t_max))
        if x.shape[0] == 0:
            break
    return tracker.result(x)
