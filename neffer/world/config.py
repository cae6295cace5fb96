"""World configuration (paper §2.1, §3): :class:`WorldConfig`, the robot's physical and sensor
parameters, with range checks that name the offending field.

Defaults are those of ``conf/world/default.yaml``; ``docs/world.md`` explains why.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from neffer.sensing import OBSTACLE_SENSORS, TARGET_SENSORS, TARGET_WEIGHTS, Scaling
from neffer.world.sensor_layout import (
    PAPER_SENSORS,
    afferent_cells,
    contact_sectors,
    parse_sensors,
)

__all__ = ["WorldConfig"]


def _check_range(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
                 integer: bool = False, unit: str = "") -> None:
    kind = "an int" if integer else "a number"
    ok = (isinstance(value, (int, np.integer)) if integer
          else isinstance(value, (int, float, np.integer, np.floating)))
    ok = ok and not isinstance(value, bool) and math.isfinite(float(value))
    ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise ValueError(f"WorldConfig.{name} must be {kind} in {bracket}{lo:g}, {hi:g}]"
                         f"{' ' + unit if unit else ''}, got {value!r}")


@dataclass(frozen=True)
class WorldConfig:
    """Physical and sensor parameters of the world (paper §2.1, §3; defaults:
    ``conf/world/default.yaml``).

    Lengths in pixels, angles in degrees. See :mod:`neffer.world` for what each sensor does
    and ``docs/world.md`` for why the defaults are what they are.
    """

    robot_side: float = 20.0
    """Side of the square robot."""
    max_turn: float = 180.0
    """Largest turn of one action, either way."""
    max_forward: float = 10.0
    """Largest forward step of one action."""
    max_back: float = 10.0
    """Largest backward step of one action (``forward`` is clipped to ``[-max_back, ...]``)."""
    obstacle_range: float = 80.0
    """Range of the obstacle distance sensors, from their place on the body."""
    cone_half_angle: float = 15.0
    """Half-angle of each obstacle sensor's cone (its limited angular resolution)."""
    rays_per_cone: int = 5
    """Rays spread evenly over each cone, edges included (1: a single ray on the axis)."""
    target_range: float = 200.0
    """Range of the target distance and orientation sensors, from the robot's centre."""
    proximity_range: float = 40.0
    """Range of the binary target proximity sensor, from the robot's centre."""
    found_radius: float = 12.0
    """A target is found when the robot's centre passes this close to it."""
    contact_margin: float = 1.0
    """An obstacle this close to the body at the end of an action is a (resting) contact."""
    max_substep_px: float = 2.0
    """Largest distance any point of the robot moves in one physics substep."""
    settle_substeps: int = 1
    """Zero-velocity substeps after the move, letting the solver push out residual overlap."""
    friction: float = 0.0
    """Robot-obstacle friction: 0 slides along obstacles, larger values make it stick."""
    turn_contacts: bool = False
    """Count the pushes of the turn phase as contacts too (a side or corner that sweeps into an
    obstacle while the robot turns in place), not only those of the move phase."""
    broken_contacts: tuple[str, ...] = ()
    """Contact sensors that are broken and never fire (the sensor fault of §2.3)."""
    scaling: Scaling | None = None
    """The gammas of eq. (1) per sensor kind (a mapping is converted); None derives them from
    the sensor ranges (``Scaling.for_ranges``), so that they follow the ranges."""
    sensors: Mapping[str, Any] = field(default_factory=lambda: {
        s.name: s.as_config() for s in PAPER_SENSORS})
    """The obstacle sensors' places, aims, afferent cells and roles, ``name -> {place: [x, y],
    aim: degrees, cell: [row, column], role: name}`` (``neffer.world.sensor_layout``; default
    the paper's seven, Fig. 2; more may be added, each with the paper sensor whose reflex it
    triggers as its role). Stored checked as a tuple of ``SensorSpec``: the paper's seven in
    the order of ``OBSTACLE_SENSORS``, then the extra ones (:attr:`obstacle_names`)."""
    contact_sectors: int = 8
    """Equal sectors the direction of a contact is taken in; each fires the contact sensor(s)
    nearest in direction to its centre (the paper's 45-degree table: 8). A layout with sensors
    between the paper's needs more (refused, naming this field, where a sensor would never
    fire)."""

    def __post_init__(self) -> None:
        if isinstance(self.scaling, Mapping):
            object.__setattr__(self, "scaling", Scaling(**dict(self.scaling)))
        elif not isinstance(self.scaling, Scaling | None):
            raise ValueError(f"WorldConfig.scaling must be a neffer.sensing.Scaling or a mapping "
                             f"with keys obstacle, target, orientation; got {self.scaling!r}")
        if not isinstance(self.turn_contacts, bool):
            raise ValueError(f"WorldConfig.turn_contacts must be true or false, "
                             f"got {self.turn_contacts!r}")
        object.__setattr__(self, "sensors", parse_sensors(_plain_mapping(self.sensors)))
        broken = tuple(self.broken_contacts)
        names = self.obstacle_names
        if not set(broken) <= set(names) or len(set(broken)) != len(broken):
            raise ValueError(f"WorldConfig.broken_contacts must list distinct contact sensors "
                             f"from {list(names)}, got {list(broken)}")
        object.__setattr__(self, "broken_contacts", broken)
        _check_range("contact_sectors", self.contact_sectors, 4, 360, integer=True)
        # built once, checked here (every sensor must fire somewhere); the physics reads it
        table = contact_sectors(self.sensors, self.contact_sectors)
        table.flags.writeable = False
        object.__setattr__(self, "_contact_table", table)
        _check_range("robot_side", self.robot_side, 0, 200, lo_open=True, unit="px")
        _check_range("max_turn", self.max_turn, 0, 180, lo_open=True, unit="degrees")
        _check_range("max_forward", self.max_forward, 0, 100, lo_open=True, unit="px")
        _check_range("max_back", self.max_back, 0, 100, unit="px")
        _check_range("obstacle_range", self.obstacle_range, 0, 1e4, lo_open=True, unit="px")
        _check_range("cone_half_angle", self.cone_half_angle, 0, 45, unit="degrees")
        _check_range("rays_per_cone", self.rays_per_cone, 1, 64, integer=True)
        _check_range("target_range", self.target_range, 0, 1e4, lo_open=True, unit="px")
        _check_range("proximity_range", self.proximity_range, 0, self.target_range,
                     lo_open=True, unit="px (at most target_range)")
        _check_range("found_radius", self.found_radius, 0, self.proximity_range,
                     lo_open=True, unit="px (at most proximity_range)")
        _check_range("contact_margin", self.contact_margin, 0.2, self.robot_side / 4,
                     unit="px (above the solver's 0.1 px slop, at most robot_side / 4)")
        _check_range("max_substep_px", self.max_substep_px, 0.05, self.robot_side / 4,
                     unit="px (at most robot_side / 4)")
        _check_range("settle_substeps", self.settle_substeps, 0, 100, integer=True)
        _check_range("friction", self.friction, 0, 10)
        if self.scaling is None:  # after the range checks: the gammas follow the ranges
            object.__setattr__(self, "scaling", Scaling.for_ranges(
                float(self.obstacle_range), float(self.target_range)))

    @property
    def sensor_places(self) -> dict[str, tuple[float, float, float]]:
        """``name -> (x, y, aim)`` of the obstacle sensors, in the order of
        :attr:`obstacle_names` (what ``SENSOR_PLACES`` is for the paper's layout)."""
        return {s.name: (*s.place, s.aim) for s in self.sensors}

    @property
    def obstacle_names(self) -> tuple[str, ...]:
        """The obstacle sensors, in the order of the readings, the contacts and the CS vector:
        ``OBSTACLE_SENSORS``, then the extra ones."""
        return tuple(s.name for s in self.sensors)

    @property
    def cs_names(self) -> tuple[str, ...]:
        """The CSs, in the order of the CS vector and the RF weights: :attr:`obstacle_names`,
        then T and O (``neffer.sensing.CS_NAMES`` for the paper's seven)."""
        return self.obstacle_names + TARGET_SENSORS

    @property
    def rf_keys(self) -> tuple[str, ...]:
        """The RF weights' names in the records, in the order of :attr:`cs_names`
        (``neffer.protocol.RF_KEYS`` for the paper's seven)."""
        return self.obstacle_names + TARGET_WEIGHTS

    @property
    def roles(self) -> np.ndarray | None:
        """(S,) int64: each obstacle sensor's role, an index into ``OBSTACLE_SENSORS``; None
        for the paper's seven alone (each is its own role)."""
        if len(self.sensors) == len(OBSTACLE_SENSORS):
            return None
        return np.array([OBSTACLE_SENSORS.index(s.role) for s in self.sensors], dtype=np.int64)

    @property
    def paper_sensors(self) -> bool:
        """Whether the sensors are the paper's layout (places, aims and cells)."""
        return self.sensors == PAPER_SENSORS

    @property
    def afferent_cells(self) -> dict[str, tuple[tuple[int, int], ...]] | None:
        """The afferent map's cells of the CSs for
        :func:`neffer.sensing.afferent_map`'s ``cells``; None for the paper's layout (the
        default map)."""
        return None if self.paper_sensors else afferent_cells(self.sensors)

    @property
    def contact_table(self) -> np.ndarray:
        """(contact_sectors, S) bool: the contact sensors each sector of contact directions
        fires (``neffer.world.sensor_layout.contact_sectors``), read-only."""
        return self._contact_table

    @classmethod
    def from_kwargs(cls, config: WorldConfig | None = None, **kwargs: Any) -> WorldConfig:
        """Build from keyword arguments (e.g. ``**cfg.world``), optionally overriding ``config``;
        an unknown key raises ``ValueError`` listing the known ones."""
        known = {f.name for f in fields(cls)}
        unknown = set(kwargs) - known
        if unknown:
            raise ValueError(f"unknown WorldConfig fields {sorted(unknown)}; "
                             f"known: {sorted(known)}")
        if "scaling" in kwargs and not isinstance(kwargs["scaling"], Scaling):
            kwargs["scaling"] = _plain_mapping(kwargs["scaling"])
        return replace(config or cls(), **kwargs)


def _plain_mapping(value: Any) -> Any:
    try:
        from omegaconf import DictConfig, OmegaConf
    except ImportError:  # pragma: no cover
        return value
    return OmegaConf.to_container(value, resolve=True) if isinstance(value, DictConfig) else value


