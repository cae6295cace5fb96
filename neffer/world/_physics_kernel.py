"""The compiled motion arithmetic of B worlds (numba), behind :meth:`neffer.world.physics.
Physics.step`: each world's action planned from its own state (clipping, substep counts,
the new heading and the move velocity), the moves that meet nothing done at once, the targets
found along the centre's path (paper §3), and the distance test that spares a robot far from
every obstacle its resting-contact query.

A move *meets nothing* when the capsule swept by the robot's centre (the segment from its
position to its position after the move), grown by ``reach``, holds no edge or circle of its
arena; ``reach`` is at least the circumradius of the contact probe (the body grown by the
contact margin) plus a pixel, so neither the turn in place nor the move can bring the body or
the probe into contact with anything. Such a move is done here in the arithmetic of the pymunk
solver (``p += v`` once per substep, the heading set to the commanded one), which without a
contact is all the solver does, so it gives the same bits; every other move goes through the
world's pymunk space.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_DEG = math.pi / 180.0  # = neffer.world.sensors.DEG


@numba.njit(cache=True, inline="always", error_model="numpy")
def _point_segment2(px: float, py: float, ax: float, ay: float, ex: float, ey: float
                    ) -> float:  # pragma: no cover - compiled
    # squared distance from p to the segment a + u e, u in [0, 1]
    ee = ex * ex + ey * ey
    u = ((px - ax) * ex + (py - ay) * ey) / ee if ee > 0.0 else 0.0
    u = min(max(u, 0.0), 1.0)
    qx, qy = px - (ax + u * ex), py - (ay + u * ey)
    return qx * qx + qy * qy


@numba.njit(cache=True, inline="always", error_model="numpy")
def _segments_within(px: float, py: float, dx: float, dy: float, ax: float, ay: float,
                     ex: float, ey: float, reach: float) -> bool:  # pragma: no cover - compiled
    # the segments p + t d and a + u e (t, u in [0, 1]) come within reach of each other: their
    # bounding boxes do (grown by reach), and they cross or an end of one lies within reach of
    # the other
    if (min(ax, ax + ex) - reach > max(px, px + dx) or max(ax, ax + ex) + reach < min(px, px + dx)
            or min(ay, ay + ey) - reach > max(py, py + dy)
            or max(ay, ay + ey) + reach < min(py, py + dy)):
        return False
    den = dx * ey - dy * ex
    if den != 0.0:
        wx, wy = ax - px, ay - py
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return True
    r2 = reach * reach
    return (_point_segment2(px, py, ax, ay, ex, ey) <= r2
            or _point_segment2(px + dx, py + dy, ax, ay, ex, ey) <= r2
            or _point_segment2(ax, ay, px, py, dx, dy) <= r2
            or _point_segment2(ax + ex, ay + ey, px, py, dx, dy) <= r2)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _clear(b: int, px: float, py: float, dx: float, dy: float, edges: np.ndarray,
           circles: np.ndarray, spans: np.ndarray, reach: float
           ) -> bool:  # pragma: no cover - compiled
    # no edge or circle of world b within reach of the segment p + t d
    for k in range(spans[b, 0], spans[b, 1]):
        if _segments_within(px, py, dx, dy, edges[k, 0], edges[k, 1], edges[k, 2],
                            edges[k, 3], reach):
            return False
    for k in range(spans[b, 2], spans[b, 3]):
        cx, cy = circles[k, 0], circles[k, 1]
        r = circles[k, 2] + reach
        if (cx - r > max(px, px + dx) or cx + r < min(px, px + dx) or cy - r > max(py, py + dy)
                or cy + r < min(py, py + dy)):
            continue
        if _point_segment2(cx, cy, px, py, dx, dy) <= r * r:
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def plan_actions(u: np.ndarray, pos: np.ndarray, heading: np.ndarray, limits: np.ndarray,
                 substep: np.ndarray, half_diagonal: float, edges: np.ndarray,
                 circles: np.ndarray, spans: np.ndarray, reach: float, action: np.ndarray,
                 heading_out: np.ndarray, angle_out: np.ndarray, turn_w: np.ndarray,
                 counts: np.ndarray, velocity: np.ndarray, pos_out: np.ndarray,
                 free: np.ndarray) -> None:  # pragma: no cover - compiled
    """Plan the actions ``u`` (B, 2) = (turn_deg, forward_px) of robots at ``pos`` (B, 2)
    with headings ``heading`` (B,) degrees, and do those that meet nothing.

    ``limits`` = (max_turn, max_back, max_forward); ``substep`` (B,) each world's largest
    move of a point of the robot per substep (px); ``half_diagonal`` the centre-to-corner
    distance of the robot. Writes, per world: ``action`` (B, 2) the clipped action;
    ``heading_out`` (B,) the new heading in [-180, 180) degrees and ``angle_out`` (B,) the same
    in radians; ``turn_w`` (B,) the turn per substep (radians) and ``counts`` (B, 2) int64 the
    turn and move substep counts; ``velocity`` (B, 2) the move per substep (px); ``free``
    (B,) whether the move meets nothing (see the module docstring), and ``pos_out`` (B, 2) the
    position after it for those, the position before it for the others.
    """
    max_turn, max_back, max_forward = limits[0], limits[1], limits[2]
    for b in range(u.shape[0]):
        turn = min(max(u[b, 0], -max_turn), max_turn)
        fwd = min(max(u[b, 1], -max_back), max_forward)
        action[b, 0], action[b, 1] = turn, fwd
        turn_rad = turn * _DEG
        n_turn = math.ceil(abs(turn_rad) * half_diagonal / substep[b])
        turn_w[b] = turn_rad / n_turn if n_turn > 0 else 0.0
        h = (heading[b] + turn + 180.0) % 360.0 - 180.0
        heading_out[b] = h
        a = h * _DEG
        angle_out[b] = a
        n_move = math.ceil(abs(fwd) / substep[b])
        step = fwd / n_move if n_move > 0 else 0.0
        vx, vy = step * math.cos(a), step * math.sin(a)
        velocity[b, 0], velocity[b, 1] = vx, vy
        counts[b, 0], counts[b, 1] = n_turn, n_move
        x0, y0 = pos[b, 0], pos[b, 1]
        x, y = x0, y0
        for _ in range(n_move):
            x += vx
            y += vy
        free[b] = _clear(b, x0, y0, x - x0, y - y0, edges, circles, spans, reach)
        if free[b]:
            pos_out[b, 0], pos_out[b, 1] = x, y
        else:
            pos_out[b, 0], pos_out[b, 1] = x0, y0


@numba.njit(cache=True, error_model="numpy")
def near_obstacles(pos: np.ndarray, edges: np.ndarray, circles: np.ndarray, spans: np.ndarray,
                   reach: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[b]`` (B,) bool: some edge or circle of world b comes within ``reach`` of the
    point ``pos[b]`` (B, 2)."""
    for b in range(pos.shape[0]):
        out[b] = not _clear(b, pos[b, 0], pos[b, 1], 0.0, 0.0, edges, circles, spans, reach)


@numba.njit(cache=True, error_model="numpy")
def find_targets(p0: np.ndarray, p1: np.ndarray, targets: np.ndarray, valid: np.ndarray,
                 enabled: np.ndarray, found_radius: float,
                 found: np.ndarray) -> None:  # pragma: no cover - compiled
    """The target mechanism of §3 for B robots whose centres moved from ``p0`` to ``p1``
    (B, 2): ``found[b]`` (B,) int64 is the nearest ``enabled`` (B, T) target (the first of
    equals) within ``found_radius`` of the segment, -1 if none; a world that found one has
    all its ``valid`` (B, T) targets enabled again except the one found (updated in place)."""
    for b in range(p0.shape[0]):
        ax, ay = p0[b, 0], p0[b, 1]
        ex, ey = p1[b, 0] - ax, p1[b, 1] - ay
        best, k = np.inf, -1
        for t in range(targets.shape[1]):
            if enabled[b, t]:
                d = math.sqrt(_point_segment2(targets[b, t, 0], targets[b, t, 1], ax, ay, ex,
                                              ey))
                if d < best:
                    best, k = d, t
        if k >= 0 and best <= found_radius:
            for t in range(targets.shape[1]):
                enabled[b, t] = valid[b, t]
            enabled[b, k] = False
            found[b] = k
        else:
            found[b] = -1
