"""Where the obstacle sensors sit on the robot, where they look, and which cell of the RD-CNN
each one sets (paper Fig. 2a and 2b): the world config's ``sensors``.

Each of the seven obstacle sensors is a distance sensor (a cone of rays from its place, along
its aim) and a contact sensor at the same place: a contact fires the sensor whose place is
nearest in direction, seen from the robot's centre (:func:`contact_sectors`). Its CS sets one
cell of the first layer (the afferent map, :func:`neffer.sensing.afferent_map`); the target's
CSs keep their cells of Fig. 2b. :data:`PAPER_SENSORS` is the paper's layout, the default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from neffer.sensing import AFFERENT_CELLS, CS_NAMES, OBSTACLE_SENSORS

__all__ = ["PAPER_SENSORS", "SENSOR_PLACES", "SensorSpec", "contact_sectors", "parse_sensors"]


@dataclass(frozen=True)
class SensorSpec:
    """One obstacle sensor: ``name`` (of ``OBSTACLE_SENSORS``), ``place`` (x, y) on the body in
    half robot sides in the robot frame (x forward, y left; ``max(|x|, |y|) <= 1``), ``aim``
    degrees from the heading (counter-clockwise), ``cell`` (row, column) of the 5x5 first
    layer (row 0 at the robot's front, column 0 on its left)."""

    name: str
    place: tuple[float, float]
    aim: float
    cell: tuple[int, int]

    def as_config(self) -> dict[str, Any]:
        return {"place": list(self.place), "aim": self.aim, "cell": list(self.cell)}


PAPER_SENSORS: tuple[SensorSpec, ...] = (
    SensorSpec("F", (1.0, 0.0), 0.0, (0, 2)),
    SensorSpec("FL", (1.0, 1.0), 45.0, (0, 0)),
    SensorSpec("FR", (1.0, -1.0), -45.0, (0, 4)),
    SensorSpec("L", (0.0, 1.0), 90.0, (2, 0)),
    SensorSpec("R", (0.0, -1.0), -90.0, (2, 4)),
    SensorSpec("BL", (-1.0, 1.0), 135.0, (4, 0)),
    SensorSpec("BR", (-1.0, -1.0), -135.0, (4, 4)),
)
"""The paper's seven (Fig. 2a, 2b): corners aimed at +-45 and +-135 degrees, sides at +-90."""

SENSOR_PLACES: dict[str, tuple[float, float, float]] = {
    s.name: (*s.place, s.aim) for s in PAPER_SENSORS}
"""The paper's places and aims as ``name -> (x, y, aim)`` (:data:`PAPER_SENSORS`)."""

_TARGET_CELLS = {cell for name in CS_NAMES[len(OBSTACLE_SENSORS):] for cell in AFFERENT_CELLS[name]}


def parse_sensors(value: Any, field: str = "WorldConfig.sensors") -> tuple[SensorSpec, ...]:
    """The sensors of a config, checked: a mapping ``name -> {place: [x, y], aim: deg, cell:
    [row, col]}`` (a sensor or a key not given keeps the paper's value) or a sequence of
    :class:`SensorSpec`; returns them in the order of ``OBSTACLE_SENSORS``. A bad value is
    refused naming ``field``, the sensor and the allowed range."""
    if value is None:
        return PAPER_SENSORS
    if isinstance(value, (tuple, list)) and all(isinstance(s, SensorSpec) for s in value):
        specs = {s.name: s for s in value}
    elif isinstance(value, Mapping):
        paper = {s.name: s for s in PAPER_SENSORS}
        specs = dict(paper)  # a sensor not named keeps the paper's place, aim and cell
        for name, spec in value.items():
            if name not in paper:
                raise ValueError(f"{field}: unknown sensor {name!r}; the sensors are "
                                 f"{list(OBSTACLE_SENSORS)}")
            spec = dict(spec or {})
            unknown = set(spec) - {"place", "aim", "cell"}
            if unknown:
                raise ValueError(f"{field}.{name}: unknown keys {sorted(unknown)}; known: "
                                 f"place, aim, cell")
            base = paper[name].as_config()
            specs[name] = _spec(name, {**base, **spec}, field)
    else:
        raise ValueError(f"{field} must be a mapping sensor name -> {{place, aim, cell}}, "
                         f"got {value!r}")
    if set(specs) != set(OBSTACLE_SENSORS):
        raise ValueError(f"{field} must name the seven sensors {list(OBSTACLE_SENSORS)} (the "
                         f"CS vector's obstacle entries), got {sorted(specs)}")
    ordered = tuple(specs[n] for n in OBSTACLE_SENSORS)
    seen: dict[tuple[int, int], str] = {}
    for s in ordered:
        if s.cell in _TARGET_CELLS:
            raise ValueError(f"{field}.{s.name}.cell {list(s.cell)} is a cell of the target's "
                             f"CSs {sorted(map(list, _TARGET_CELLS))}")
        if s.cell in seen:
            raise ValueError(f"{field}: {seen[s.cell]} and {s.name} would set the same cell "
                             f"{list(s.cell)}")
        seen[s.cell] = s.name
    return ordered


def _spec(name: str, d: Mapping[str, Any], field: str) -> SensorSpec:
    where = f"{field}.{name}"
    place = d["place"]
    if not (_numbers(place, 2) and max(abs(float(v)) for v in place) <= 1.0):
        raise ValueError(f"{where}.place must be [x, y] in half robot sides with "
                         f"max(|x|, |y|) <= 1 (on or inside the body), got {place!r}")
    aim = d["aim"]
    if not (_numbers([aim], 1) and -180.0 <= float(aim) <= 180.0):
        raise ValueError(f"{where}.aim must be a number in [-180, 180] degrees, got {aim!r}")
    cell = d["cell"]
    if not (isinstance(cell, (list, tuple)) and len(cell) == 2
            and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= v <= 4
                    for v in cell)):
        raise ValueError(f"{where}.cell must be [row, column] with ints in [0, 4] (the 5x5 "
                         f"first layer of Fig. 2b), got {cell!r}")
    return SensorSpec(name, (float(place[0]), float(place[1])), float(aim),
                      (int(cell[0]), int(cell[1])))


def _numbers(x: Any, n: int) -> bool:
    return (isinstance(x, (list, tuple)) and len(x) == n
            and all(isinstance(v, (int, float, np.integer, np.floating))
                    and not isinstance(v, bool) and math.isfinite(float(v)) for v in x))


def contact_sectors(sensors: tuple[SensorSpec, ...]) -> np.ndarray:
    """(8, 7) bool: for each 45-degree sector of contact directions from the robot's centre
    (counter-clockwise from the front), the contact sensors it fires: those whose place is
    nearest in direction (all of them on a tie). For the paper's layout the back sector,
    which has no sensor of its own, fires both back corners."""
    angles = np.array([math.atan2(s.place[1], s.place[0]) for s in sensors])
    out = np.zeros((8, len(sensors)), dtype=bool)
    for k in range(8):
        gap = np.abs((angles - k * math.pi / 4 + math.pi) % (2 * math.pi) - math.pi)
        out[k] = gap <= gap.min() + 1e-9
    return out


def afferent_cells(sensors: tuple[SensorSpec, ...]) -> dict[str, tuple[tuple[int, int], ...]]:
    """The afferent map's cells of all nine CSs: the sensors' own, the target's of Fig. 2b."""
    return {**{s.name: (s.cell,) for s in sensors},
            **{n: AFFERENT_CELLS[n] for n in CS_NAMES[len(OBSTACLE_SENSORS):]}}
