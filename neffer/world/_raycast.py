"""Obstacle ray casting (paper §2.1, the obstacle distance sensors of Fig. 2a): the geometry.

:class:`_Geometry` holds the static convex geometry of B arenas (border walls, boxes, polygons,
circles) twice: as plain per-world arrays for the compiled ray cast of
:mod:`neffer.world._kernel` (what :meth:`WorldBatch.sense` uses), and as the coefficients of
the vectorised numpy cast :meth:`_Geometry.cast` (every ray of every world against every edge
and circle with one matmul), the kernel's reference; :func:`_wall_boxes` gives the border
walls. ``WorldBatch.distance_pymunk`` is the per-ray pymunk reference of both.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neffer.world import _kernel
from neffer.world.layout import Layout

WALL_THICKNESS = 50.0
"""Border walls are boxes this thick (pixels) just outside the arena."""


class _Geometry:
    """Static geometry of B layouts, arranged for the compiled and the numpy ray cast.

    For the kernels (:mod:`neffer.world._kernel`), each distinct layout once: ``edges``
    (E, 4) float64 ``(ax, ay, ex, ey)``, ``circles`` (C, 3) float64 ``(cx, cy, r)`` and
    ``spans`` (B, 4) int64, world b's edges ``edges[spans[b, 0]:spans[b, 1]]`` and circles
    ``circles[spans[b, 2]:spans[b, 3]]``; ``target_xy`` (B, T, 2) float64 is a view of
    ``targets``.

    For the numpy cast: every polygon edge (walls, boxes, polygons) is a segment ``a + u e``,
    ``u`` in [0, 1]; every circle ``(c, r)``. For a ray ``o + t d`` the quantities that decide a
    hit are linear in the ray features ``f = (dx, dy, ox, oy, 1, o.d, o x d, |o|^2)``:

    * edge: ``den = d x e``, ``t den = (a - o) x e``, ``u den = (a - o) x d``;
    * circle: ``b = (o - c).d`` and ``q = |o - c|^2 - r^2``, hit at ``t = -b - sqrt(b^2 - q)``.

    ``coef`` (B, 8, 3E + 2C) holds their coefficients, so ``f @ coef`` gives them all for all
    rays at once. Worlds with fewer edges / circles are padded by repeating a real one (a repeat
    changes no hit) or, for a world without circles, by a circle far out of range.
    Targets (B, T) are complex positions with ``target_valid`` (B, T).
    """

    def __init__(self, layouts: Sequence[Layout]) -> None:
        edges, circles = [], []
        for lay in layouts:
            polys = [np.array(p, float) for p in _wall_boxes(*lay.size)]
            polys += [o.vertices for o in lay.obstacles if o.kind != "circle"]
            a = np.concatenate(polys)
            b = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
            edges.append((a, b - a))
            circles.append([o.circle for o in lay.obstacles if o.kind == "circle"])
        self._flat_arrays(layouts, edges, circles)
        n_b = len(layouts)
        n_e = max(len(a) for a, _ in edges)
        n_c = max(len(c) for c in circles)
        self.n_edges, self.n_circles = n_e, n_c
        coef = np.zeros((n_b, 8, 3 * n_e + 2 * n_c))
        for i, ((a, e), clist) in enumerate(zip(edges, circles, strict=True)):
            idx = np.arange(n_e) % len(a)
            (ax, ay), (ex, ey) = a[idx].T, e[idx].T
            den, tn, un = slice(0, n_e), slice(n_e, 2 * n_e), slice(2 * n_e, 3 * n_e)
            coef[i, 0, den], coef[i, 1, den] = ey, -ex  # d x e
            coef[i, 2, tn], coef[i, 3, tn], coef[i, 4, tn] = -ey, ex, ax * ey - ay * ex
            coef[i, 0, un], coef[i, 1, un], coef[i, 6, un] = -ay, ax, -1.0  # a x d - o x d
            if n_c:
                circ = np.array([clist[j % len(clist)] for j in range(n_c)] if clist
                                else [(-1e6, -1e6, 1.0)] * n_c)
                cx, cy, r = circ.T
                bq, qq = slice(3 * n_e, 3 * n_e + n_c), slice(3 * n_e + n_c, None)
                coef[i, 0, bq], coef[i, 1, bq], coef[i, 5, bq] = -cx, -cy, 1.0
                coef[i, 2, qq], coef[i, 3, qq] = -2 * cx, -2 * cy
                coef[i, 4, qq], coef[i, 7, qq] = cx * cx + cy * cy - r * r, 1.0
        self.coef = coef
        n_t = max(1, max(len(lay.targets) for lay in layouts))
        self.targets = np.zeros((n_b, n_t), dtype=np.complex128)
        self.target_valid = np.zeros((n_b, n_t), dtype=bool)
        for i, lay in enumerate(layouts):
            t = lay.target_array
            self.targets[i, : len(t)] = t[:, 0] + 1j * t[:, 1]
            self.target_valid[i, : len(t)] = True
        self.target_xy = self.targets.view(np.float64).reshape(n_b, n_t, 2)

    def _flat_arrays(self, layouts: Sequence[Layout],
                     edges: list[tuple[np.ndarray, np.ndarray]],
                     circles: list[list[tuple[float, float, float]]]) -> None:
        """``edges``, ``circles`` and ``spans`` of the kernels, each distinct layout (by
        identity) stored once; ``edges[i]`` = (starts (E_i, 2), vectors (E_i, 2)) and
        ``circles[i]`` the circles of ``layouts[i]``."""
        first: dict[int, int] = {}
        e_rows, c_rows = [], []
        spans = np.zeros((len(layouts), 4), dtype=np.int64)
        n_e = n_c = 0
        for i, lay in enumerate(layouts):
            j = first.setdefault(id(lay), i)
            if j < i:
                spans[i] = spans[j]
                continue
            (a, e), clist = edges[i], circles[i]
            e_rows.append(np.concatenate([a, e], axis=1))
            c_rows.append(np.array(clist, dtype=np.float64).reshape(-1, 3))
            spans[i] = n_e, n_e + len(a), n_c, n_c + len(clist)
            n_e, n_c = n_e + len(a), n_c + len(clist)
        self.edges = np.ascontiguousarray(np.concatenate(e_rows), dtype=np.float64)
        self.circles = np.ascontiguousarray(np.concatenate(c_rows), dtype=np.float64)
        self.spans = spans

    def cast_compiled(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """:meth:`cast` by the compiled kernel ``_kernel.cast_rays``: distance (B, R) along
        unit rays from ``origins`` to the first obstacle or wall boundary crossed (``inf`` if
        none); origins and directions are complex (B, R)."""
        def xy(z: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.stack([z.real, z.imag], axis=-1), dtype=np.float64)
        return _kernel.cast_rays(xy(origins), xy(dirs), self.edges, self.circles, self.spans)

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance (B, R) along unit rays from ``origins`` to the first obstacle or wall
        boundary crossed (``inf`` if none); origins and directions are complex (B, R). The
        vectorised numpy reference of the compiled kernels."""
        n_b, n_r = origins.shape
        f = np.empty((n_b, n_r, 8))
        f[..., 0:2] = dirs.view(np.float64).reshape(n_b, n_r, 2)
        f[..., 2:4] = origins.view(np.float64).reshape(n_b, n_r, 2)
        f[..., 4] = 1.0
        f[..., 5:7] = (origins.conj() * dirs).view(np.float64).reshape(n_b, n_r, 2)
        f[..., 7] = origins.real ** 2 + origins.imag ** 2
        y = f @ self.coef  # (B, R, 3E + 2C)
        n_e, n_c = self.n_edges, self.n_circles
        with np.errstate(divide="ignore", invalid="ignore"):
            tu = y[..., n_e:3 * n_e].reshape(n_b, n_r, 2, n_e) / y[..., None, :n_e]
            t, u = tu[..., 0, :], tu[..., 1, :]
            # NaN / inf from parallel edges fail both tests
            dist = np.where((t >= 0) & (np.abs(u - 0.5) <= 0.5), t, np.inf).min(axis=2)
            if n_c:
                bq, qq = y[..., 3 * n_e:3 * n_e + n_c], y[..., 3 * n_e + n_c:]
                t_c = -bq - np.sqrt(bq * bq - qq)  # NaN (a miss) where the discriminant is < 0
                dist = np.minimum(dist, np.where(t_c >= 0, t_c, np.inf).min(axis=2))
        return dist


def _wall_boxes(w: float, h: float) -> list[list[tuple[float, float]]]:
    """CCW corners of the four border walls (boxes ``WALL_THICKNESS`` thick outside the arena)."""
    t = WALL_THICKNESS
    boxes = [(-t, -t, t, h + 2 * t), (w, -t, t, h + 2 * t), (0, -t, w, t), (0, h, w, t)]
    return [[(x, y), (x + bw, y), (x + bw, y + bh), (x, y + bh)] for x, y, bw, bh in boxes]

