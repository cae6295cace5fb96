"""The compiled settle loop of the fast settle on CPU (numba).

At small batches an eager PyTorch op costs ~4-5 us whatever its size, so the 8 ops of one RK3
step on a 50-cell state cost ~40 us of dispatch and next to nothing of arithmetic, and the
tracker's tensor bookkeeping between check intervals costs as much again. ``settle_loop`` runs
the whole settle of ``neffer.perception.settle`` (the torch loop ``_settle_torch`` with its
``_Tracker``) in one call: the Shu-Osher SSP-RK3 steps, the region gate, the certificate tries
and their back-off schedule, and the retirement of settled samples.

The template map is applied as a sparse matrix: every row of ``MT`` has at most 18 nonzeros
(two layers x 3 x 3 taps), 6 for the Turing templates, against D = 2 N^2 = 50 dense columns.
Each output cell adds its terms ``y_k (dt MT)[k, j]`` in ascending k to the initial value
``(1 - dt) x_j + dt z_j`` rounded to the dtype; the terms left out, and the zero-weight
padding, are exact zeros ``y_k * 0``, which do not change a float sum. Two layouts of the
nonzeros, for the two ways the steps run in SIMD lanes:

- ``template_slots``: per column, in row order (ELL), for blocks of up to ``_LANES`` samples
  stored cell-major, (D, lanes), whose inner loops run over the samples (the same operations
  in the same order for every sample);
- ``template_diagonals``: by diagonal ``k - j`` (DIA, 7 diagonals for the Turing templates),
  for one sample at a time, whose inner loops run over the cells; used while fewer than
  ``_MIN_BLOCK`` samples are active (the last, slow samples of any batch), where lanes over
  samples would run mostly empty.

Both add the same terms in the same order with the same roundings, so a sample's steps give
the same bits whichever layout runs them: a sample settles to the same state, time and flag
alone and in any batch. ``tests/_perception_reference.py`` holds the plain dense loop the two
are tested against. ``settle`` picks this loop for CPU batches without autograd through the
steps.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.core import types
from numba.extending import intrinsic

_GROUP = 6  # template terms summed per pass over a block (the Turing templates' count)
_LANES = 64  # samples per block at most (128 runs no faster per sample)
_MIN_BLOCK = 16  # fewer active samples than this run one at a time
_VEC = 8  # SIMD width (floats) that block lanes and padded cells are rounded up to


@intrinsic
def _fma(typingctx, a, b, c):  # pragma: no cover - compiled
    # a * b + c rounded once (LLVM's fma, which the loop vectorizer keeps as a SIMD fma)
    if not (isinstance(a, types.Float) and a == b == c):
        return None

    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return a(a, b, c), codegen


def stage_constants(dtype: np.dtype, dt: float, c: np.ndarray) -> tuple[float, float, bool]:
    """The constants of an Euler stage's first term ``(1 - dt) v + dt z`` for states of numpy
    ``dtype`` with the step ``dt`` (``c = dt z`` in that dtype): ``(one, mdt, fused)`` with
    ``one = 1 - dt_f`` in float64 (``dt_f``: dt rounded to the dtype) and ``mdt = -dt_f``.

    The stages compute that term in float64 and round it to the dtype. Where ``fused`` is
    True they compute it as the single-rounding ``fma(mdt, v, v)`` in the dtype instead, with
    the same bits: the states are float32, ``z = +0.0``, and ``one`` has at most 29 significant
    bits (so for ``dt_f >= 2^-6``), so that the float64 product ``one * v`` of a 24-bit ``v``
    is exact, ``+ 0.0`` leaves it so (a ``-0.0`` product becomes ``+0.0``, as the fma's
    ``-dt_f * -0.0 + -0.0`` does) and the value rounded to float32 is the exact
    ``v - dt_f v`` rounded once, which is the fma's. The fma runs in float32 SIMD lanes where
    the float64 term needs conversions and lanes of half the width."""
    dt_f = dtype.type(dt)
    one = 1.0 - float(dt_f)
    mantissa = math.frexp(one)[0]
    fused = (dtype == np.float32 and not c.any() and not np.signbit(c).any()
             and mantissa * 2.0**29 == math.floor(mantissa * 2.0**29))
    return one, -dt_f, fused


def template_slots(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nonzeros of the (D, D) matrix ``w`` column by column, in row order, padded with
    zero weights to a common count W (a multiple of ``_GROUP``): (rows (W, D) int64,
    values (W, D)), column j's q-th term ``values[q, j] * y[rows[q, j]]``."""
    d = w.shape[1]
    width = max(_GROUP, -(-int((w != 0).sum(0).max()) // _GROUP) * _GROUP)
    rows = np.zeros((width, d), np.int64)
    vals = np.zeros((width, d), w.dtype)
    for j in range(d):
        nz = np.flatnonzero(w[:, j])
        rows[:len(nz), j], vals[:len(nz), j] = nz, w[nz, j]
        rows[len(nz):, j] = nz[-1] if len(nz) else 0  # padding: weight 0 on a valid row
    return rows, vals


def template_diagonals(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The nonzero diagonals of the (D, D) matrix ``w``, ascending offset ``o = k - j``, on
    cells padded to Dp (a multiple of ``_VEC``): (starts (n,) uint64, values (n, Dp),
    margin M): column j's term on diagonal q is ``values[q, j] * y_pad[starts[q] + j]``, with
    ``y_pad`` (Dp + 2 M,) holding ``y`` at ``M:M + D`` and zeros elsewhere (``starts = M + o``).
    """
    d = w.shape[0]
    k, j = np.nonzero(w)
    offsets = np.unique(k - j)
    margin = int(np.abs(offsets).max()) if len(offsets) else 0
    dp = -(-d // _VEC) * _VEC
    vals = np.zeros((len(offsets), dp), w.dtype)
    for q, o in enumerate(offsets):
        cols = np.arange(max(0, -o), min(d, d - o))
        vals[q, cols] = w[cols + o, cols]
    return (margin + offsets).astype(np.uint64), vals, margin


@numba.njit(cache=True, inline="always")
def _euler_one(v, starts, dia, c, lin, y_pad, margin, out):  # pragma: no cover - compiled
    # out = (1 - dt) v + clamp(v) @ (dt MT) + dt z: one explicit Euler stage of one sample, on
    # padded cells (Dp,), each cell's terms added by ascending diagonal (ascending k); the
    # indices are unsigned so that the loops compile to SIMD code without wraparound checks;
    # lin = stage_constants(...): the first term stays in float64 here, where the clamp
    # converts v anyway (its fma form runs slower on one sample's cells)
    one = lin[0]
    dp = numba.uint64(v.shape[0])
    mu = numba.uint64(margin)
    for j in range(dp):
        y_pad[mu + j] = min(max(v[j], -1.0), 1.0)
        out[j] = one * v[j] + c[j]
    for q in range(starts.shape[0]):
        base = starts[q]
        for j in range(dp):
            out[j] += y_pad[base + j] * dia[q, j]


@numba.njit(cache=True)
def _rk3_one(x, i, starts, dia, c, lin, margin, n, xp, y_pad, e, u):  # pragma: no cover
    # n Shu-Osher SSP-RK3 steps of the sample x[i], in place, in the padded buffers xp, e, u
    # (Dp,) and y_pad (Dp + 2 margin,), whose padding cells hold zeros (and keep them: their
    # c and weights are 0)
    d, dp = x.shape[1], xp.shape[0]
    for j in range(d):
        xp[j] = x[i, j]
    for _ in range(n):
        _euler_one(xp, starts, dia, c, lin, y_pad, margin, e)
        _euler_one(e, starts, dia, c, lin, y_pad, margin, u)
        for j in range(dp):
            u[j] = xp[j] + 0.25 * (u[j] - xp[j])
        _euler_one(u, starts, dia, c, lin, y_pad, margin, e)
        for j in range(dp):
            xp[j] = xp[j] + (2.0 / 3.0) * (e[j] - xp[j])
    for j in range(d):
        x[i, j] = xp[j]


@numba.njit(cache=True, inline="always")
def _add_group(a, y, s, k0, k1, k2, k3, k4, k5, w0, w1, w2, w3, w4, w5):  # pragma: no cover
    # a plus the group's six terms y[k, s] * w, added one at a time in slot order
    a += y[k0, s] * w0
    a += y[k1, s] * w1
    a += y[k2, s] * w2
    a += y[k3, s] * w3
    a += y[k4, s] * w4
    a += y[k5, s] * w5
    return a


@numba.njit(cache=True, inline="always")
def _euler_block(v, rows, vals, c, lin, lo, hi, y, out, nb, cb, per):  # pragma: no cover
    # _euler_one for a block: v, y, out (D, lanes), the terms by column slots
    # (template_slots); the loops over the first nb lanes are the SIMD ones (``lo``, ``hi``:
    # -1 and 1 in the dtype, so that the clamp stays in it)
    one, mdt, fused = lin
    d = v.shape[0]
    for j in range(d):
        for s in range(nb):
            y[j, s] = min(max(v[j, s], lo), hi)
    for j in range(d):
        for q0 in range(0, rows.shape[0], _GROUP):
            k0, k1, k2 = rows[q0, j], rows[q0 + 1, j], rows[q0 + 2, j]
            k3, k4, k5 = rows[q0 + 3, j], rows[q0 + 4, j], rows[q0 + 5, j]
            w0, w1, w2 = vals[q0, j], vals[q0 + 1, j], vals[q0 + 2, j]
            w3, w4, w5 = vals[q0 + 3, j], vals[q0 + 4, j], vals[q0 + 5, j]
            if q0 > 0:
                for s in range(nb):
                    out[j, s] = _add_group(out[j, s], y, s, k0, k1, k2, k3, k4, k5,
                                           w0, w1, w2, w3, w4, w5)
            elif fused:  # the first group starts from the rest of the stage
                for s in range(nb):
                    out[j, s] = _add_group(_fma(mdt, v[j, s], v[j, s]), y, s,
                                           k0, k1, k2, k3, k4, k5, w0, w1, w2, w3, w4, w5)
            elif per:  # a bias per sample (a drive): the lanes' own dt z, cb (D, lanes)
                for s in range(nb):
                    out[j, s] = one * v[j, s] + cb[j, s]
                    out[j, s] = _add_group(out[j, s], y, s, k0, k1, k2, k3, k4, k5,
                                           w0, w1, w2, w3, w4, w5)
            else:
                cj = c[j]
                for s in range(nb):
                    out[j, s] = one * v[j, s] + cj  # rounded to the dtype (one is float64)
                    out[j, s] = _add_group(out[j, s], y, s, k0, k1, k2, k3, k4, k5,
                                           w0, w1, w2, w3, w4, w5)


@numba.njit(cache=True, inline="always")
def _rk3_lanes(xb, rows, vals, c, lin, lo, hi, quarter, y, e, u, n, nb, cb,
               per):  # pragma: no cover
    # n SSP-RK3 steps of the first nb lanes of the block xb (D, lanes), in place. The first
    # blend is in the dtype (``quarter`` = 0.25 in it): 0.25 (u - x) is exact, and x plus it
    # rounds once to the dtype as the float64 sum rounded to the dtype does (that sum is
    # exact unless the addend is below 2^-29 of x, where both give x), so the bits are those
    # of the float64 blend of _rk3_one
    d = xb.shape[0]
    for _ in range(n):
        _euler_block(xb, rows, vals, c, lin, lo, hi, y, e, nb, cb, per)
        _euler_block(e, rows, vals, c, lin, lo, hi, y, u, nb, cb, per)
        for j in range(d):
            for s in range(nb):
                u[j, s] = xb[j, s] + quarter * (u[j, s] - xb[j, s])
        _euler_block(u, rows, vals, c, lin, lo, hi, y, e, nb, cb, per)
        for j in range(d):
            for s in range(nb):
                xb[j, s] = xb[j, s] + (2.0 / 3.0) * (e[j, s] - xb[j, s])


@numba.njit(cache=True)
def _rk3_block(x, active, rows, vals, c, lin, n, c_rows):  # pragma: no cover - compiled
    # n SSP-RK3 steps of the samples x[active], in place, as one block of lanes: the full
    # _LANES where more than 5/8 of them are active (a trip count known at compile time runs
    # ~1.3x faster per lane than a runtime one, which pays for the idle lanes), else the
    # active count rounded up to a multiple of _VEC (the extra lanes run copies of the last
    # sample, then are dropped); c_rows (b, Dp): a bias per sample, or no rows (c for all)
    d, m = x.shape[1], active.shape[0]
    per = c_rows.shape[0] > 0
    nb = _LANES if m > _LANES * 5 // 8 else -(-m // _VEC) * _VEC
    xb = np.empty((d, nb), x.dtype)
    y = np.empty((d, nb), x.dtype)
    e = np.empty((d, nb), x.dtype)
    u = np.empty((d, nb), x.dtype)
    bounds = np.empty(3, x.dtype)
    bounds[0], bounds[1], bounds[2] = -1.0, 1.0, 0.25
    lo, hi, quarter = bounds[0], bounds[1], bounds[2]
    cb = np.empty((d, nb if per else 1), x.dtype)
    for s in range(nb):
        i = active[min(s, m - 1)]
        for j in range(d):
            xb[j, s] = x[i, j]
        if per:
            for j in range(d):
                cb[j, s] = c_rows[i, j]
    if nb == _LANES:  # the same steps, with the lane count a constant
        _rk3_lanes(xb, rows, vals, c, lin, lo, hi, quarter, y, e, u, n, _LANES, cb, per)
    else:
        _rk3_lanes(xb, rows, vals, c, lin, lo, hi, quarter, y, e, u, n, nb, cb, per)
    for s in range(m):
        i = active[s]
        for j in range(d):
            x[i, j] = xb[j, s]


@numba.njit(cache=True)
def _solve(a, rhs, nz, ext):  # pragma: no cover - compiled
    """Solve a x = rhs in place (a (D, D) overwritten) by LU with partial pivoting; returns
    False when a pivot vanishes (singular). The region Jacobians are sparse: only the rows with
    a nonzero entry in the pivot column are updated (their list is gathered in the pivot
    search, into the int scratch ``nz`` (D,)), each only up to the pivot row's extent
    ``ext[k]`` (D,) int64, one past its last nonzero column, given on entry and kept as rows
    fill in; zero entries are left out of the back substitution (the same sums without their
    exact-zero terms)."""
    d = a.shape[0]
    for k in range(d):
        p = k
        best = abs(a[k, k])
        m = 0
        for i in range(k + 1, d):
            v = abs(a[i, k])
            if v != 0.0:
                nz[m] = i
                m += 1
                if v > best:
                    best = v
                    p = i
        if best == 0.0:
            return False
        if p != k:
            for j in range(d):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            rhs[k], rhs[p] = rhs[p], rhs[k]
            ext[k], ext[p] = ext[p], ext[k]
        pivot = a[k, k]
        end = ext[k]
        for t in range(m):
            i = nz[t]
            if i == p:  # the pivot row moved to k, and row k (if nonzero there) to p
                if a[p, k] == 0.0:
                    continue
            f = a[i, k] / pivot
            if f != 0.0:
                for j in range(k, end):
                    a[i, j] -= f * a[k, j]
                rhs[i] -= f * rhs[k]
                ext[i] = max(ext[i], end)
    for k in range(d - 1, -1, -1):
        s = rhs[k]
        for j in range(k + 1, ext[k]):
            if a[k, j] != 0.0:
                s -= a[k, j] * rhs[j]
        rhs[k] = s / a[k, k]
    return True


@numba.njit(cache=True)
def _certify_one(xn, region, mt_rows, mt_vals, z, x_e, jac, neg_jhat, f, w, fw_l, nz, pos,
                 ext):  # pragma: no cover - compiled
    """The settle certificate of ``neffer.perception.certificate.certify`` for one state ``xn``
    (D,) in ``region`` (D,), with MT's nonzeros by column (``template_slots`` of MT in
    float64: column i's q-th term ``mt_vals[q, i]`` at row ``mt_rows[q, i]``, rows ascending,
    zero weights as padding; column i of MT is row i of MT^T) and ``z`` (D,) float64: returns
    ok and writes the region equilibrium into ``x_e`` (D,) (``jac``, ``neg_jhat`` (D * D,),
    ``f``, ``w`` (D,) and ``fw_l`` (2, D) float64, ``nz``, ``pos`` (D,) and ``ext`` (2, D)
    int64 are scratch).

    The region Jacobian ``J = MT^T diag(linear) - I`` has the column ``-e_k`` for every
    saturated cell k, and ``-Jhat`` the column ``e_k``: ordered linear cells first, both are
    block lower triangular with an identity block on the saturated cells. So both solves run
    on the L x L block of the L linear cells (about half the cells once the first layer has
    saturated, an eighth of the full solve's work) and the saturated cells' unknowns follow
    from the linear ones; either matrix is singular exactly where its linear block is. Every
    sum runs over ascending k as the dense loops do, without their exact-zero terms."""
    d = xn.shape[0]
    n_q = mt_rows.shape[0]
    y = w  # scratch until w is filled below
    for k in range(d):
        y[k] = min(max(xn[k], -1.0), 1.0)
    exact = True
    for i in range(d):  # f = -x + clamp(x) @ MT + z, each f_i summed over k in order
        s = z[i] - xn[i]
        for q in range(n_q):
            s += y[mt_rows[q, i]] * mt_vals[q, i]
        f[i] = s
        if s != 0.0:
            exact = False
    if exact:
        for i in range(d):
            x_e[i] = xn[i]
        return True
    n_l = 0
    for k in range(d):
        if region[k] == 0:
            pos[k] = n_l
            n_l += 1
        else:
            pos[k] = -1
    a_j = jac[:n_l * n_l].reshape(n_l, n_l)
    a_h = neg_jhat[:n_l * n_l].reshape(n_l, n_l)
    f_l, w_l = fw_l[0, :n_l], fw_l[1, :n_l]
    ext_j, ext_h = ext[0, :n_l], ext[1, :n_l]
    for i in range(d):  # the linear block: J_LL = MT^T_LL - I, -Jhat_LL
        a = pos[i]
        if a < 0:
            continue
        for b in range(n_l):  # the entries of a zero g: 0 - 0 and -|0|
            a_j[a, b] = 0.0
            a_h[a, b] = -0.0
        a_j[a, a] = -1.0
        a_h[a, a] = 1.0
        last = a  # the diagonal is nonzero in -Jhat_LL, and taken as such in J_LL
        for q in range(n_q):
            b = pos[mt_rows[q, i]]
            g = mt_vals[q, i]
            if b >= 0 and g != 0.0:
                a_j[a, b] = g - (1.0 if a == b else 0.0)
                a_h[a, b] = (1.0 - g) if a == b else -abs(g)
                last = max(last, b)
        ext_j[a] = ext_h[a] = last + 1
        f_l[a] = f[i]
        w_l[a] = 1.0
    if not (_solve(a_j, f_l, nz, ext_j) and _solve(a_h, w_l, nz, ext_h)):
        for i in range(d):
            x_e[i] = xn[i]
        return False
    # the saturated rows: -delta_i + sum_L MT^T[i, k] delta_k = f_i and
    # w_i - sum_L |MT^T[i, k]| w_k = 1
    for i in range(d):
        a = pos[i]
        if a >= 0:
            f[i], w[i] = f_l[a], w_l[a]
            continue
        s, t = -f[i], 1.0
        for q in range(n_q):
            b = pos[mt_rows[q, i]]
            g = mt_vals[q, i]
            if b >= 0 and g != 0.0:
                s += g * f_l[b]
                t += abs(g) * w_l[b]
        f[i], w[i] = s, t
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
def _record(prev, region, active, n_active):  # pragma: no cover - compiled
    # prev[i] = region[i] for the active samples
    for a in range(n_active):
        i = active[a]
        for j in range(prev.shape[1]):
            prev[i, j] = region[i, j]


@numba.njit(cache=True)
def settle_loop(x, steps, cert, dt, n_steps, check_every, t_max, backoff,
                bias):  # pragma: no cover - compiled
    """The whole fast settle of the (b, D) states ``x``, in place.

    ``steps`` = (rows, vals, starts, dia, margin, c, lin): ``w = dt MT`` by column
    (``template_slots``) and by diagonal (``template_diagonals``), ``c = dt z`` padded to
    the diagonals' cells and the stages' ``stage_constants``; ``cert`` = (mt_rows, mt_vals,
    z, gain_ge1, zero_settles): MT by column (``template_slots``) and z in float64 for the
    certificate, the cells whose self-gain rules a linear certificate out, and whether z = 0;
    ``bias`` = (c_rows, z_rows, zero_rows): a bias per sample (a drive), ``c_rows`` (b, Dp) in
    x's dtype (``dt`` times it, padded), ``z_rows`` (b, D) float64 and ``zero_rows`` (b,)
    whether each is zero, which replace ``c``, ``z`` and ``zero_settles`` row by row; arrays
    with no rows: the one bias of ``steps`` and ``cert`` for all.
    Every ``check_every`` SSP-RK3 steps (of size ``dt``, a float) the region gate and the
    certificate tries of ``settle._Tracker.check``, a failed try backing off by ``backoff * t``, up
    to ``n_steps`` steps (``t_max``); a check without candidates only records the regions,
    whether or not a try is due. On return the settled rows of ``x`` hold their equilibria
    and the others their state at ``t_max``.

    Returns (time (b,) in x's dtype, converged (b,) bool)."""
    rows, vals, starts, dia, margin, c, lin = steps
    mt_rows, mt_vals, z, gain_ge1, zero_settles = cert
    c_rows, z_rows, zero_rows = bias
    per = c_rows.shape[0] > 0
    b, d = x.shape
    cast = np.empty(2, x.dtype)  # rounds times to x's dtype
    time = np.full(b, t_max, x.dtype)
    conv = np.zeros(b, np.bool_)
    next_try = np.zeros(b, x.dtype)
    prev = np.empty((b, d), np.int8)
    region = np.empty((b, d), np.int8)
    cand = np.zeros(b, np.bool_)
    active = np.arange(b)
    n_active = b
    dp = dia.shape[1]
    xp = np.zeros(dp, x.dtype)
    y_pad = np.zeros(dp + 2 * margin, x.dtype)
    e = np.zeros(dp, x.dtype)
    u = np.zeros(dp, x.dtype)
    x_e = np.empty(d, x.dtype)
    jac = np.empty(d * d, np.float64)
    neg_jhat = np.empty(d * d, np.float64)
    f = np.empty(d, np.float64)
    wv = np.empty(d, np.float64)
    nz = np.empty(d, np.int64)
    pos = np.empty(d, np.int64)
    fw_l = np.empty((2, d), np.float64)
    ext = np.empty((2, d), np.int64)
    have_prev = False
    earliest = 0.0
    step = 0
    while step < n_steps:
        k = min(check_every, n_steps - step)
        if n_active < _MIN_BLOCK:
            for a in range(n_active):
                i = active[a]
                ci = c_rows[i] if per else c
                _rk3_one(x, i, starts, dia, ci, lin, margin, k, xp, y_pad, e, u)
        else:  # blocks of at most _LANES samples, of even sizes
            n_blocks = (n_active + _LANES - 1) // _LANES
            for blk in range(n_blocks):
                lo, hi = blk * n_active // n_blocks, (blk + 1) * n_active // n_blocks
                _rk3_block(x, active[lo:hi], rows, vals, c, lin, k, c_rows)
        any_cand = False
        for a in range(n_active):
            i = active[a]
            # the gate: region codes, unchanged since the last check, not ruled out (the
            # flags as or-reductions of 0/1 codes, which compile to SIMD code)
            changed = 0
            blocked = 0
            nonzero = 0
            for j in range(d):
                xij = x[i, j]
                r = np.int8(xij >= 1.0) - np.int8(xij <= -1.0)
                region[i, j] = r
                changed |= np.int8(r != prev[i, j])
                blocked |= np.int8(r == 0) & gain_ge1[j]
                nonzero |= np.int8(xij != 0.0)
            same = have_prev and changed == 0
            zero_ok = zero_rows[i] if per else zero_settles
            cand[i] = same and not (blocked != 0 and (nonzero != 0 or not zero_ok))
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
                    zi = z_rows[i] if per else z
                    if _certify_one(x[i], region[i], mt_rows, mt_vals, zi, x_e, jac, neg_jhat,
                                    f, wv, fw_l, nz, pos, ext):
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
