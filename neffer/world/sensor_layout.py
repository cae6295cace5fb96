"""Where the obstacle sensors sit on the robot, where they look, and which cell of the RD-CNN
each one sets (paper Fig. 2a and 2b): the world config's ``sensors``.

Each obstacle sensor is a distance sensor (a cone of rays from its place, along its aim) and a
contact sensor at the same place: a contact fires the sensor whose place is nearest in
direction, seen from the robot's centre, with the directions taken in equal sectors
(:func:`contact_sectors`). Its CS sets one cell of the first layer (the afferent map,
:func:`neffer.sensing.afferent_map`); the target's CSs keep their cells of Fig. 2b.

:data:`PAPER_SENSORS` is the paper's layout, the default. The paper's seven are always there
(the reflexes of §2.3 are defined on them); a robot may carry more (the paper's §4: more
sensors "to verify the sensor fusion allowed by the framework"). Each extra sensor has a
``role``, the paper sensor whose reflex its contact triggers and whose place it takes for the
hand-designed controller (:attr:`SensorSpec.role`); its CS is a CS of its own, with its own
cell and RF weight.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from neffer.sensing import AFFERENT_CELLS, OBSTACLE_SENSORS, TARGET_SENSORS

__all__ = ["PAPER_SENSORS", "SENSOR_PLACES", "SensorSpec", "contact_sectors", "parse_sensors"]

_KEYS = ("place", "aim", "cell", "role")


@dataclass(frozen=True)
class SensorSpec:
    """One obstacle sensor: ``name``, ``place`` (x, y) on the body in half robot sides in the
    robot frame (x forward, y left; ``max(|x|, |y|) <= 1``), ``aim`` degrees from the heading
    (counter-clockwise), ``cell`` (row, column) of the 5x5 first layer (row 0 at the robot's
    front, column 0 on its left), ``role`` the paper sensor (of ``OBSTACLE_SENSORS``) it acts
    as for the reflexes and the designed controller (a paper sensor's is its own name)."""

    name: str
    place: tuple[float, float]
    aim: float
    cell: tuple[int, int]
    role: str = ""

    def __post_init__(self) -> None:
        if not self.role:
            object.__setattr__(self, "role", self.name)

    def as_config(self) -> dict[str, Any]:
        return {"place": list(self.place), "aim": self.aim, "cell": list(self.cell),
                "role": self.role}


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

_TARGET_CELLS = {cell for name in TARGET_SENSORS for cell in AFFERENT_CELLS[name]}


def parse_sensors(value: Any, field: str = "WorldConfig.sensors") -> tuple[SensorSpec, ...]:
    """The sensors of a config, checked: a mapping ``name -> {place: [x, y], aim: deg, cell:
    [row, col], role: name}`` or a sequence of :class:`SensorSpec`. A paper sensor not named,
    or a key of it not given, keeps the paper's value; an extra sensor gives all four keys
    (its ``role`` one of the paper's seven). Returns the paper's seven in the order of
    ``OBSTACLE_SENSORS``, then the extra ones in the order given. A bad value is refused
    naming ``field``, the sensor and the allowed range."""
    if value is None:
        return PAPER_SENSORS
    paper = {s.name: s for s in PAPER_SENSORS}
    if isinstance(value, (tuple, list)) and all(isinstance(s, SensorSpec) for s in value):
        if len({s.name for s in value}) != len(value):
            raise ValueError(f"{field}: each sensor may be named once, got "
                             f"{[s.name for s in value]}")
        value = {s.name: s.as_config() for s in value}  # checked as a mapping
    if isinstance(value, Mapping):
        specs = dict(paper)  # a sensor not named keeps the paper's place, aim and cell
        for name, spec in value.items():
            spec = dict(spec or {})
            unknown = set(spec) - set(_KEYS)
            if unknown:
                raise ValueError(f"{field}.{name}: unknown keys {sorted(unknown)}; known: "
                                 f"{', '.join(_KEYS)}")
            if name in paper:
                specs[name] = _spec(name, {**paper[name].as_config(), **spec}, field)
                continue
            if not (isinstance(name, str) and name.isidentifier()) or name in TARGET_SENSORS:
                raise ValueError(f"{field}: a sensor's name must be an identifier other than "
                                 f"the target's CSs {list(TARGET_SENSORS)}, got {name!r}")
            missing = [k for k in _KEYS if k not in spec]
            if missing:
                raise ValueError(f"{field}.{name}: an extra sensor (not one of the paper's "
                                 f"{list(OBSTACLE_SENSORS)}) must give {', '.join(_KEYS)}; "
                                 f"missing {missing}")
            specs[name] = _spec(name, spec, field, extra=True)
    else:
        raise ValueError(f"{field} must be a mapping sensor name -> {{place, aim, cell, role}}, "
                         f"got {value!r}")
    absent = [n for n in OBSTACLE_SENSORS if n not in specs]
    if absent:
        raise ValueError(f"{field} must keep the paper's seven sensors {list(OBSTACLE_SENSORS)} "
                         f"(the reflexes act on them; prune a CS with sensing.pruned), missing "
                         f"{absent}")
    ordered = tuple(specs[n] for n in OBSTACLE_SENSORS) + tuple(
        s for n, s in specs.items() if n not in paper)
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


def _spec(name: str, d: Mapping[str, Any], field: str, extra: bool = False) -> SensorSpec:
    where = f"{field}.{name}"
    role = d["role"]
    if extra and role not in OBSTACLE_SENSORS:
        raise ValueError(f"{where}.role must be one of the paper's sensors "
                         f"{list(OBSTACLE_SENSORS)} (whose reflex its contact triggers), "
                         f"got {role!r}")
    if not extra and role != name:
        raise ValueError(f"{where}.role of a paper sensor is its own name {name!r}, got "
                         f"{role!r}")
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
                      (int(cell[0]), int(cell[1])), str(role))


def _numbers(x: Any, n: int) -> bool:
    return (isinstance(x, (list, tuple)) and len(x) == n
            and all(isinstance(v, (int, float, np.integer, np.floating))
                    and not isinstance(v, bool) and math.isfinite(float(v)) for v in x))


def contact_sectors(sensors: tuple[SensorSpec, ...], n: int = 8,
                    field: str = "WorldConfig.contact_sectors") -> np.ndarray:
    """(n, S) bool: for each of ``n`` equal sectors of contact directions from the robot's
    centre (sector k centred on ``k * 360 / n`` degrees counter-clockwise from the front), the
    contact sensors it fires: those whose place is nearest in direction to the sector's centre
    (all of them on a tie). For the paper's layout and n = 8 the back sector, which has no
    sensor of its own, fires both back corners. A sensor that no sector fires is refused,
    naming ``field``: its contacts would go to its neighbours."""
    angles = np.array([math.atan2(s.place[1], s.place[0]) for s in sensors])
    out = np.zeros((n, len(sensors)), dtype=bool)
    for k in range(n):
        gap = np.abs((angles - k * 2 * math.pi / n + math.pi) % (2 * math.pi) - math.pi)
        out[k] = gap <= gap.min() + 1e-9
    never = [s.name for s, fired in zip(sensors, out.any(axis=0), strict=True) if not fired]
    if never:
        raise ValueError(f"{field} = {n}: no sector of contact directions is nearest to the "
                         f"place of {never}, so their contacts would never fire; use more "
                         f"sectors (e.g. {2 * n})")
    return out


def afferent_cells(sensors: tuple[SensorSpec, ...]) -> dict[str, tuple[tuple[int, int], ...]]:
    """The afferent map's cells of all CSs: the sensors' own, in their order, then the
    target's of Fig. 2b."""
    return {**{s.name: (s.cell,) for s in sensors},
            **{n: AFFERENT_CELLS[n] for n in TARGET_SENSORS}}
