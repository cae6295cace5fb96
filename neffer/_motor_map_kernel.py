"""Compiled ``act`` and ``learn`` of the motor map on CPU (numba).

The robot loop calls ``MotorMap.act`` every iteration and ``MotorMap.learn`` most iterations.
At batch 1 their tensors hold 64 units of a few numbers each, so the eager code is tens of
small ops (~1-2 us of dispatch each) and next to no arithmetic; at batch 64 it makes several
passes over (B, N, input_dim) temporaries. Here ``act`` (winners, exploration, clip) and
``learn`` (the gate, the baseline update, the neighbourhood update of every unit, the
amplitude decay, the counters) are one call each, a loop over the robots, updating the buffers
in place through numpy views of the CPU tensors (which share their memory).

They give the eager float64 code's results bit for bit:

- the squared distances ``sum_j (v_j - w_rj)^2`` of the winner search are added in the order
  of ATen's ``cascade_sum`` for a contiguous row (four accumulators of ``lanes``-wide float64
  vectors, the leftover vectors into the first, the leftover scalars, then the lanes in
  order; with scalar accumulators below ``lanes`` terms; the cascade levels above 64 vectors),
  ``lanes`` the width torch's sum kernel was built for (4 here: AVX2, also on an AVX512 CPU;
  ``motor_map._sum_lanes`` finds it by probing), so that near ties go to the same unit;
- ``eps(t) h_rs`` and ``eps_out(t) h'_rs`` are read from a table the torch code's own
  operations computed (``gains``, one row per count t: ``exp(-d2 / (2 sigma^2)) * eps`` for
  the distinct lattice distances ``d2``): torch's float64 ``exp`` is a vector exp (MKL's here)
  that differs from libm's in the last bit for ~5% of arguments, and gives the same value
  whatever the position of an element in a tensor, so a table entry is the eager code's value;
- the rest is the same IEEE operations in the same order (no fastmath: no reassociation, no
  fused multiply-adds).

Private: ``MotorMap.winner`` / ``act`` / ``learn`` pick it for CPU float64 buffers.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

Array = np.ndarray  # in the signatures
_LEVELS = 4  # cascade_sum: levels of partial sums
_ILP = 4  # cascade_sum: accumulators per row


@numba.njit(cache=True, inline="always")
def _ceil_log2(x: int) -> int:  # pragma: no cover - compiled
    # ATen's ceil_log2: 1 up to 2, else the bit length of x - 1
    if x <= 2:
        return 1
    n = 0
    y = x - 1
    while y > 0:
        y >>= 1
        n += 1
    return n


@numba.njit(cache=True, inline="always")
def _add_row(v: Array, w: Array, i: int, lanes: int, acc: Array) -> None:  # pragma: no cover
    # row i of _ILP vectors of (v - w)^2 into the first level of the cascade's accumulators
    for k in range(_ILP):
        base = (i * _ILP + k) * lanes
        for m in range(lanes):
            x = v[base + m] - w[base + m]
            acc[0, k, m] += x * x


@numba.njit(cache=True)
def _dist2_cascade(v: Array, w: Array, lanes: int, acc: Array) -> float:  # pragma: no cover
    # the general case of _dist2 (a vector row of more than 4 * 16 vectors: cascade levels):
    # ATen's row_sum over the (D // lanes) vectors, multi_row_sum with its levels, acc
    # (_LEVELS, _ILP, lanes) scratch
    d = v.shape[0]
    nvec = d // lanes
    rows = nvec // _ILP
    power = max(4, _ceil_log2(rows) // _LEVELS)
    step = 1 << power
    mask = step - 1
    acc[:] = 0.0
    i = 0
    while i + step <= rows:
        for _ in range(step):
            _add_row(v, w, i, lanes, acc)
            i += 1
        for j in range(1, _LEVELS):
            for k in range(_ILP):
                for m in range(lanes):
                    acc[j, k, m] += acc[j - 1, k, m]
                    acc[j - 1, k, m] = 0.0
            if (i & (mask << (j * power))) != 0:
                break
    while i < rows:
        _add_row(v, w, i, lanes, acc)
        i += 1
    for j in range(1, _LEVELS):
        for k in range(_ILP):
            for m in range(lanes):
                acc[0, k, m] += acc[j, k, m]
    for q in range(rows * _ILP, nvec):
        for m in range(lanes):
            x = v[q * lanes + m] - w[q * lanes + m]
            acc[0, 0, m] += x * x
    for k in range(1, _ILP):
        for m in range(lanes):
            acc[0, 0, m] += acc[0, k, m]
    total = 0.0
    for j in range(nvec * lanes, d):
        x = v[j] - w[j]
        total += x * x
    for m in range(lanes):
        total += acc[0, 0, m]
    return total


@numba.njit(cache=True, inline="always")
def _dist2(v: Array, w: Array, lanes: int, p: Array, acc: Array) -> float:  # pragma: no cover
    """``sum_j (v_j - w_j)^2`` of the (D,) rows ``v``, ``w``, added in the order of ATen's
    ``cascade_sum`` with ``lanes``-wide float64 vectors; ``p`` (_ILP * lanes,) and ``acc``
    (_LEVELS, _ILP, lanes) scratch. The partial sums start at 0 as there (``0 + x`` and
    adding an empty level, ``+ 0``, change no sum of squares)."""
    d = v.shape[0]
    if d < lanes:  # scalar_inner_sum: row_sum with scalar accumulators
        rows = d // _ILP
        p0 = p1 = p2 = p3 = 0.0
        for i in range(rows):
            x0 = v[4 * i] - w[4 * i]
            x1 = v[4 * i + 1] - w[4 * i + 1]
            x2 = v[4 * i + 2] - w[4 * i + 2]
            x3 = v[4 * i + 3] - w[4 * i + 3]
            p0 += x0 * x0
            p1 += x1 * x1
            p2 += x2 * x2
            p3 += x3 * x3
        for j in range(rows * _ILP, d):
            x = v[j] - w[j]
            p0 += x * x
        return ((p0 + p1) + p2) + p3
    nvec = d // lanes
    rows = nvec // _ILP
    if rows >= 16:  # the cascade's levels come into play (D >= 64 lanes)
        return _dist2_cascade(v, w, lanes, acc)
    step = _ILP * lanes  # a row of _ILP vectors: element j goes to accumulator j % step
    for m in range(step):
        p[m] = 0.0
    for i in range(rows):
        for m in range(step):
            x = v[i * step + m] - w[i * step + m]
            p[m] += x * x
    for q in range(rows * _ILP, nvec):
        for m in range(lanes):
            x = v[q * lanes + m] - w[q * lanes + m]
            p[m] += x * x
    for k in range(1, _ILP):
        for m in range(lanes):
            p[m] += p[k * lanes + m]
    total = 0.0
    for j in range(nvec * lanes, d):
        x = v[j] - w[j]
        total += x * x
    for m in range(lanes):
        total += p[m]
    return total


@numba.njit(cache=True, inline="always")
def _argmin(v: Array, w_in: Array, lanes: int, p: Array, acc: Array) -> int:  # pragma: no cover
    # argmin over the units r of _dist2(v, w_in[r]): the first minimum, the first NaN if any
    # (torch.argmin)
    best = np.inf
    s = 0
    for r in range(w_in.shape[0]):
        d = _dist2(v, w_in[r], lanes, p, acc)
        if d < best or (d != d and best == best):
            best = d
            s = r
    return s


@numba.njit(cache=True, inline="always")
def _scratch(lanes: int) -> tuple[Array, Array]:  # pragma: no cover - compiled
    # the scratch of _dist2
    return np.empty(_ILP * lanes), np.empty((_LEVELS, _ILP, lanes))


@numba.njit(cache=True)
def dist2(v: Array, w: Array, lanes: int) -> Array:  # pragma: no cover - compiled
    """``sum_j (v_j - w_ij)^2`` (R,) of the (D,) vector ``v`` and the (R, D) rows ``w``, in
    the summation order of torch's ``((v - w) ** 2).sum(-1)`` with ``lanes``-wide vectors
    (see ``_dist2``)."""
    p, acc = _scratch(lanes)
    out = np.empty(w.shape[0])
    for r in range(w.shape[0]):
        out[r] = _dist2(v, w[r], lanes, p, acc)
    return out


@numba.njit(cache=True, inline="always")
def _winners(v: Array, w_in: Array, lanes: int, s: Array) -> None:  # pragma: no cover
    p, acc = _scratch(lanes)
    for i in range(v.shape[0]):
        s[i] = _argmin(v[i], w_in[i], lanes, p, acc)


@numba.njit(cache=True, inline="always")
def _act(v: Array, w_in: Array, w_out: Array, amp: Array, noise: Array, explore: bool,
         low: Array, high: Array, lanes: int, u: Array, s: Array) -> None:  # pragma: no cover
    p, acc = _scratch(lanes)
    for i in range(v.shape[0]):
        k = _argmin(v[i], w_in[i], lanes, p, acc)
        s[i] = k
        for c in range(2):
            x = w_out[i, k, c]
            if explore:
                x = x + amp[i, k, c] * (noise[i, c] * 2.0 - 1.0)
            if x > high[c]:
                x = high[c]
            if x < low[c]:
                x = low[c]
            u[i, c] = x


# _winners and _act for a vector width given as a constant (4, 8: the loops of _dist2 compile
# to unrolled code; one width per function, as LLVM merges the copies of one function that
# differ in a constant, which makes the width a variable again) or as a variable (the others).
# The width is passed to all of them, so that they are called alike.

@numba.njit(cache=True)
def _winners4(v: Array, w_in: Array, lanes: int, s: Array) -> None:  # pragma: no cover
    _winners(v, w_in, 4, s)


@numba.njit(cache=True)
def _winners8(v: Array, w_in: Array, lanes: int, s: Array) -> None:  # pragma: no cover
    _winners(v, w_in, 8, s)


@numba.njit(cache=True)
def _winners_n(v: Array, w_in: Array, lanes: int, s: Array) -> None:  # pragma: no cover
    _winners(v, w_in, lanes, s)


@numba.njit(cache=True)
def _act4(v: Array, w_in: Array, w_out: Array, amp: Array, noise: Array, explore: bool,
          low: Array, high: Array, lanes: int, u: Array, s: Array) -> None:  # pragma: no cover
    _act(v, w_in, w_out, amp, noise, explore, low, high, 4, u, s)


@numba.njit(cache=True)
def _act8(v: Array, w_in: Array, w_out: Array, amp: Array, noise: Array, explore: bool,
          low: Array, high: Array, lanes: int, u: Array, s: Array) -> None:  # pragma: no cover
    _act(v, w_in, w_out, amp, noise, explore, low, high, 8, u, s)


@numba.njit(cache=True)
def _act_n(v: Array, w_in: Array, w_out: Array, amp: Array, noise: Array, explore: bool,
           low: Array, high: Array, lanes: int, u: Array, s: Array) -> None:  # pragma: no cover
    _act(v, w_in, w_out, amp, noise, explore, low, high, lanes, u, s)


def kernels(lanes: int) -> tuple[Callable[..., None], Callable[..., None]]:
    """``(winners, act)`` for ``lanes``-wide vectors (compiled on first call):

    - ``winners(v, w_in, lanes, s)``: the winners ``s`` (B,) int64 ``argmin_r ||v_i -
      w_in_ir||`` (the first minimum, the first NaN if any, as ``torch.argmin``) of the
      (B, D) patterns ``v`` on the (B, N, D) input weights ``w_in`` (``MotorMap.winner``);
    - ``act(v, w_in, w_out, amp, noise, explore, low, high, lanes, u, s)``
      (``MotorMap.act``): the winners ``s`` and the actions ``u`` (B, 2), with ``w_out``,
      ``amp`` (B, N, 2), ``noise`` (B, 2) uniform (read when ``explore``), ``low``, ``high``
      (2,) the action limits: ``u = w_out_s + amp_s * (2 noise - 1)`` (or ``w_out_s``), then
      ``max(min(u, high), low)`` keeping a NaN (``torch.maximum(torch.minimum(u, high),
      low)``).
    """
    return {4: (_winners4, _act4), 8: (_winners8, _act8)}.get(lanes, (_winners_n, _act_n))


@numba.njit(cache=True)
def learn(v: Array, u: Array, winner: Array, drf: Array, active: Array, w_in: Array,
          w_out: Array, amp: Array, b: Array, t: Array, wins: Array, gains: Array,
          classes: Array, per_robot: bool, t_max: int, baseline: bool, baseline_rate: float,
          noise_decay: float, amp_floor: Array, upd: Array) -> int:  # pragma: no cover
    """``MotorMap.learn``, in place on the buffers, writing into ``upd`` (B,) bool where the
    update was applied; returns ``need`` (below).

    ``v`` (B, D), ``u`` (B, 2), ``winner`` (B,) int64 (taken modulo N), ``drf`` (B,),
    ``active`` (B,) bool; the buffers ``w_in`` (B, N, D), ``w_out``, ``amp`` (B, N, 2), ``b``
    (B, N), ``t`` (B,) and ``wins`` (B, N) int64. ``gains`` (K, 2, C): ``eps h`` and
    ``eps_out h'`` for the C distinct lattice distances, ``classes`` (N, N) int64 the distance
    class of the units s, r; its row is ``min(t_i, t_max)`` (``per_robot`` false: the
    tabulated schedule, rows 0..K-1 so far) or robot i's (``per_robot``: K = B). ``baseline``:
    the baseline gate (``drf > b_s``, then ``b_s += baseline_rate (drf - b_s)`` on the active
    robots), else ``drf > 0``; ``amp_floor`` (2,).

    The gates are evaluated before anything is written: when a robot that learns needs a
    table row past the K computed, nothing changes and ``need`` is the largest such row (the
    caller extends the table and calls again); else ``need`` is -1.
    """
    bsz, n, d = w_in.shape
    need = -1
    for i in range(bsz):
        s = winner[i] % n
        bound = b[i, s] if baseline else 0.0
        upd[i] = active[i] and drf[i] > bound
        if upd[i] and not per_robot:
            row = min(t[i], t_max)
            if row < 0:
                raise ValueError("MotorMap.learn: negative update count t")
            if row >= gains.shape[0]:
                need = max(need, row)
    if need >= 0:
        return need
    for i in range(bsz):
        s = winner[i] % n
        if baseline and active[i]:
            b_s = b[i, s]
            b[i, s] = b_s + baseline_rate * (drf[i] - b_s)
        if not upd[i]:
            continue
        row = i if per_robot else min(t[i], t_max)
        for r in range(n):
            k = classes[s, r]
            g_in = gains[row, 0, k]
            g_out = gains[row, 1, k]
            for j in range(d):
                w_in[i, r, j] += (v[i, j] - w_in[i, r, j]) * g_in
            for c in range(2):
                w_out[i, r, c] += (u[i, c] - w_out[i, r, c]) * g_out
        for c in range(2):
            a = amp[i, s, c] * noise_decay
            if a < amp_floor[c]:  # torch.maximum(a, floor): a NaN stays
                a = amp_floor[c]
            amp[i, s, c] = a
        t[i] += 1
        wins[i, s] += 1
    return -1
