"""B independent worlds sensed and stepped with one call (paper §2.1, §3): :class:`WorldBatch`.

It holds each world's state (the robot's pose, the targets enabled, the contact sensors of the
last action) and composes the blocks that read and change it: the sensors
(:class:`neffer.world.sensors.Sensors`), the physics (:class:`neffer.world.physics.Physics`,
one pymunk space per world) and the target mechanism (§3). A world's run is a function of its
own layout, config, state and actions alone: stepped alone or beside any others, it gives the
same bits. The state is the checkpoint (:meth:`WorldBatch.state_dict`), and nothing else
carries from one action to the next, so a batch built afresh and loaded steps exactly as the
one that saved.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neffer.world import _physics_kernel
from neffer.world.config import WorldConfig
from neffer.world.geometry import Geometry
from neffer.world.layout import Layout, check_robot_pose, parse_layout, read_layout
from neffer.world.physics import Physics
from neffer.world.sensors import DEG, Reading, Sensors, StepResult

__all__ = ["WorldBatch"]

_STATE_KEYS = ("poses", "enabled", "contact")


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles to [-180, 180) degrees."""
    return (a + 180.0) % 360.0 - 180.0


def _to_layout(layout: Any, robot_side: float) -> Layout:
    if isinstance(layout, (str, Path)):
        if Path(layout).suffix not in (".yaml", ".yml"):
            raise ValueError(f"WorldBatch: layout must be a Layout, a mapping in the arena "
                             f"format or the path of a layout file (.yaml), got {layout!r}; a "
                             f"named arena is neffer.load_arena({str(layout)!r})")
        return read_layout(layout, robot_side=robot_side)
    return parse_layout(layout, robot_side=robot_side)


class WorldBatch:
    """B independent worlds stepped and sensed with one call (paper §2.1, §3; all tensors have
    leading B).

    ``WorldBatch(layouts, **config)`` with ``layouts`` a sequence of B layouts (dicts,
    DictConfigs, :class:`~neffer.world.Layout` or arena names), or one layout and
    ``batch_size=B``. ``config`` holds :class:`WorldConfig` fields (or pass ``config=``).
    Every robot starts at its layout's ``start`` with all targets enabled.

    Target tensors are padded to T = the largest number of targets of any layout (at least 1);
    padding columns are never enabled. :meth:`state_dict` / :meth:`load_state_dict` save and
    restore everything that changes while stepping.
    """

    def __init__(self, layouts: Any, batch_size: int | None = None, *,
                 config: WorldConfig | None = None, **kwargs: Any) -> None:
        self.config = WorldConfig.from_kwargs(config, **kwargs)
        cfg = self.config
        if isinstance(layouts, (str, Path, Mapping, Layout)):
            items = [layouts] * int(1 if batch_size is None else batch_size)
        else:
            items = list(layouts)
            if batch_size is not None and batch_size != len(items):
                raise ValueError(f"batch_size={batch_size} but {len(items)} layouts were given")
        if not items:
            raise ValueError("a WorldBatch needs at least one world")
        parsed: dict[int, Layout] = {}
        self.layouts: tuple[Layout, ...] = tuple(
            parsed.setdefault(id(item), _to_layout(item, cfg.robot_side)) for item in items)
        self.batch_size = len(self.layouts)
        self._geom = Geometry(self.layouts)
        self._sensors = Sensors(self._geom, cfg)
        self._physics = Physics(self.layouts, self._geom, cfg)
        n_b = self.batch_size
        self._pos = np.zeros((n_b, 2))
        self._heading = np.zeros(n_b)  # degrees in [-180, 180): the state
        self._angle = np.zeros(n_b)  # radians, always self._heading * DEG
        self._enabled = self._geom.target_valid.copy()
        self._contact = np.zeros((n_b, len(cfg.sensors)), dtype=bool)
        self.reset()

    # ---------------------------------------------------------------- state

    @property
    def poses(self) -> torch.Tensor:
        """Robot poses (B, 3) as (x, y, heading_deg), float64; heading in [-180, 180)."""
        return torch.from_numpy(self._pose_np())

    def _pose_np(self) -> np.ndarray:
        return np.concatenate([self._pos, self._heading[:, None]], axis=1)

    @property
    def enabled(self) -> torch.Tensor:
        """(B, T) bool: which targets the target sensors can see (padding columns False)."""
        return torch.from_numpy(self._enabled.copy())

    @property
    def substep_px(self) -> torch.Tensor:
        """(B,) float64: each world's largest move of any point of the robot within one
        physics substep, in px (``max_substep_px``, or a quarter of the thinnest obstacle of
        the world's arena if that is less)."""
        return torch.from_numpy(self._physics.substep_px.copy())

    def _worlds(self, index: Any) -> np.ndarray:
        """The worlds an ``index`` argument names: all for None, else the one world."""
        if index is None:
            return np.arange(self.batch_size)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"index must be an int (a world of the batch) or None, "
                            f"got {index!r}")
        if not 0 <= index < self.batch_size:
            raise IndexError(f"index {index} out of range for a batch of {self.batch_size} "
                             f"worlds (0..{self.batch_size - 1})")
        return np.array([int(index)])

    def reset(self, index: int | None = None) -> None:
        """Put world ``index`` (all worlds if None) back at its layout's start pose, at rest,
        with all its targets enabled; the other worlds are not touched. Raises ``TypeError``
        if ``index`` is not an int and ``IndexError`` if it names no world of the batch."""
        worlds = self._worlds(index)
        self._enabled[worlds] = self._geom.target_valid[worlds]
        starts = np.array([self.layouts[i].start for i in worlds], dtype=np.float64)
        self._set_poses(worlds, starts[:, 0], starts[:, 1], starts[:, 2])

    def place_robot(self, x: Any, y: Any, heading_deg: Any, *, index: int | None = None) -> None:
        """Put robots at poses: scalars or (B,) arrays for all worlds, or scalars for world
        ``index``; the robots are at rest and the contact sensors show what touches them.

        Raises ``ValueError`` naming the argument if x, y or heading_deg is not a finite number
        (or (B,) array of them), ``TypeError`` / ``IndexError`` for an ``index`` that is not an
        int / names no world, and :class:`~neffer.world.LayoutError` if a robot would be
        outside the arena or overlap an obstacle (touching is allowed and shows as a contact).
        """
        worlds = self._worlds(index)
        xs, ys, hs = (_pose_arg(name, v, worlds.shape, index is None)
                      for name, v in (("x", x), ("y", y), ("heading_deg", heading_deg)))
        for k, i in enumerate(worlds):
            check_robot_pose(self.layouts[i], float(xs[k]), float(ys[k]), float(hs[k]),
                             self.config.robot_side, what=f"place_robot (world {i})")
        self._set_poses(worlds, xs, ys, hs)

    def _set_poses(self, worlds: np.ndarray, xs: np.ndarray, ys: np.ndarray, hs: np.ndarray
                   ) -> None:
        """Robots of ``worlds`` at (xs, ys, hs degrees), at rest, with the contact sensors of
        what touches them there; no checks."""
        self._pos[worlds, 0], self._pos[worlds, 1] = xs, ys
        self._heading[worlds] = _wrap_deg(np.asarray(hs, dtype=np.float64))
        self._angle[worlds] = self._heading[worlds] * DEG
        self._contact[worlds] = self._physics.place(worlds, self._pos[worlds],
                                                    self._angle[worlds])

    # ---------------------------------------------------------------- checkpoints

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Everything that changes while stepping, each once, as plain tensors (copies):

        ``poses`` (B, 3) float64, each robot's (x, y, heading_deg) as :attr:`poses`;
        ``enabled`` (B, T) bool, the target mask as :attr:`enabled`; ``contact`` (B, S) bool,
        the contact sensors of the last action (or placement).

        Taking it changes nothing. Restore it with :meth:`load_state_dict` into a batch built
        from the same layouts and config: that batch then steps bit for bit as this one.
        """
        return {"poses": torch.from_numpy(self._pose_np()),
                "enabled": torch.from_numpy(self._enabled.copy()),
                "contact": torch.from_numpy(self._contact.copy())}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict`: the poses, the target mask and the contact sensors
        exactly as saved (the contacts are not recomputed).

        Raises ``ValueError`` if a key is missing or unknown, or a value has the wrong shape or
        dtype, non-finite poses, a heading outside [-180, 180), or enables a padding target
        column; nothing changes then. Poses are not checked against the layout (a saved pose may
        rest ~0.1 px inside an obstacle, as the solver allows).
        """
        if not isinstance(state, Mapping):
            raise ValueError(f"state must be a mapping with keys {list(_STATE_KEYS)} (from "
                             f"state_dict()), got {type(state).__name__}")
        missing = [k for k in _STATE_KEYS if k not in state]
        unknown = sorted(set(state) - set(_STATE_KEYS))
        if missing or unknown:
            raise ValueError(f"state must have exactly the keys {list(_STATE_KEYS)}; "
                             f"missing {missing}, unknown {unknown}")
        n_b, n_t = self.batch_size, self._enabled.shape[1]
        poses = _state_value(state, "poses", (n_b, 3), "float", "(x, y, heading_deg) per world")
        enabled = _state_value(state, "enabled", (n_b, n_t), "bool",
                               "target mask, padded to the most targets of any layout")
        contact = _state_value(state, "contact", (n_b, len(self.config.sensors)), "bool",
                               "contact sensors per world")
        if not np.isfinite(poses).all():
            raise ValueError("state['poses'] must be finite")
        if not ((poses[:, 2] >= -180.0) & (poses[:, 2] < 180.0)).all():
            raise ValueError("state['poses'] headings must lie in [-180, 180) degrees")
        if (enabled & ~self._geom.target_valid).any():
            raise ValueError("state['enabled'] enables a padding column (a target index beyond "
                             "the world's layout)")
        self._pos = np.ascontiguousarray(poses[:, :2])
        self._heading = np.ascontiguousarray(poses[:, 2])
        self._angle = self._heading * DEG
        self._enabled = enabled
        self._contact = contact

    # ---------------------------------------------------------------- sensing and acting

    def sense(self) -> Reading:
        """All sensors of all worlds (batched :class:`Reading`, leading dim B); ``cs`` is
        eq. (1) of the distances by :func:`neffer.sensing.cs_vector`."""
        return self._sensors.read(self._pos, self._angle, self._enabled, self._contact)

    def step(self, u: Any) -> StepResult:
        """Apply one action per world, ``u`` (B, 2) = (turn_deg, forward_px), through pymunk.

        Turns first, then moves; see :mod:`neffer.world.physics`. A target is found when the
        robot's centre passes within ``found_radius`` of it; the found target is disabled until
        another one is found, which enables it again (§3). Returns the batched
        :class:`StepResult` (contacts, target found, new poses). Raises ``ValueError`` if ``u``
        is not numeric, not of shape (B, 2), or not finite.
        """
        u = _as_actions(u, (self.batch_size, 2))
        action, pos, heading, angle, contact = self._physics.step(u, self._pos, self._heading,
                                                                  self._angle)
        found = np.empty(self.batch_size, dtype=np.int64)
        g = self._geom
        _physics_kernel.find_targets(self._pos, pos, g.target_xy, g.target_valid,
                                     self._enabled, float(self.config.found_radius), found)
        self._pos, self._heading, self._angle, self._contact = pos, heading, angle, contact
        return StepResult.of(action, contact.copy(), found, self._pose_np())


# ---------------------------------------------------------------- argument checks


def _short(value: Any, n: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _as_actions(u: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``u`` as a C-contiguous float64 array of ``shape`` ((B, 2) or (2,)) of (turn_deg,
    forward_px); ``ValueError`` if it is not numeric (ints or floats), of another shape, or not
    finite."""
    try:
        if isinstance(u, torch.Tensor) and u.dtype != torch.bool:
            arr = (u.detach() if u.requires_grad else u).cpu().numpy()
        else:
            arr = np.asarray(u)
    except (TypeError, ValueError):  # e.g. ragged nested lists
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise ValueError(f"u must be numeric (turn_deg, forward_px) of shape {shape}, "
                         f"got {_short(u)}")
    if arr.shape != shape:
        raise ValueError(f"u must have shape {shape} (turn_deg, forward), got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("u must be finite")
    return arr


def _pose_arg(name: str, value: Any, shape: tuple[int, ...], batched: bool) -> np.ndarray:
    """A ``place_robot`` argument as a float64 array of ``shape``; ``ValueError`` naming the
    argument unless it is a finite real number (or, ``batched``, an array of them)."""
    what = f"a finite number or a {shape} array of them" if batched else "a finite number"
    try:
        arr = np.asarray(value.detach().cpu() if isinstance(value, torch.Tensor) else value)
        ok = arr.dtype.kind in "iuf"
        arr = np.broadcast_to(arr.astype(np.float64), shape).copy() if ok else arr
    except (TypeError, ValueError):
        ok = False
    if not ok or not np.isfinite(arr).all():
        raise ValueError(f"place_robot: {name} must be {what}, got {_short(value)}")
    return arr


def _state_value(state: Mapping[str, Any], key: str, shape: tuple[int, ...], kind: str,
                 what: str) -> np.ndarray:
    """``state[key]`` (a tensor or array) as a new float64 / bool array of ``shape``."""
    value = state[key]
    arr = np.asarray(value.detach().cpu() if isinstance(value, torch.Tensor) else value)
    if arr.shape != shape:
        raise ValueError(f"state[{key!r}] must have shape {shape} ({what}), got {arr.shape}")
    if kind == "bool" and arr.dtype != np.bool_:
        raise ValueError(f"state[{key!r}] must be bool, got {arr.dtype}")
    if kind == "float" and arr.dtype.kind != "f":
        raise ValueError(f"state[{key!r}] must be floating point, got {arr.dtype}")
    return arr.astype(np.float64 if kind == "float" else np.bool_, copy=True)
