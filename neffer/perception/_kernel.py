"""Compiled settle loop of the fast settle on CPU (numba).

At small batches an eager PyTorch op costs ~4-5 us whatever its size, so the 8 ops of one RK3
step on a 50-cell state cost ~40 us of dispatch and next to nothing of arithmetic, and the
tracker's tensor bookkeeping between check intervals costs as much again. ``settle_loop`` runs
the whole settle of ``perception.settle._fast_settle`` in one call: the Shu-Osher SSP-RK3
steps, the region gate, the certificate tries and their back-off schedule, and the retirement
of settled samples, with exactly the schedule of ``perception.settle._Tracker`` (so the
torch-free path returns what the tracker-driven loop returned, bit for bit).

The template map is applied as a sparse matrix: every row of ``MT`` has at most 18 nonzeros
(two layers x 3 x 3 taps), 6 for the Turing templates, against D = 2 N^2 = 50 dense columns.
``csr_columns`` stores ``w = dt MT`` column by column, row indices ascending, so each output
cell sums its nonzero terms in the order of the dense column-order loop; the skipped terms are
exact zeros (``y_k * 0``), which do not change a float sum (they could only turn a ``-0.0``
into ``+0.0``, and an Euler stage's sum starts from ``(1 - dt) x + dt z``, which is ``-0.0``
only where ``z`` is ``-0.0``). Private: ``RDCNN.settle`` picks it for CPU batches without
autograd through the steps.
"""

from __future__ import annotations

import numba
import numpy as np


def csr_columns(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nonzeros of the (D, D) matrix ``w`` by column: (ptr (D + 1,), rows (nnz,),
    values (nnz,)), column j's entries ``w[rows[p], j]`` for p in ``ptr[j]:ptr[j + 1]``, rows
    ascending (the order in which ``y @ w`` sums them in a column-order loop)."""
    cols, rows = np.nonzero(w.T)  # row-major over w.T: by column of w, rows ascending
    ptr = np.zeros(w.shape[1] + 1, np.int64)
    np.cumsum(np.bincount(cols, minlength=w.shape[1]), out=ptr[1:])
    return ptr, rows.astype(np.int64), np.ascontiguousarray(w[rows, cols])


@numba.njit(cache=True, inline="always")
def _euler(v, ptr, rows, vals, c, one, y, out):  # pragma: no cover - compiled
    # out = (1 - dt) v + clamp(v) @ (dt MT) + dt z: one explicit Euler stage, the matrix
    # product summed over each column's nonzeros in row order
    d = v.shape[0]
    for j in range(d):
        y[j] = min(max(v[j], -1.0), 1.0)
    for j in range(d):
        out[j] = one * v[j] + c[j]
        for p in range(ptr[j], ptr[j + 1]):
            out[j] += y[rows[p]] * vals[p]


@numba.njit(cache=True, inline="always")
def _rk3(xi, ptr, rows, vals, c, one, n, y, e, u):  # pragma: no cover - compiled
    # n Shu-Osher SSP-RK3 steps of the state xi, in place
    d = xi.shape[0]
    for _ in range(n):
        _euler(xi, ptr, rows, vals, c, one, y, e)
        _euler(e, ptr, rows, vals, c, one, y, u)
        for j in range(d):
            u[j] = xi[j] + 0.25 * (u[j] - xi[j])
        _euler(u, ptr, rows, vals, c, one, y, e)
        for j in range(d):
            xi[j] = xi[j] + (2.0 / 3.0) * (e[j] - xi[j])


@numba.njit(cache=True)
def _solve(a, rhs):  # pragma: no cover - compiled
    """Solve a x = rhs in place (a (D, D) overwritten) by LU with partial pivoting; returns
    False when a pivot vanishes (singular)."""
    d = a.shape[0]
    for k in range(d):
        p = k
        for i in range(k + 1, d):
            if abs(a[i, k]) > abs(a[p, k]):
                p = i
        if a[p, k] == 0.0:
            return False
        if p != k:
            for j in range(d):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            rhs[k], rhs[p] = rhs[p], rhs[k]
        for i in range(k + 1, d):
            f = a[i, k] / a[k, k]
            if f != 0.0:
                for j in range(k, d):
                    a[i, j] -= f * a[k, j]
                rhs[i] -= f * rhs[k]
    for k in range(d - 1, -1, -1):
        s = rhs[k]
        for j in range(k + 1, d):
            s -= a[k, j] * rhs[j]
        rhs[k] = s / a[k, k]
    return True


@numba.njit(cache=True)
def _certify_one(xn, region, mt, z, x_e, jac, neg_jhat, f, w):  # pragma: no cover - compiled
    """The settle certificate of ``perception._certificate._certify`` for one state ``xn``
    (D,) in ``region`` (D,): returns ok and writes the region equilibrium into ``x_e`` (D,)
    (``jac``, ``neg_jhat`` (D, D), ``f``, ``w`` (D,) float64 are scratch)."""
    d = xn.shape[0]
    exact = True
    for i in range(d):  # f = -x + clamp(x) @ MT + z
        s = z[i] - xn[i]
        for k in range(d):
            s += min(max(xn[k], -1.0), 1.0) * mt[k, i]
        f[i] = s
        if s != 0.0:
            exact = False
    if exact:
        for i in range(d):
            x_e[i] = xn[i]
        return True
    for i in range(d):  # J[i, k] = MT[k, i] lin_k - delta_ik
        for k in range(d):
            g = mt[k, i] if region[k] == 0 else 0.0
            jac[i, k] = g - (1.0 if i == k else 0.0)
            neg_jhat[i, k] = (1.0 - g) if i == k else -abs(g)
        w[i] = 1.0
    if not (_solve(jac, f) and _solve(neg_jhat, w)):
        for i in range(d):
            x_e[i] = xn[i]
        return False
    r = 0.0
    good = True
    for i in range(d):
        x_e[i] = xn[i] - f[i]
        if not (w[i] > 0.0) or not np.isfinite(x_e[i]):
            good = False
        else:
            r = max(r, abs(f[i]) / w[i])
    if good:
        for i in range(d):
            xe = x_e[i]
            margin = 1.0 - abs(xe) if region[i] == 0 else xe * region[i] - 1.0
            if w[i] * r > margin:
                return False
    return good


@numba.njit(cache=True)
def certify(x, region, mt, z):  # pragma: no cover - compiled
    """The settle certificate of ``perception._certificate._certify`` for (b, D) states:
    returns (ok (b,) bool, x_e (b, D)). Same mathematics, one sample at a time."""
    b, d = x.shape
    ok = np.zeros(b, np.bool_)
    x_e = np.empty_like(x)
    jac = np.empty((d, d), np.float64)
    neg_jhat = np.empty((d, d), np.float64)
    f = np.empty(d, np.float64)
    w = np.empty(d, np.float64)
    for n in range(b):
        ok[n] = _certify_one(x[n], region[n], mt, z, x_e[n], jac, neg_jhat, f, w)
    return ok, x_e


@numba.njit(cache=True, inline="always")
def _record(prev, region, active, n_active):  # pragma: no cover - compiled
    # prev[i] = region[i] for the active samples
    for a in range(n_active):
        i = active[a]
        for j in range(prev.shape[1]):
            prev[i, j] = region[i, j]


@numba.njit(cache=True)
def settle_loop(x, ptr, rows, vals, c, dt, dt_f, n_steps, check_every, t_max, backoff,
                mt, z, gain_ge1, zero_settles):  # pragma: no cover - compiled
    """The whole fast settle of the (b, D) states ``x``, in place: every ``check_every``
    SSP-RK3 steps (``w = dt MT`` by column in ``ptr, rows, vals``, ``c = dt z``; ``dt`` the
    step as a float, ``dt_f`` as x's dtype) the region gate and certificate tries of
    ``_Tracker.check`` (``mt``, ``z`` float64 for the certificate, ``gain_ge1`` (D,) the cells
    whose self-gain rules a linear certificate out, ``zero_settles`` whether z = 0). On return
    the settled rows of ``x`` hold their equilibria and the others their state at ``t_max``;
    returns (time (b,) in x's dtype, converged (b,) bool)."""
    b, d = x.shape
    one = 1.0 - dt_f
    cast = np.empty(2, x.dtype)  # rounds times to x's dtype
    time = np.full(b, t_max, x.dtype)
    conv = np.zeros(b, np.bool_)
    next_try = np.zeros(b, x.dtype)
    prev = np.empty((b, d), np.int8)
    region = np.empty((b, d), np.int8)
    cand = np.zeros(b, np.bool_)
    active = np.arange(b)
    n_active = b
    y = np.empty(d, x.dtype)
    e = np.empty(d, x.dtype)
    u = np.empty(d, x.dtype)
    x_e = np.empty(d, x.dtype)
    jac = np.empty((d, d), np.float64)
    neg_jhat = np.empty((d, d), np.float64)
    f = np.empty(d, np.float64)
    wv = np.empty(d, np.float64)
    have_prev = False
    earliest = 0.0
    step = 0
    while step < n_steps:
        k = min(check_every, n_steps - step)
        any_cand = False
        for a in range(n_active):
            i = active[a]
            xi = x[i]
            _rk3(xi, ptr, rows, vals, c, one, k, y, e, u)
            # the gate: region codes, unchanged since the last check, not ruled out
            same = have_prev
            blocked = False
            nonzero = False
            for j in range(d):
                r = 1 if xi[j] >= 1.0 else (-1 if xi[j] <= -1.0 else 0)
                region[i, j] = r
                if r != prev[i, j]:
                    same = False
                if r == 0 and gain_ge1[j]:
                    blocked = True
                if xi[j] != 0.0:
                    nonzero = True
            cand[i] = same and not (blocked and (nonzero or not zero_settles))
            any_cand = any_cand or cand[i]
        step += k
        if have_prev and step < n_steps and not any_cand:
            _record(prev, region, active, n_active)  # no candidate: only record the regions
            continue
        t = min(step * dt, t_max)
        if t < earliest:
            continue  # no sample is due for a try yet (the regions are not recorded)
        _record(prev, region, active, n_active)
        if not have_prev:
            have_prev = True  # the first check only records the regions
        elif t <= t_max:
            # the tracker's times and try schedule are tensors of x's dtype, compared with
            # t in that dtype
            cast[0] = t
            cast[1] = t + backoff * t
            t_x, retry = cast[0], cast[1]
            kept = 0
            for a in range(n_active):
                i = active[a]
                settled = False
                if cand[i] and next_try[i] <= t_x:
                    # a failed try mostly means the region's equilibrium lies outside it:
                    # back off by a fraction of t
                    next_try[i] = retry
                    if _certify_one(x[i], region[i], mt, z, x_e, jac, neg_jhat, f, wv):
                        time[i] = t_x
                        conv[i] = True
                        for j in range(d):
                            x[i, j] = x_e[j]
                        settled = True
                if not settled:
                    active[kept] = i
                    kept += 1
            n_active = kept
        if n_active == 0:
            break
        earliest = np.inf
        for a in range(n_active):
            earliest = min(earliest, float(next_try[active[a]]))
    return time, conv
