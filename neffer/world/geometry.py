"""The static geometry of B arenas as the compiled kernels read it (paper §3, Fig. 3): border
walls, boxes, polygons and circles as flat arrays, and the targets.

Every polygon (the four border walls, each a box :data:`WALL_THICKNESS` thick just outside the
arena, boxes, convex polygons) is stored as its edges, each a segment ``a + u e`` with ``u`` in
[0, 1]; every circle as its centre and radius. Each distinct layout of a batch is stored once,
and each world names its own rows, so a world's arithmetic reads only its own arena.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neffer.world.layout import Layout

__all__ = ["WALL_THICKNESS", "Geometry", "wall_boxes"]

WALL_THICKNESS = 50.0
"""Border walls are boxes this thick (pixels) just outside the arena."""


def wall_boxes(w: float, h: float) -> list[list[tuple[float, float]]]:
    """Counter-clockwise corners of the four border walls of a ``w`` x ``h`` arena (boxes
    :data:`WALL_THICKNESS` thick outside it)."""
    t = WALL_THICKNESS
    boxes = [(-t, -t, t, h + 2 * t), (w, -t, t, h + 2 * t), (0, -t, w, t), (0, h, w, t)]
    return [[(x, y), (x + bw, y), (x + bw, y + bh), (x, y + bh)] for x, y, bw, bh in boxes]


class Geometry:
    """Static geometry of B layouts in the arrays the kernels take.

    ``edges`` (E, 4) float64 ``(ax, ay, ex, ey)``: every polygon edge (walls included) of
    every distinct layout; ``circles`` (C, 3) float64 ``(cx, cy, r)``; ``spans`` (B, 4) int64:
    world b's edges are ``edges[spans[b, 0]:spans[b, 1]]`` and its circles
    ``circles[spans[b, 2]:spans[b, 3]]``. ``target_xy`` (B, T, 2) float64 holds each world's
    targets, padded to T = the most targets of any layout (at least 1); ``target_valid``
    (B, T) bool marks the real ones.
    """

    def __init__(self, layouts: Sequence[Layout]) -> None:
        first: dict[int, int] = {}
        e_rows, c_rows = [], []
        spans = np.zeros((len(layouts), 4), dtype=np.int64)
        n_e = n_c = 0
        for i, lay in enumerate(layouts):
            j = first.setdefault(id(lay), i)
            if j < i:
                spans[i] = spans[j]
                continue
            polys = [np.array(p, float) for p in wall_boxes(*lay.size)]
            polys += [o.vertices for o in lay.obstacles if o.kind != "circle"]
            a = np.concatenate(polys)
            e = np.concatenate([np.roll(p, -1, axis=0) for p in polys]) - a
            circ = np.array([o.circle for o in lay.obstacles if o.kind == "circle"],
                            dtype=np.float64).reshape(-1, 3)
            e_rows.append(np.concatenate([a, e], axis=1))
            c_rows.append(circ)
            spans[i] = n_e, n_e + len(a), n_c, n_c + len(circ)
            n_e, n_c = n_e + len(a), n_c + len(circ)
        self.edges = np.ascontiguousarray(np.concatenate(e_rows), dtype=np.float64)
        self.circles = np.ascontiguousarray(np.concatenate(c_rows), dtype=np.float64)
        self.spans = spans
        n_t = max(1, max(len(lay.targets) for lay in layouts))
        self.target_xy = np.zeros((len(layouts), n_t, 2))
        self.target_valid = np.zeros((len(layouts), n_t), dtype=bool)
        for i, lay in enumerate(layouts):
            t = lay.target_array
            self.target_xy[i, : len(t)] = t
            self.target_valid[i, : len(t)] = True
