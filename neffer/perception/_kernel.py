"""Compiled inner loop of the fast settle on CPU (numba).

At small batches an eager PyTorch op costs ~4-5 us whatever its size, so the 8 ops of one RK3
step on a 50-cell state cost ~40 us of dispatch and next to nothing of arithmetic. This kernel
runs the same Shu-Osher SSP-RK3 steps (``perception.settle._fast_settle``) for a whole check
interval in one call, and returns what the settle criterion's gate needs: each sample's region
code, whether it equals the previous one, and whether a linear cell with self-gain >= 1 rules
the certificate out. Private: ``RDCNN.settle`` picks it for CPU batches without autograd.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _euler(v, w, c, one, y, out):  # pragma: no cover - compiled
    # out = (1 - dt) v + clamp(v) @ (dt MT) + dt z: one explicit Euler stage
    d = v.shape[0]
    for j in range(d):
        y[j] = min(max(v[j], -1.0), 1.0)
        out[j] = one * v[j] + c[j]
    for k in range(d):
        yk = y[k]
        if yk != 0.0:
            for j in range(d):
                out[j] += yk * w[k, j]


@numba.njit(cache=True)
def rk3_steps(x, w, c, dt, n, prev, region, self_gain_ge1, zero_settles):  # pragma: no cover
    """Advance every row of ``x`` (b, D), in place, by ``n`` SSP-RK3 steps of size ``dt``
    (``w = dt MT``, ``c = dt z``); write the region codes into ``region`` (b, D) int8 and
    return (same (b,), hopeless (b,)): region equal to ``prev``, and certificate ruled out."""
    b, d = x.shape
    one = 1.0 - dt
    y = np.empty(d, x.dtype)
    e = np.empty(d, x.dtype)
    u = np.empty(d, x.dtype)
    same = np.empty(b, np.bool_)
    hopeless = np.empty(b, np.bool_)
    for i in range(b):
        xi = x[i]
        for _ in range(n):
            _euler(xi, w, c, one, y, e)
            _euler(e, w, c, one, y, u)
            for j in range(d):
                u[j] = xi[j] + 0.25 * (u[j] - xi[j])
            _euler(u, w, c, one, y, e)
            for j in range(d):
                xi[j] = xi[j] + (2.0 / 3.0) * (e[j] - xi[j])
        s = True
        blocked = False
        nonzero = False
        for j in range(d):
            r = 1 if xi[j] >= 1.0 else (-1 if xi[j] <= -1.0 else 0)
            region[i, j] = r
            if r != prev[i, j]:
                s = False
            if r == 0 and self_gain_ge1[j]:
                blocked = True
            if xi[j] != 0.0:
                nonzero = True
        same[i] = s
        hopeless[i] = blocked and (nonzero or not zero_settles)
    return same, hopeless


def advance(x: np.ndarray, w: np.ndarray, c: np.ndarray, dt: float, n: int, prev: np.ndarray,
            self_gain_ge1: np.ndarray, zero_settles: bool
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rk3_steps`` with a fresh region array: returns (region, same, hopeless)."""
    region = np.empty(x.shape, np.int8)
    same, hopeless = rk3_steps(x, w, c, x.dtype.type(dt), n, prev, region, self_gain_ge1,
                               zero_settles)
    return region, same, hopeless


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
        xn = x[n]
        exact = True
        for i in range(d):  # f = -x + clamp(x) @ MT + z
            s = z[i] - xn[i]
            for k in range(d):
                s += min(max(xn[k], -1.0), 1.0) * mt[k, i]
            f[i] = s
            if s != 0.0:
                exact = False
        if exact:
            ok[n] = True
            x_e[n] = xn
            continue
        for i in range(d):  # J[i, k] = MT[k, i] lin_k - delta_ik
            for k in range(d):
                g = mt[k, i] if region[n, k] == 0 else 0.0
                jac[i, k] = g - (1.0 if i == k else 0.0)
                neg_jhat[i, k] = (1.0 - g) if i == k else -abs(g)
            w[i] = 1.0
        if not (_solve(jac, f) and _solve(neg_jhat, w)):
            x_e[n] = xn
            continue
        r = 0.0
        good = True
        for i in range(d):
            x_e[n, i] = xn[i] - f[i]
            if not (w[i] > 0.0) or not np.isfinite(x_e[n, i]):
                good = False
            else:
                r = max(r, abs(f[i]) / w[i])
        if good:
            for i in range(d):
                xe = x_e[n, i]
                margin = 1.0 - abs(xe) if region[n, i] == 0 else xe * region[n, i] - 1.0
                if w[i] * r > margin:
                    good = False
                    break
        ok[n] = good
    return ok, x_e
