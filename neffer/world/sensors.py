"""The robot's sensors (paper §2.1, Fig. 2a): what they read and how it is computed.

:data:`SENSOR_PLACES` gives where the seven obstacle sensors sit on the body and where they
look; :class:`Reading` is what the robot senses, :class:`StepResult` what one action did. The
functions here are the sensor computations :class:`~neffer.world.WorldBatch` calls, batched
over B worlds:

* contact (US): :func:`_classify` maps the direction of a contact from the robot's centre to
  the contact sensor(s) of its 45-degree sector (the contact points come from pymunk);
* obstacle distance (CS): :func:`_ray_fan` lays out the rays of the seven cones in the robot
  frame (:func:`_fan_array` for the kernels); the compiled ``neffer.world._kernel.sense_all``
  casts them, with the target sensors, in one call per ``sense()``;
  :func:`_obstacle_distances` is the vectorised numpy version (``_Geometry.cast`` of
  ``neffer.world._raycast``), the kernel's reference;
* target proximity (US), target distance and orientation (CS): in the same kernel;
  :func:`_target_sensors` is their numpy reference;
* the CS vector of eq. (1): :func:`_reading` calls :func:`neffer.sensing.cs_vector` on the
  distances, the one implementation of eq. (1).

Coordinates are pixels with y up, headings degrees counter-clockwise from +x; positions and
headings enter the computations as complex numbers (``centre = x + iy``, ``rot = exp(i
heading)``), so rotating into and out of the robot frame is one multiplication.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from neffer.sensing import OBSTACLE_SENSORS, Scaling, cs_vector
from neffer.world._raycast import _Geometry
from neffer.world.config import WorldConfig

__all__ = ["OBSTACLE_SENSORS", "SENSOR_PLACES", "Reading", "StepResult"]

SENSOR_PLACES: dict[str, tuple[float, float, float]] = {
    "F": (1.0, 0.0, 0.0),
    "FL": (1.0, 1.0, 45.0),
    "FR": (1.0, -1.0, -45.0),
    "L": (0.0, 1.0, 90.0),
    "R": (0.0, -1.0, -90.0),
    "BL": (-1.0, 1.0, 135.0),
    "BR": (-1.0, -1.0, -135.0),
}
"""Sensor place on the body as (x, y) in half robot sides in the robot frame (x forward, y left)
and the direction it looks, in degrees from the heading (Fig. 2a)."""

_RAY_BACKOFF = 1.0  # px; rays start this far inside the body, so a slightly overlapping obstacle
# (the solver allows ~0.1 px) is still hit from outside and reads ~0 rather than its far side

# The eight 45-degree contact sectors, counter-clockwise from the front, and the sensors each
# one fires (the back sector, which has no sensor of its own, fires both back corners).
_SECTOR_SENSORS = np.zeros((8, len(OBSTACLE_SENSORS)), dtype=bool)
for _k, _names in enumerate([("F",), ("FL",), ("L",), ("BL",), ("BL", "BR"), ("BR",), ("R",),
                             ("FR",)]):
    for _n in _names:
        _SECTOR_SENSORS[_k, OBSTACLE_SENSORS.index(_n)] = True


@dataclass(frozen=True)
class Reading:
    """What the robot senses (paper §2.1); single (shapes as shown) or batched (leading B).

    ``contact`` (7,) bool, ``distance`` (7,) pixels, ``target_proximity`` () bool,
    ``target_distance`` () pixels, ``target_orientation`` () degrees ("none" is ``inf`` for
    the three distances and the orientation), and ``cs`` (9,), the CS vector of eq. (1) in the
    order of ``neffer.sensing.CS_NAMES``: exactly ``cs_vector(distance, target_distance,
    target_orientation, config.scaling)``. Float tensors use torch's default dtype.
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

    @property
    def us_contact(self) -> torch.Tensor:
        """Aversive US: any contact sensor fired, shape (...)."""
        return self.contact.any(dim=-1)


@dataclass(frozen=True)
class StepResult:
    """What one action did; single (shapes as shown) or batched (leading B).

    ``action`` (2,) the clipped action applied (turn degrees, forward pixels), float64;
    ``contact`` (7,) bool, the contact sensors after the action (see :mod:`neffer.world`);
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


# ---------------------------------------------------------------- contact sensors


def _classify(dx: float, dy: float, heading_rad: float) -> np.ndarray:
    """(7,) bool: the contact sensor(s) in the direction (dx, dy) (world frame) from the centre
    of a robot with the given heading; one of eight 45-degree sectors."""
    sector = round((math.atan2(dy, dx) - heading_rad) / (math.pi / 4)) % 8
    return _SECTOR_SENSORS[sector]


# ---------------------------------------------------------------- obstacle distance sensors


def _ray_fan(config: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """The rays of the seven obstacle sensor cones in the robot frame, sensor-major
    (``rays_per_cone`` consecutive rays per sensor, in the order of ``OBSTACLE_SENSORS``).

    Returns ``angle`` (R,) radians from the heading and ``origin`` (R, 2) pixels from the
    centre: each sensor's place on the body, moved back ``_RAY_BACKOFF`` along the ray.
    """
    n = config.rays_per_cone
    spread = (np.linspace(-config.cone_half_angle, config.cone_half_angle, n) if n > 1
              else [0.0])
    places = np.array([SENSOR_PLACES[s] for s in OBSTACLE_SENSORS])
    angle = np.radians(np.repeat(places[:, 2], n) + np.tile(spread, len(places)))
    origin = np.repeat(places[:, :2] * (config.robot_side / 2.0), n, axis=0)
    origin -= _RAY_BACKOFF * np.stack([np.cos(angle), np.sin(angle)], 1)
    return angle, origin


def _fan_array(angle: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The ray fan of :func:`_ray_fan` (``angle`` (R,) radians, ``origin`` (R, 2) pixels) as
    the kernels take it: (R, 4) float64 rows ``(ox, oy, dx, dy)`` in the robot frame."""
    return np.ascontiguousarray(np.column_stack([origin, np.cos(angle), np.sin(angle)]),
                                dtype=np.float64)


def _obstacle_distances(geom: _Geometry, rot: np.ndarray, centre: np.ndarray,
                        ray_origin: np.ndarray, ray_dir: np.ndarray, obstacle_range: float,
                        out: np.ndarray) -> np.ndarray:
    """The seven obstacle distance sensors (B, 7) into ``out`` and returned, by the numpy ray
    cast (the reference of the compiled ``_kernel.obstacle_sensors``).

    ``rot`` = exp(i heading) and ``centre`` = x + iy, both complex (B, 1); ``ray_origin`` and
    ``ray_dir`` the complex robot-frame rays (R,) of :func:`_ray_fan`. Each sensor reads its
    nearest hit in pixels from its place (0 if touching), ``inf`` beyond ``obstacle_range``.
    """
    dist = geom.cast(centre + rot * ray_origin, rot * ray_dir)
    dist = dist.reshape(len(out), len(OBSTACLE_SENSORS), -1).min(axis=2)
    np.maximum(dist - _RAY_BACKOFF, 0.0, out=out)
    out[dist > obstacle_range + _RAY_BACKOFF] = np.inf
    return out


# ---------------------------------------------------------------- target sensors


def _target_sensors(targets: np.ndarray, enabled: np.ndarray, rot: np.ndarray,
                    centre: np.ndarray, target_range: float, rows: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Target distance and orientation sensors, both (B,) float64, in numpy (the reference of
    the compiled ``_kernel.sense_all``).

    ``targets`` (B, T) complex positions, ``enabled`` (B, T) bool, ``rot`` and ``centre``
    complex (B, 1), ``rows`` = ``arange(B)``. The nearest enabled target within
    ``target_range`` of the centre gives its distance (pixels) and the signed angle (degrees,
    (-180, 180], positive to the robot's left) from the heading to it; ``inf`` for both if
    none. Target sensors see through obstacles.
    """
    rel = targets - centre  # (B, T)
    r = np.where(enabled, np.abs(rel), np.inf)
    k = r.argmin(axis=1)
    t_dist = r[rows, k]
    seen = t_dist <= target_range
    z = rel[rows, k] / rot[:, 0]  # target direction in the robot frame
    return (np.where(seen, t_dist, np.inf),
            np.where(seen, np.degrees(np.arctan2(z.imag, z.real)), np.inf))


# ---------------------------------------------------------------- results as tensors


def _reading(contact: np.ndarray, proximity: np.ndarray, floats: np.ndarray, scaling: Scaling
             ) -> tuple[Reading, np.ndarray]:
    """The :class:`Reading` of contact (..., 7) bool, proximity (...) bool and ``floats``
    (..., 9) = distance (7), target distance, target orientation; the CS vector is eq. (1) by
    :func:`neffer.sensing.cs_vector`. Also returns ``floats`` in the reading's float dtype
    (torch's default), the numpy array its float tensors are views of."""
    f = torch.from_numpy(floats).to(torch.get_default_dtype())
    distance, t_dist, t_orient = f[..., :7], f[..., 7], f[..., 8]
    return Reading(contact=torch.from_numpy(contact), distance=distance,
                   target_proximity=torch.from_numpy(np.asarray(proximity)),
                   target_distance=t_dist, target_orientation=t_orient,
                   cs=cs_vector(distance, t_dist, t_orient, scaling)), f.numpy()


def _step_result(action: np.ndarray, contact: np.ndarray, found: np.ndarray, pose: np.ndarray
                 ) -> tuple[StepResult, np.ndarray]:
    """The :class:`StepResult` of action (..., 2), contact (..., 7), found target (...) int64
    (-1: none) and pose (..., 3). Also returns its ``found`` as the numpy bool array (...)
    the tensor is a view of."""
    found = np.asarray(found)
    hit = np.asarray(found >= 0)
    return StepResult(action=torch.from_numpy(action), contact=torch.from_numpy(contact),
                      collided=torch.from_numpy(np.asarray(contact.any(axis=-1))),
                      found=torch.from_numpy(hit), found_target=torch.from_numpy(found),
                      pose=torch.from_numpy(pose)), hit
