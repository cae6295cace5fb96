"""What the protocol records of a run (paper §3): per segment and robot, the counts behind the
summary (targets, collisions, settle times, distinct patterns, contacts per sensor), the
learners' trajectories and the RF weight history of the plots, and the rows of
``metrics.csv``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neffer.loop import Iteration
from neffer.protocol.config import RF_KEYS
from neffer.sensing import OBSTACLE_SENSORS

__all__ = ["CELL_PX", "METRICS", "METRIC_COLUMNS", "Records", "metric_columns", "truncate_csv"]

METRICS = "metrics.csv"


def metric_columns(rf_keys: Sequence[str] = RF_KEYS) -> list[str]:
    """The columns of ``metrics.csv`` for a robot whose RF weights are ``rf_keys`` (default
    the paper's nine; ``WorldConfig.rf_keys``): one row per robot every ``log_every``
    iterations."""
    return (["stage", "iteration", "seed", "robot", "phase", "collisions", "targets", "rf",
             "drf"] + [f"m_{k}" for k in rf_keys] + ["winner", "settle_time"])


METRIC_COLUMNS = metric_columns()
"""The columns of ``metrics.csv`` for the paper's sensors (:func:`metric_columns`)."""

_COUNTS = ("iterations", "collisions", "targets", "settle_sum", "settle_max", "unsettled",
           "rf_updates", "mm_updates", "wall")


class Records:
    """Per segment (phase_1, phase_2, control, designed, eval_<arena>, control_eval_<arena>,
    designed_eval_<arena>) and robot: counts, contacts per sensor, distinct patterns, cells
    visited; the learners' training trajectories, every robot's evaluation paths and the RF
    weight history for the plots. Everything here is checkpointed.

    ``settles``: the robots settle their RD-CNN every iteration (the agent's encoder reads the
    settled pattern, ``Encoder.needs_settle``); without, a segment's distinct patterns and
    settle statistics are None (``null`` in ``summary.json``), not counts of nothing."""

    def __init__(self, segments: Sequence[str], batch_size: int,
                 sensors: Sequence[str] = OBSTACLE_SENSORS, settles: bool = True) -> None:
        self.segments = list(segments)
        self.sensors = tuple(sensors)
        self.settles = bool(settles)
        s, b = len(segments), batch_size
        self.acc = {k: torch.zeros(s, b, dtype=torch.float64) for k in _COUNTS}
        self.contacts = torch.zeros(s, b, len(self.sensors), dtype=torch.int64)
        self.patterns: list[list[set[bytes]]] = [[set() for _ in range(b)] for _ in range(s)]
        self.cells: list[list[set[tuple[int, int]]]] = [[set() for _ in range(b)]
                                                        for _ in range(s)]
        self.interval = torch.zeros(2, b, dtype=torch.int64)  # collisions, targets since log
        self.trajectory: list[np.ndarray] = []  # blocks (T, n_learners, 5): x y phase hit found
        self._rows: list[np.ndarray] = []
        self.weights: list[np.ndarray] = []  # (n_robots, 1 + C): iteration, RF weights
        self.tracks: dict[str, list[np.ndarray]] = {}  # per evaluation stage: (B, 4) rows
        self._forget_last(b)

    def _forget_last(self, b: int) -> None:
        """No last iteration to compare with (what :meth:`add` skips is then added anew)."""
        self._last_cell = np.full((b, 2), np.iinfo(np.int64).min, dtype=np.int64)
        self._last_seg = np.full(b, -1, dtype=np.int64)
        self._last_key: np.ndarray | None = None

    def add(self, seg: torch.Tensor, active: torch.Tensor, it: Iteration, wall: float) -> None:
        """Accumulate one iteration: robot r into segment ``seg[r]`` where ``active[r]``."""
        b = seg.shape[0]
        cols = torch.arange(b)
        a = active.to(torch.float64)
        acc = self.acc
        acc["iterations"].index_put_((seg, cols), a, accumulate=True)
        acc["collisions"].index_put_((seg, cols), it.collision * a, accumulate=True)
        acc["targets"].index_put_((seg, cols), it.found * a, accumulate=True)
        acc["rf_updates"].index_put_((seg, cols), it.rf_updated * a, accumulate=True)
        acc["mm_updates"].index_put_((seg, cols), it.mm_updated * a, accumulate=True)
        acc["wall"].index_put_((seg, cols), a * wall, accumulate=True)
        self.contacts.index_put_((seg, cols), it.reading.contact.to(torch.int64)
                                 * active[:, None], accumulate=True)
        self.interval += torch.stack([it.collision & active, it.found & active])
        keys = None
        if it.settle_time is not None:
            st = it.settle_time.to(torch.float64)
            acc["settle_sum"].index_put_((seg, cols), st * a, accumulate=True)
            acc["unsettled"].index_put_((seg, cols), (~it.converged) * a, accumulate=True)
            cur = acc["settle_max"][seg, cols]
            acc["settle_max"][seg, cols] = torch.where(active, torch.maximum(cur, st), cur)
            keys = it.pattern.sign().to(torch.int8).reshape(b, -1).numpy()
        cells = np.floor(it.result.pose[:, :2].numpy() / CELL_PX).astype(np.int64)
        segs = seg.numpy()
        on = active.numpy()
        # a robot stays in its cell, and often on its pattern, for several iterations: only
        # what differs from its last iteration (or is in another segment) can be new to a set
        same_seg = segs == self._last_seg
        new_cell = on & ~(same_seg & (cells == self._last_cell).all(axis=1))
        for r in np.flatnonzero(new_cell).tolist():
            self.cells[segs[r]][r].add((int(cells[r, 0]), int(cells[r, 1])))
        if keys is not None:
            last = self._last_key
            fresh = last is None or last.shape != keys.shape
            new_key = on if fresh else on & ~(same_seg & (keys == last).all(axis=1))
            for r in np.flatnonzero(new_key).tolist():
                self.patterns[segs[r]][r].add(keys[r].tobytes())
            self._last_key = keys
        self._last_cell, self._last_seg = cells, np.where(on, segs, -1)

    def state_dict(self) -> dict[str, Any]:
        self._flush()
        return {k: getattr(self, k) for k in ("acc", "contacts", "patterns", "cells",
                                              "interval", "trajectory", "weights", "tracks")}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for k, v in state.items():
            setattr(self, k, v)
        self._rows = []
        self._forget_last(self.acc["iterations"].shape[1])

    def track(self, row: np.ndarray) -> None:
        """One iteration of the learners' trajectory (n, 5)."""
        self._rows.append(row)

    def track_eval(self, stage: str, it: Iteration) -> None:
        """One iteration of every robot's path in an evaluation stage: x, y, collision,
        target found."""
        row = np.empty((it.result.pose.shape[0], 4), dtype=np.float32)
        row[:, :2] = it.result.pose[:, :2].numpy()
        row[:, 2] = it.result.collided.numpy()
        row[:, 3] = it.result.found.numpy()
        self.tracks.setdefault(stage, []).append(row)

    def eval_track(self, stage: str) -> np.ndarray:
        """(T, B, 4) float32: x, y, collision, found of every robot in an evaluation stage."""
        rows = self.tracks.get(stage)
        return np.stack(rows) if rows else np.zeros((0, 0, 4), dtype=np.float32)

    def _flush(self) -> None:
        if self._rows:
            self.trajectory.append(np.stack(self._rows))
            self._rows = []

    def trajectory_array(self) -> np.ndarray:
        """(T, n_learners, 5) float32: x, y, phase (1, 2), collision, found."""
        self._flush()
        return np.concatenate(self.trajectory) if self.trajectory else np.zeros((0, 0, 5))

    def segment(self, name: str, r: int) -> dict[str, Any]:
        """The summary statistics of robot ``r`` in one segment."""
        s = self.segments.index(name)
        n = float(self.acc["iterations"][s, r])
        per = 1000.0 / n if n else math.nan

        def settled(value: Any) -> Any:  # a pattern statistic: None where nothing settles
            return value if self.settles else None

        return {
            "iterations": int(n),
            "targets": int(self.acc["targets"][s, r]),
            "collisions": int(self.acc["collisions"][s, r]),
            "targets_per_1000": float(self.acc["targets"][s, r]) * per,
            "collisions_per_1000": float(self.acc["collisions"][s, r]) * per,
            "distinct_patterns": settled(len(self.patterns[s][r])),
            "cells_visited": len(self.cells[s][r]),
            "settle_time_mean": settled(float(self.acc["settle_sum"][s, r]) / n if n
                                        else math.nan),
            "settle_time_max": settled(float(self.acc["settle_max"][s, r])),
            "unsettled": settled(int(self.acc["unsettled"][s, r])),
            "rf_updates": int(self.acc["rf_updates"][s, r]),
            "mm_updates": int(self.acc["mm_updates"][s, r]),
            "contacts_per_sensor": dict(zip(self.sensors,
                                            self.contacts[s, r].tolist(), strict=True)),
            "wall_time_s": float(self.acc["wall"][s, r]),
        }


CELL_PX = 20.0
"""Side of the grid cells counted in a segment's ``cells_visited`` (one robot side)."""


def truncate_csv(path: Path, rows: int) -> None:
    """Keep the header and the first ``rows`` data rows of a metrics file."""
    if not path.exists():
        return
    with path.open(newline="") as fh:
        kept = [line for _, line in zip(range(rows + 1), fh, strict=False)]
    path.write_text("".join(kept))
