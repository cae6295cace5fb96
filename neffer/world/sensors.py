"""The robot's sensors (paper §2.1, Fig. 2a): where they sit, what they read, and the batched
sensing of B worlds.

:data:`SENSOR_PLACES` gives where the paper's seven obstacle sensors sit on the body and where
they look (a world's own are its config's ``sensors``, ``neffer.world.sensor_layout``);
:class:`Reading` is what the robot senses, :class:`StepResult` what one action did.
:class:`Sensors` reads the sensors of B worlds from their poses:

* obstacle distance (CS): the rays of the sensors' cones (:func:`ray_fan`), cast against each
  world's own arena by the compiled kernel ``neffer.world._sensors_kernel`` beside this module;
* target proximity (US), target distance and orientation (CS): in the same kernel call;
* contact (US): the contact sensors come from the physics (:mod:`neffer.world.physics`);
  :func:`classify` maps the direction of a contact from the robot's centre to the contact
  sensor(s) of its sector (45 degrees for the paper's table);
* the CS vector of eq. (1): :func:`neffer.sensing.scale_readings` of all the readings, the
  one implementation of eq. (1).

Coordinates are pixels with y up, headings degrees counter-clockwise from +x (radians inside,
``heading_deg * DEG``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from neffer.sensing import OBSTACLE_SENSORS, scale_readings
from neffer.world import _sensors_kernel
from neffer.world.config import WorldConfig
from neffer.world.geometry import Geometry
from neffer.world.sensor_layout import SENSOR_PLACES

__all__ = ["OBSTACLE_SENSORS", "SENSOR_PLACES", "Reading", "StepResult", "Sensors"]


DEG = math.pi / 180.0
"""Radians per degree: a heading in radians is always ``heading_deg * DEG``, one rounding,
the same in every module and kernel."""

RAY_BACKOFF = 1.0
"""Pixels the rays start inside the body, so that a slightly overlapping obstacle (the solver
allows ~0.1 px) is still hit from outside and reads ~0 rather than its far side."""



@dataclass(frozen=True)
class Reading:
    """What the robot senses (paper §2.1); single (shapes as shown) or batched (leading B).

    ``contact`` (S,) bool, ``distance`` (S,) pixels (S obstacle sensors, the paper's seven
    or ``WorldConfig.obstacle_names``), ``target_proximity`` () bool, ``target_distance`` ()
    pixels, ``target_orientation`` () degrees ("none" is ``inf`` for the distances and the
    orientation), and ``cs`` (S + 2,), the CS vector of eq. (1) in the order of
    ``neffer.sensing.CS_NAMES`` (``WorldConfig.cs_names``): exactly ``cs_vector(distance,
    target_distance, target_orientation, config.scaling)``. Float tensors use torch's default
    dtype.
    """

    contact: torch.Tensor
    distance: torch.Tensor
    target_proximity: torch.Tensor
    target_distance: torch.Tensor
    target_orientation: torch.Tensor
    cs: torch.Tensor

    def __getitem__(self, index: Any) -> Reading:
        """Index the batch dimension: ``reading[i]`` is world i's reading."""
        return Reading(*(getattr(self, f.name)[index] for f in fields(self)))

    def without(self, pruned: torch.Tensor) -> Reading:
        """The reading of a robot without the CS sensors ``pruned`` (B, S + 2) bool (order of
        ``cs``, e.g. rows of :func:`neffer.sensing.pruned_mask`): their distance, target
        distance or orientation reads "none" (``inf``) and their CS is 0. The USs (contacts,
        target proximity) are the reflexes' own sensors and stay."""
        n = self.distance.shape[-1]
        none = torch.tensor(math.inf, dtype=self.distance.dtype)
        return Reading(contact=self.contact,
                       distance=torch.where(pruned[..., :n], none, self.distance),
                       target_proximity=self.target_proximity,
                       target_distance=torch.where(pruned[..., n], none, self.target_distance),
                       target_orientation=torch.where(pruned[..., n + 1], none,
                                                      self.target_orientation),
                       cs=self.cs.masked_fill(pruned, 0.0))

    def by_role(self, member: torch.Tensor | None) -> Reading:
        """The reading as the paper's seven sensors (``OBSTACLE_SENSORS``) see it, for the
        reflexes and the hand-designed controller, which are defined on them: each reads the
        nearest distance and fires on any contact of the sensors whose role it is. ``member``
        (S, 7) bool, sensor s plays role r (:func:`role_members` of ``WorldConfig.roles``);
        None: the reading is the paper's seven already."""
        if member is None:
            return self
        none = torch.tensor(math.inf, dtype=self.distance.dtype)
        distance = torch.where(member, self.distance[..., :, None], none).amin(dim=-2)
        contact = (self.contact[..., :, None] & member).any(dim=-2)
        return Reading(contact=contact, distance=distance,
                       target_proximity=self.target_proximity,
                       target_distance=self.target_distance,
                       target_orientation=self.target_orientation, cs=self.cs)

    @property
    def us_contact(self) -> torch.Tensor:
        """Aversive US: any contact sensor fired, shape (...)."""
        return self.contact.any(dim=-1)


def role_members(roles: np.ndarray | None) -> torch.Tensor | None:
    """(S, 7) bool: ``[s, r]`` is whether sensor s plays the paper sensor r (of
    ``OBSTACLE_SENSORS``), for :meth:`Reading.by_role`, from ``roles`` (S,) int
    (``WorldConfig.roles``); None for None (the paper's seven)."""
    if roles is None:
        return None
    return torch.from_numpy(roles)[:, None] == torch.arange(len(OBSTACLE_SENSORS))


@dataclass(frozen=True)
class StepResult:
    """What one action did; single (shapes as shown) or batched (leading B).

    ``action`` (2,) the clipped action applied (turn degrees, forward pixels), float64;
    ``contact`` (S,) bool, the contact sensors after the action (see :mod:`neffer.world`);
    ``collided`` () bool, any contact; ``found`` () bool, a target was found;
    ``found_target`` () int64, its index in the layout's targets (-1 if none);
    ``pose`` (3,) float64, the robot's (x, y, heading_deg) after the action.
    """

    action: torch.Tensor
    contact: torch.Tensor
    collided: torch.Tensor
    found: torch.Tensor
    found_target: torch.Tensor
    pose: torch.Tensor

    def __getitem__(self, index: Any) -> StepResult:
        """Index the batch dimension: ``result[i]`` is world i's result."""
        return StepResult(*(getattr(self, f.name)[index] for f in fields(self)))

    @classmethod
    def of(cls, action: np.ndarray, contact: np.ndarray, found: np.ndarray, pose: np.ndarray
           ) -> StepResult:
        """The result of action (B, 2), contact (B, S) bool, found target (B,) int64 (-1:
        none) and pose (B, 3), as tensors."""
        return cls(action=torch.from_numpy(action), contact=torch.from_numpy(contact),
                   collided=torch.from_numpy(contact.any(axis=-1)),
                   found=torch.from_numpy(found >= 0), found_target=torch.from_numpy(found),
                   pose=torch.from_numpy(pose))


def classify(dx: float, dy: float, heading_rad: float, sectors: np.ndarray) -> np.ndarray:
    """(S,) bool: the contact sensor(s) in the direction (dx, dy) (world frame) from the centre
    of a robot with the given heading: the row of its sector of ``sectors`` (n, S), n equal
    sectors (``WorldConfig.contact_table``; the paper's eight of 45 degrees)."""
    n = len(sectors)
    sector = round((math.atan2(dy, dx) - heading_rad) / (2 * math.pi / n)) % n
    return sectors[sector]


def ray_fan(config: WorldConfig) -> np.ndarray:
    """The rays of the obstacle sensors' cones in the robot frame, (R, 4) float64 rows
    ``(ox, oy, dx, dy)``: origin in pixels from the centre (each sensor's place on the body,
    moved back :data:`RAY_BACKOFF` along the ray) and unit direction; sensor-major
    (``rays_per_cone`` consecutive rays per sensor, edges of the cone included, in the order
    of ``config.obstacle_names``)."""
    n = config.rays_per_cone
    spread = (np.linspace(-config.cone_half_angle, config.cone_half_angle, n) if n > 1
              else [0.0])
    places = np.array(list(config.sensor_places.values()))
    angle = np.radians(np.repeat(places[:, 2], n) + np.tile(spread, len(places)))
    direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    origin = np.repeat(places[:, :2] * (config.robot_side / 2.0), n, axis=0)
    origin -= RAY_BACKOFF * direction
    return np.ascontiguousarray(np.concatenate([origin, direction], axis=1), dtype=np.float64)


class Sensors:
    """The sensors of B robots in the arenas of ``geometry`` with ``config``: readings from
    poses, targets enabled and contacts, each world's from its own state alone."""

    def __init__(self, geometry: Geometry, config: WorldConfig) -> None:
        self.geometry = geometry
        self.config = config
        self.fan = ray_fan(config)

    def measure(self, pos: np.ndarray, angle: np.ndarray, enabled: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The raw readings of robots at ``pos`` (B, 2) with headings ``angle`` (B,) radians
        and targets ``enabled`` (B, T): floats (B, S + 2) float64 (the S obstacle distances,
        target distance, target orientation; ``inf`` for none) and the proximity US (B,)."""
        cfg, g = self.config, self.geometry
        out = np.empty((len(pos), len(cfg.sensors) + 2))
        proximity = np.empty(len(pos), np.bool_)
        _sensors_kernel.sense_all(pos, angle, self.fan, g.edges, g.circles, g.spans,
                                  g.target_xy, enabled, RAY_BACKOFF, float(cfg.obstacle_range),
                                  float(cfg.target_range), float(cfg.proximity_range), out,
                                  proximity)
        return out, proximity

    def read(self, pos: np.ndarray, angle: np.ndarray, enabled: np.ndarray,
             contact: np.ndarray) -> Reading:
        """The batched :class:`Reading` of :meth:`measure` and the contact sensors ``contact``
        (B, S) bool (float tensors in torch's default dtype; ``cs`` by eq. (1))."""
        floats, proximity = self.measure(pos, angle, enabled)
        f = torch.from_numpy(floats).to(torch.get_default_dtype())
        distance, t_dist, t_orient = f[:, :-2], f[:, -2], f[:, -1]
        return Reading(contact=torch.from_numpy(contact.copy()), distance=distance,
                       target_proximity=torch.from_numpy(proximity),
                       target_distance=t_dist, target_orientation=t_orient,
                       cs=scale_readings(f, self.config.scaling))
