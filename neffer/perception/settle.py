"""The settle drivers of ``RDCNN.settle`` and their option objects.

Each solver is a frozen option object holding only its own parameters (the diffrax habit),
checked when it is built:

- ``FastSettle``: the project's batched Shu-Osher SSP-RK3 settle of the flattened field
  ``dx/dt = f(x) = -x + y @ MT + z`` (``_fast_settle``), as a loop of torch ops or compiled
  whole (numba, ``_fast_settle_numba``);
- ``OdeintSettle``: a torchdiffeq solver on a check grid (``_odeint_settle``).

``_DRIVERS`` maps each option type to its driver (the habit of torchdiffeq's ``SOLVERS``);
every driver runs a (B, 2, N, N) batch and returns ``(state (B, D), time (B,), converged (B,))``,
D = 2 N^2, with the settle criterion (``_certificate``) applied by a ``_Tracker`` (the compiled
settle, ``_kernel.settle_loop``, applies it on the same schedule itself).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from neffer.perception._certificate import _certify, _region

if TYPE_CHECKING:
    from neffer.perception.rdcnn import RDCNN

__all__ = ["FastSettle", "OdeintSettle"]

_BACKOFF = 0.15
# kernel="auto" on CPU: the compiled loop runs on one thread at ~0.035 ms per pattern whatever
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
# FastSettle default), scaled by their own stability region (see _odeint_settle).
_FIXED_STEP_SAFETY = 0.9


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# ------------------------------------------------------------------------------ option objects
@dataclass(frozen=True)
class FastSettle:
    """The project's fast settle: batched explicit Shu-Osher SSP-RK3 on the flattened states,
    the settle certificate every ``check_every`` steps on the samples still active.

    Attributes:
        dt: the RK3 step (None: ``dt_safety * RDCNN.stability_bound()``); a step above the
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


# ------------------------------------------------------------------------------ drivers
def _run_fast(net: RDCNN, x0: torch.Tensor, opts: FastSettle, t_max: float, tracking: bool,
              grad: str, grad_tol: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``FastSettle`` driver: pick the step and the inner loop, run ``_fast_settle``."""
    bound = net.stability_bound()
    if opts.dt is None:
        dt = opts.dt_safety * bound
    elif opts.dt <= bound:
        dt = opts.dt
    else:
        raise ValueError(f"FastSettle.dt={opts.dt!r} is outside (0, {bound:.4g}]: above the "
                         f"explicit stability bound of these templates the fast settle diverges")
    unrolled = tracking and grad == "unrolled"
    with torch.set_grad_enabled(unrolled):
        # ln(1/tol) for the state plus as much again for the transient's sensitivity,
        # which can exceed the state's distance to equilibrium by as much.
        horizon = 2 * math.log(1 / grad_tol) if unrolled else None
        kernel = opts.kernel
        if kernel == "auto":
            kernel = "numba" if (x0.device.type == "cpu" and horizon is None and (
                x0.shape[0] <= _NUMBA_MAX_BATCH
                or torch.get_num_threads() < _TORCH_MIN_THREADS)) else "torch"
        elif kernel == "numba" and (x0.device.type != "cpu" or horizon is not None):
            raise ValueError("FastSettle(kernel='numba') runs on CPU tensors without autograd "
                             "through the steps (not with grad='unrolled')")
        return _fast_settle(net, x0, dt, t_max, opts.check_every, horizon, kernel)


def _run_odeint(net: RDCNN, x0: torch.Tensor, opts: OdeintSettle, t_max: float,
                tracking: bool, grad: str,
                grad_tol: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``OdeintSettle`` driver: ``_odeint_settle`` without autograd (the settled state gets
    its gradient from the equilibrium, ``grad="implicit"`` or ``"adjoint"``)."""
    if tracking and grad == "unrolled":
        raise ValueError("grad='unrolled' backpropagates through the fast settle's RK3 steps: "
                         "use solver=FastSettle() with it, or grad='implicit' or 'adjoint' "
                         "with OdeintSettle")
    dt = _FIXED_STEP_SAFETY * net.stability_bound()
    with torch.no_grad():
        return _odeint_settle(net, x0, opts.method, t_max, opts.rtol, opts.atol,
                              opts.check_interval, dt)


_Driver = Callable[..., tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
_DRIVERS: dict[type, _Driver] = {FastSettle: _run_fast, OdeintSettle: _run_odeint}


# ------------------------------------------------------------------------------ machinery
def _rk3_bound(lams: torch.Tensor) -> float:
    """Largest h such that ``|R(h' l)| <= 1`` for every h' <= h and every eigenvalue in
    ``lams`` (complex, any shape (K,)), for the stability polynomial
    ``R(q) = 1 + q + q^2/2 + q^3/6`` of 3-stage 3rd-order Runge-Kutta."""
    h = torch.logspace(-5, math.log10(3.0 / float(lams.abs().min())), 4000, dtype=torch.float64)
    q = h.unsqueeze(1) * lams.unsqueeze(0)
    unstable = ((1 + q + q * q / 2 + q * q * q / 6).abs() > 1 + 1e-12).any(1)
    first = int(unstable.to(torch.int8).argmax()) if bool(unstable.any()) else len(h)
    return float(h[first - 1]) if first > 0 else 0.0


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
        mt, zf: (D, D) operator ``MT`` and (D,) bias per cell of the flattened field.
        horizon: run-on time of certified samples (None: stop them at once)."""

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
        region = _region(x.detach())
        same = (region == self.prev).all(1) if self.prev is not None else None
        if same is not None:
            hopeless = ((region == 0) & self.gain_ge1).any(1)
            if self.zero_settles:
                hopeless &= (x.detach() != 0).any(1)
        self.prev = region
        cand = (same & ~hopeless & (self.next_try <= t)).nonzero().squeeze(1) \
            if same is not None and t <= self.t_max else None
        if cand is not None and cand.numel():
            with torch.no_grad():
                ok, x_e = _certify(x.detach()[cand], region[cand], self.mt, self.zf)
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
        """(state (B, D) in the original order, time (B,), converged (B,)), with ``x_left``
        (b', D) the samples still active."""
        idx = torch.cat([i for i, _ in self.rows] + [self.idx])
        val = torch.cat([v for _, v in self.rows] + [x_left])
        return val[torch.argsort(idx)], self.time, self.conv


def _fast_settle(net: RDCNN, x0: torch.Tensor, dt: float, t_max: float, check_every: int,
                 horizon: float | None, kernel: str):
    """Batched SSP-RK3 on flattened states (B, D): three ``addmm`` per step for the whole
    batch (``kernel="torch"``) or the whole settle compiled (``"numba"``, CPU, no autograd:
    ``_fast_settle_numba``), the settle criterion every ``check_every`` steps on the samples
    still active.

    One step of the Shu-Osher SSP-RK3 scheme with Euler stages ``E(u) = u + dt f(u)``:
    ``u1 = E(x)``, ``u2 = 3/4 x + 1/4 E(u1)``, ``x' = 1/3 x + 2/3 E(u2)``.

    Returns (state (B, D), time (B,), converged (B,))."""
    if kernel == "numba":
        return _fast_settle_numba(net, x0, dt, t_max, check_every)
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


def _numba_operands(net: RDCNN, dtype: torch.dtype, dt: float) -> tuple[tuple, tuple]:
    """What ``_kernel.settle_loop`` needs of the templates, as numpy arrays: for the steps, the
    nonzeros of ``w = dt MT`` by column and by diagonal (``_kernel.template_slots``,
    ``_kernel.template_diagonals``), ``c = dt z`` and the stages' constants
    (``_kernel.stage_constants``); for the certificate, the nonzeros of
    ``MT`` by column and ``z`` in float64 and the gate's constants (the ``_Tracker``'s). Built
    once per templates, dtype and step (in ``net._cache``, keyed like ``RDCNN.operator``, on
    ``z`` too)."""
    key = (net.A._version, net.A.data_ptr(), net.z._version, net.z.data_ptr(), dtype, dt)
    if net._cache.get("numba_key") != key:
        from neffer.perception._kernel import stage_constants, template_diagonals, template_slots

        with torch.no_grad():
            mt, zf = net._flat(dtype)
            mt, zf = mt.detach(), zf.detach()
            # the tensors of the torch loop: dt * MT and dt * z in x's dtype
            w, c = (dt * mt).numpy(), (dt * zf).numpy()
            starts, dia, margin = template_diagonals(w)
            c_pad = np.zeros(dia.shape[1], c.dtype)  # on the diagonals' padded cells
            c_pad[:len(c)] = c
            mt64 = mt.double().numpy()
            steps = (*template_slots(w), starts, dia, margin, c_pad,
                     stage_constants(w.dtype, dt, c))
            cert = (*template_slots(mt64), zf.double().numpy(),
                    (mt.diagonal() >= 1).numpy(), not bool(zf.any()))
        net._cache.update(numba_key=key, numba=(steps, cert))
    return net._cache["numba"]


def _fast_settle_numba(net: RDCNN, x0: torch.Tensor, dt: float, t_max: float,
                       check_every: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``_fast_settle`` in one compiled call (``_kernel.settle_loop``): the same steps, with
    the template map as a sparse matrix, and the ``_Tracker``'s gate, certificate and try
    schedule, on CPU without autograd through the steps. (One difference from the torch loop,
    kept from the compiled loop's first version: a check with no candidate records the regions
    for the gate even before the next try is due, where the tracker skips the check.)

    Returns (state (B, D), time (B,), converged (B,))."""
    from neffer.perception._kernel import settle_loop

    steps, cert = _numba_operands(net, x0.dtype, dt)
    x = x0.detach().reshape(x0.shape[0], -1).numpy().copy()
    n_steps = max(1, math.ceil(t_max / dt))
    time, conv = settle_loop(x, steps, cert, dt, n_steps, check_every, float(t_max), _BACKOFF)
    return torch.from_numpy(x), torch.from_numpy(time), torch.from_numpy(conv)


def _odeint_settle(net: RDCNN, x0: torch.Tensor, method: str, t_max: float, rtol: float,
                   atol: float, interval: float, dt: float):
    """The settle with a torchdiffeq solver: integrate the whole (B, 2, N, N) batch on a grid of
    spacing ``interval`` and apply the same criterion at each grid time; fixed-grid methods
    step at ``dt`` scaled by their stability region.

    Returns (state (B, D), time (B,), converged (B,))."""
    from torchdiffeq import odeint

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
