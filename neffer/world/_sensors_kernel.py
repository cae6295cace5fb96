"""The compiled sensing of B worlds (numba): the obstacle distance sensors (the ray cast, paper
§2.1, Fig. 2a), the target sensors and the proximity US, for all worlds in one call, behind
:meth:`neffer.world.sensors.Sensors.measure`.

Each world's rays are cast by a plain loop over its own edges and circles (the arrays of
:class:`neffer.world.geometry.Geometry`); what follows is fused: the robot-frame to world-frame
transform of the ray fan, the min over the rays of each sensor, the backoff subtraction and the
range cut, and the nearest-target search. Edges and circles farther from the robot's centre
than the range plus the fan's radius (and 1 px) are skipped: a hit on them would lie beyond the
range and read ``inf`` anyway, so no reading changes. Each world's numbers come from its own
pose and arena alone, in the same operations whatever the batch.

The hit tests: for a ray ``o + t d`` and an edge ``a + u e``, ``den = d x e``,
``t = ((a - o) x e) / den``, ``u = ((a - o) x d) / den``, a hit if ``t >= 0`` and
``|u - 0.5| <= 0.5`` (a parallel edge, ``den = 0``, gives inf / NaN and misses: the kernels use
numpy's error model, so a division by zero is IEEE, not an exception); for a circle,
``b = (o - c).d``, ``q = |o - c|^2 - r^2``, a hit at the entry ``t = -b - sqrt(b^2 - q)`` if
that is ``>= 0`` (NaN, a miss, when the discriminant is negative; a ray starting inside a
circle does not see it).

The plain references it is tested and benchmarked against live in ``tests/_world_reference.py``:
the vectorised numpy cast (all rays against all edges and circles, one matmul) and one pymunk
``segment_query_first`` per ray. The kernel agrees with the first to rounding (1e-9 px) and with
the second to 1e-3 px; a ray through a corner of a polygon that it only touches may see the
corner in one and miss it in the other.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always", error_model="numpy")
def _cast_world(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                edges: np.ndarray, circles: np.ndarray, e0: int, e1: int, c0: int, c1: int,
                px: float, py: float, cull: float, best: np.ndarray
                ) -> None:  # pragma: no cover - compiled
    # best[r] = distance along ray r (world frame, (R,) each) to the first of edges[e0:e1] and
    # circles[c0:c1] crossed, inf if none; edges outer, rays inner (the SIMD loop). Edges and
    # circles farther than cull from (px, py) are skipped (cull = inf: none is)
    n_r = ox.shape[0]
    cull2 = cull * cull
    for r in range(n_r):
        best[r] = np.inf
    for k in range(e0, e1):
        ax, ay, ex, ey = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
        qx, qy = px - ax, py - ay  # the segment's nearest point to p is a + s e
        s = min(max((qx * ex + qy * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        if (qx - s * ex) ** 2 + (qy - s * ey) ** 2 > cull2:
            continue
        for r in range(n_r):
            wx = ax - ox[r]
            wy = ay - oy[r]
            den = dx[r] * ey - dy[r] * ex
            t = (wx * ey - wy * ex) / den
            u = (wx * dy[r] - wy * dx[r]) / den
            hit = (t >= 0.0) & (abs(u - 0.5) <= 0.5)
            best[r] = min(best[r], t if hit else np.inf)
    for k in range(c0, c1):
        cx, cy, rad = circles[k, 0], circles[k, 1], circles[k, 2]
        if math.hypot(px - cx, py - cy) - rad > cull:
            continue
        for r in range(n_r):
            fx = ox[r] - cx
            fy = oy[r] - cy
            b = fx * dx[r] + fy * dy[r]
            disc = b * b - (fx * fx + fy * fy - rad * rad)
            t = -b - math.sqrt(disc) if disc >= 0.0 else np.inf
            best[r] = min(best[r], t if t >= 0.0 else np.inf)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _cull_radius(fan: np.ndarray, reach: float) -> float:  # pragma: no cover - compiled
    # A hit within reach of a ray origin lies within reach + max |origin| of the robot's centre
    # (the fan's origins are relative to it); 1 px more covers rounding, so skipping what lies
    # farther changes no sensor reading (a hit beyond reach reads inf either way)
    r_max = 0.0
    for r in range(fan.shape[0]):
        r_max = max(r_max, math.hypot(fan[r, 0], fan[r, 1]))
    return reach + r_max + 1.0


@numba.njit(cache=True, inline="always", error_model="numpy")
def _obstacles_world(b: int, pos: np.ndarray, angle: np.ndarray, fan: np.ndarray,
                     edges: np.ndarray, circles: np.ndarray, spans: np.ndarray,
                     backoff: float, reach: float, cull: float, out: np.ndarray,
                     ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                     best: np.ndarray) -> None:  # pragma: no cover - compiled
    # world b's obstacle sensors into out[b, :S]: the fan (R, 4) moved into the world frame
    # (centre + rot * origin, rot * direction), cast (what lies beyond cull of the centre
    # skipped), the min over each sensor's R / S consecutive rays, less the backoff (at least
    # 0), inf beyond reach = range + backoff
    n_r, n_s = fan.shape[0], out.shape[1]
    per = n_r // n_s
    c, s = math.cos(angle[b]), math.sin(angle[b])
    px, py = pos[b, 0], pos[b, 1]
    for r in range(n_r):
        lx, ly, lu, lv = fan[r, 0], fan[r, 1], fan[r, 2], fan[r, 3]
        ox[r] = px + (c * lx - s * ly)
        oy[r] = py + (c * ly + s * lx)
        dx[r] = c * lu - s * lv
        dy[r] = c * lv + s * lu
    _cast_world(ox, oy, dx, dy, edges, circles, spans[b, 0], spans[b, 1], spans[b, 2],
                spans[b, 3], px, py, cull, best)
    for k in range(n_s):
        d = np.inf
        for r in range(k * per, (k + 1) * per):
            d = min(d, best[r])
        out[b, k] = np.inf if d > reach else max(d - backoff, 0.0)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _targets_world(b: int, pos: np.ndarray, angle: np.ndarray, targets: np.ndarray,
                   enabled: np.ndarray, target_range: float
                   ) -> tuple[float, float]:  # pragma: no cover - compiled
    # world b's (target distance, target orientation): the nearest enabled target (the first
    # of equals), within target_range, else (inf, inf)
    px, py = pos[b, 0], pos[b, 1]
    dist, rx, ry = np.inf, 0.0, 0.0
    for k in range(targets.shape[1]):
        if enabled[b, k]:
            tx, ty = targets[b, k, 0] - px, targets[b, k, 1] - py
            d = math.hypot(tx, ty)
            if d < dist:
                dist, rx, ry = d, tx, ty
    if not dist <= target_range:
        return np.inf, np.inf
    c, s = math.cos(angle[b]), math.sin(angle[b])
    deg = math.degrees(math.atan2(c * ry - s * rx, c * rx + s * ry))  # in the robot frame
    return dist, (180.0 if deg <= -180.0 else deg)


@numba.njit(cache=True, error_model="numpy")
def sense_all(pos: np.ndarray, angle: np.ndarray, fan: np.ndarray, edges: np.ndarray,
              circles: np.ndarray, spans: np.ndarray, targets: np.ndarray, enabled: np.ndarray,
              backoff: float, obstacle_range: float, target_range: float,
              proximity_range: float, out: np.ndarray, proximity: np.ndarray
              ) -> None:  # pragma: no cover - compiled
    """The float sensors of B robots into ``out`` (B, S + 2), S = ``out.shape[1] - 2``.

    ``pos`` (B, 2) robot centres and ``angle`` (B,) headings in radians; ``fan`` (R, 4) the
    rays in the robot frame as ``(ox, oy, dx, dy)``, sensor-major (R / S consecutive rays per
    sensor, origins moved back ``backoff`` along the ray); ``edges``, ``circles``, ``spans``
    the arenas (:class:`neffer.world.geometry.Geometry`). First the S obstacle distance
    sensors: each reads its nearest hit less ``backoff`` (0 if that is negative), ``inf`` if
    the hit lies beyond ``obstacle_range + backoff`` or there is none. Then the target
    distance (pixels) and orientation (degrees in (-180, 180], positive to the robot's left)
    of the nearest enabled target within ``target_range`` of the centre, ``inf`` for both if
    none (they see through obstacles). ``targets`` (B, T, 2) positions, ``enabled`` (B, T)
    bool. The target proximity US into ``proximity`` (B,) bool: target distance <=
    ``proximity_range``."""
    n_r = fan.shape[0]
    n_s = out.shape[1] - 2
    ox, oy, dx, dy = np.empty(n_r), np.empty(n_r), np.empty(n_r), np.empty(n_r)
    best = np.empty(n_r)
    reach = obstacle_range + backoff
    cull = _cull_radius(fan, reach)
    obst = out[:, :n_s]
    for b in range(pos.shape[0]):
        _obstacles_world(b, pos, angle, fan, edges, circles, spans, backoff, reach, cull, obst,
                         ox, oy, dx, dy, best)
        out[b, n_s], out[b, n_s + 1] = _targets_world(b, pos, angle, targets, enabled,
                                                      target_range)
        proximity[b] = out[b, n_s] <= proximity_range
