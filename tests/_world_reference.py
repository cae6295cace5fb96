"""Plain references of the world's compiled sensing (``neffer.world._sensors_kernel``), for the
tests and ``benchmarks/bench_world.py``.

Both read a :class:`~neffer.world.WorldBatch` through its public attributes only (layouts,
config, poses, enabled targets) and build their own geometry from the layouts:

* :class:`NumpyCast`: the vectorised numpy ray cast: every ray of every world against every
  edge and circle of its arena with one matmul of ray features and edge / circle coefficients,
  then elementwise hit tests; :func:`sense_numpy` adds the target sensors in numpy. The kernel
  agrees with it to rounding.
* :class:`PymunkCast`: one pymunk ``segment_query_first`` per ray against a pymunk space of
  the arena's shapes (what pymunk itself says the ray meets). The kernel agrees with it to
  1e-3 px.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from neffer.sensing import OBSTACLE_SENSORS
from neffer.world import SENSOR_PLACES, WorldBatch, WorldConfig
from neffer.world.geometry import wall_boxes
from neffer.world.sensors import RAY_BACKOFF


def ray_fan(config: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """The rays of the seven sensor cones in the robot frame, sensor-major: direction angle
    (R,) radians from the heading and origin (R, 2) px from the centre (the sensor's place on
    the body, moved back ``RAY_BACKOFF`` along the ray)."""
    angles, origins = [], []
    half = config.robot_side / 2.0
    n = config.rays_per_cone
    for name in OBSTACLE_SENSORS:
        px, py, look = SENSOR_PLACES[name]
        for k in range(n):
            spread = config.cone_half_angle * (2 * k / (n - 1) - 1) if n > 1 else 0.0
            a = math.radians(look + spread)
            angles.append(a)
            origins.append((px * half - RAY_BACKOFF * math.cos(a),
                            py * half - RAY_BACKOFF * math.sin(a)))
    return np.array(angles), np.array(origins)


def _polygons(layout) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    polys = [np.array(p, float) for p in wall_boxes(*layout.size)]
    polys += [o.vertices for o in layout.obstacles if o.kind != "circle"]
    return polys, [o.circle for o in layout.obstacles if o.kind == "circle"]


class NumpyCast:
    """The vectorised numpy ray cast over the arenas of ``layouts`` (B,).

    Every polygon edge (walls, boxes, polygons) is a segment ``a + u e``, ``u`` in [0, 1];
    every circle ``(c, r)``. For a ray ``o + t d`` the quantities that decide a hit are linear
    in the ray features ``f = (dx, dy, ox, oy, 1, o.d, o x d, |o|^2)``:

    * edge: ``den = d x e``, ``t den = (a - o) x e``, ``u den = (a - o) x d``;
    * circle: ``b = (o - c).d`` and ``q = |o - c|^2 - r^2``, hit at ``t = -b - sqrt(b^2 - q)``.

    ``coef`` (B, 8, 3E + 2C) holds their coefficients, so ``f @ coef`` gives them all for all
    rays at once. Worlds with fewer edges / circles are padded by repeating a real one (a
    repeat changes no hit) or, for a world without circles, by a circle far out of range.
    """

    def __init__(self, layouts) -> None:
        shapes = [_polygons(lay) for lay in layouts]
        edges = []
        for polys, _ in shapes:
            a = np.concatenate(polys)
            b = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
            edges.append((a, b - a))
        n_b = len(layouts)
        n_e = max(len(a) for a, _ in edges)
        n_c = max(len(c) for _, c in shapes)
        self.n_edges, self.n_circles = n_e, n_c
        coef = np.zeros((n_b, 8, 3 * n_e + 2 * n_c))
        for i, ((a, e), (_, clist)) in enumerate(zip(edges, shapes, strict=True)):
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

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance (B, R) along unit rays from ``origins`` to the first obstacle or wall
        boundary crossed (``inf`` if none); origins and directions are complex (B, R)."""
        n_b, n_r = origins.shape
        f = np.empty((n_b, n_r, 8))
        f[..., 0], f[..., 1] = dirs.real, dirs.imag
        f[..., 2], f[..., 3] = origins.real, origins.imag
        f[..., 4] = 1.0
        od = origins.conj() * dirs
        f[..., 5], f[..., 6] = od.real, od.imag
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


def _frames(batch: WorldBatch) -> tuple[np.ndarray, np.ndarray]:
    """Robot centres as complex (B, 1) and rotations exp(i heading) (B, 1)."""
    poses = batch.poses.numpy()
    centre = (poses[:, 0] + 1j * poses[:, 1])[:, None]
    rot = np.exp(1j * np.radians(poses[:, 2]))[:, None]
    return centre, rot


def sense_numpy(batch: WorldBatch, cast: NumpyCast | None = None) -> np.ndarray:
    """The float readings (B, 9) of ``batch`` as it stands, in numpy: the seven obstacle
    distances by :class:`NumpyCast` (``cast``, built from the batch's layouts if None), the
    target distance and the target orientation (degrees, (-180, 180])."""
    cfg = batch.config
    cast = NumpyCast(batch.layouts) if cast is None else cast
    angle, origin = ray_fan(cfg)
    centre, rot = _frames(batch)
    dist = cast.cast(centre + rot * (origin[:, 0] + 1j * origin[:, 1]), rot * np.exp(1j * angle))
    dist = dist.reshape(batch.batch_size, len(OBSTACLE_SENSORS), -1).min(axis=2)
    out = np.empty((batch.batch_size, 9))
    out[:, :7] = np.maximum(dist - RAY_BACKOFF, 0.0)
    out[:, :7][dist > cfg.obstacle_range + RAY_BACKOFF] = np.inf
    n_t = batch.enabled.shape[1]
    targets = np.zeros((batch.batch_size, n_t), dtype=complex)
    for i, lay in enumerate(batch.layouts):
        t = lay.target_array
        targets[i, :len(t)] = t[:, 0] + 1j * t[:, 1]
    rel = targets - centre
    r = np.where(batch.enabled.numpy(), np.abs(rel), np.inf)
    k = r.argmin(axis=1)
    rows = np.arange(batch.batch_size)
    seen = r[rows, k] <= cfg.target_range
    z = rel[rows, k] / rot[:, 0]  # the nearest target's direction in the robot frame
    deg = np.degrees(np.arctan2(z.imag, z.real))
    out[:, 7] = np.where(seen, r[rows, k], np.inf)
    out[:, 8] = np.where(seen, np.where(deg <= -180.0, 180.0, deg), np.inf)
    return out


class PymunkCast:
    """One pymunk ``segment_query_first`` per ray, against a pymunk space per layout holding
    the arena's shapes."""

    def __init__(self, layouts) -> None:
        self._spaces: dict[int, pymunk.Space] = {}
        for lay in layouts:
            if id(lay) in self._spaces:
                continue
            space = pymunk.Space()
            polys, circles = _polygons(lay)
            space.add(*[pymunk.Poly(space.static_body, [tuple(v) for v in p]) for p in polys])
            space.add(*[pymunk.Circle(space.static_body, r, (x, y)) for x, y, r in circles])
            self._spaces[id(lay)] = space

    def distances(self, batch: WorldBatch) -> np.ndarray:
        """The seven obstacle distance sensors (B, 7) of ``batch`` as it stands."""
        cfg = batch.config
        angle, origin = ray_fan(cfg)
        reach = cfg.obstacle_range + RAY_BACKOFF
        out = np.full((batch.batch_size, len(angle)), np.inf)
        for i, (x, y, hd) in enumerate(batch.poses.tolist()):
            space = self._spaces[id(batch.layouts[i])]
            th = math.radians(hd)
            c, s = math.cos(th), math.sin(th)
            for j, (lx, ly) in enumerate(origin):
                sx, sy = x + c * lx - s * ly, y + s * lx + c * ly
                a = th + angle[j]
                end = (sx + reach * math.cos(a), sy + reach * math.sin(a))
                hit = space.segment_query_first((sx, sy), end, 0.0, pymunk.ShapeFilter())
                if hit is not None:
                    out[i, j] = max(hit.alpha * reach - RAY_BACKOFF, 0.0)
        out = out.reshape(batch.batch_size, len(OBSTACLE_SENSORS), -1).min(axis=2)
        out[out > cfg.obstacle_range] = np.inf
        return out
