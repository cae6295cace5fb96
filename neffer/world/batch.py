"""B worlds in one pymunk space (paper §2.1, §3): :class:`WorldBatch` (stepping, contacts,
targets found, checkpointable state) and :class:`World`, a batch of one without the batch
dimension. See :mod:`neffer.world` for the motion model and the sensors.

A :class:`WorldBatch` keeps its B worlds side by side in one pymunk space, far enough apart never
to interact, so one solver step moves all robots; the sensors are computed by
:mod:`neffer.world.sensors` from the poses, batched.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pymunk
import pymunk.batch as pmb
import torch

from neffer.sensing import OBSTACLE_SENSORS
from neffer.world import _kernel
from neffer.world._raycast import WALL_THICKNESS, _Geometry, _wall_boxes
from neffer.world.config import WorldConfig
from neffer.world.layout import Layout, check_robot_pose, load_arena, parse_layout
from neffer.world.sensors import (
    _RAY_BACKOFF,
    Reading,
    StepResult,
    _classify,
    _fan_array,
    _obstacle_distances,
    _ray_fan,
    _reading,
    _step_result,
    _target_sensors,
)

__all__ = ["World", "WorldBatch"]

_WORLD_GAP = 200.0  # px of empty space between neighbouring worlds of a batch in the shared space
_ROBOT_TYPE, _OBSTACLE_TYPE = 1, 2
_CAT_OBSTACLE, _CAT_ROBOT, _CAT_PROBE = 0b001, 0b010, 0b100
_IMPULSE_EPS = 1e-9

_ATTR_MAX = 8  # up to this many worlds, body attributes beat pymunk's batch calls

_STATE_KEYS = ("poses", "enabled", "contact", "body")


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles to [-180, 180) degrees."""
    return (a + 180.0) % 360.0 - 180.0


def _to_layout(layout: Any, robot_side: float) -> Layout:
    if isinstance(layout, str):
        return load_arena(layout, robot_side=robot_side)
    return parse_layout(layout, robot_side=robot_side)



def _body_layout(flags: pmb.BodyFields) -> tuple[int, dict[pmb.BodyFields, int]]:
    """Float stride and per-field float offsets of pymunk's batch records."""
    try:
        lay = pmb.get_body_layout(flags)
        return lay.float_stride, {f: lay[f][0] for f in _BODY_FLOAT_FIELDS if f in flags}
    except AttributeError:  # pymunk before get_body_layout: the documented fixed packing order
        offsets, k = {}, 0
        for f, n in zip(_BODY_FLOAT_FIELDS, (1, 2, 2, 1), strict=True):
            if f in flags:
                offsets[f], k = k, k + n
        return k, offsets


_F = pmb.BodyFields
_BODY_FLOAT_FIELDS = (_F.ANGLE, _F.POSITION, _F.VELOCITY, _F.ANGULAR_VELOCITY)
_VEL = _F.VELOCITY | _F.ANGULAR_VELOCITY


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
        if isinstance(layouts, (str, Mapping, Layout)):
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
        self._geom = _Geometry(self.layouts)
        self._half = cfg.robot_side / 2.0
        self._probe_reach = (self._half + cfg.contact_margin) * math.sqrt(2.0) + 1.0
        # Tunnel-proof substeps: no point of the robot moves more than a quarter of the thinnest
        # thing it could hit (an obstacle, or the robot itself) within one substep.
        thinnest = min([cfg.robot_side] + [o.thickness for lay in self.layouts
                                           for o in lay.obstacles])
        self.substep_px = min(cfg.max_substep_px, thinnest / 4.0)
        self._build_space()
        # (R,) radians and (R, 2) px, robot frame; as complex numbers rotating them by the
        # heading is one multiplication
        self._ray_angle, self._ray_origin = _ray_fan(cfg)
        self._ray_origin_c = self._ray_origin[:, 0] + 1j * self._ray_origin[:, 1]
        self._ray_dir_c = np.exp(1j * self._ray_angle)
        self._fan = _fan_array(self._ray_angle, self._ray_origin)  # (R, 4) for the kernels
        self._rows_b = np.arange(self.batch_size)
        self._pos = np.zeros((self.batch_size, 2))
        self._angle = np.zeros(self.batch_size)
        self._enabled = self._geom.target_valid.copy()
        self._contact = np.zeros((self.batch_size, len(OBSTACLE_SENSORS)), dtype=bool)
        # broken contact sensors (a fault) never fire
        self._working = np.array([n not in cfg.broken_contacts for n in OBSTACLE_SENSORS])
        self.reset()

    # ---------------------------------------------------------------- construction

    def _build_space(self) -> None:
        """A new pymunk space with the static geometry and one robot body per world (at the
        origin, at rest), replacing any previous one: no contact or solver state survives."""
        cfg = self.config
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        obstacle_filter = pymunk.ShapeFilter(categories=_CAT_OBSTACLE)
        width = max(lay.size[0] for lay in self.layouts) + 2 * WALL_THICKNESS + _WORLD_GAP
        self._offsets = np.array([[i * width, 0.0] for i in range(self.batch_size)])
        for lay, (ox, oy) in zip(self.layouts, self._offsets, strict=True):
            shapes: list[pymunk.Shape] = [
                pymunk.Poly(space.static_body, [(x + ox, y + oy) for x, y in box])
                for box in _wall_boxes(*lay.size)]
            for o in lay.obstacles:
                if o.kind == "circle":
                    x, y, r = o.circle
                    shapes.append(pymunk.Circle(space.static_body, r, (x + ox, y + oy)))
                else:
                    shapes.append(pymunk.Poly(space.static_body,
                                              [(x + ox, y + oy) for x, y in o.vertices]))
            for s in shapes:
                s.collision_type = _OBSTACLE_TYPE
                s.filter = obstacle_filter
                s.friction = cfg.friction
                s.elasticity = 0.0
            space.add(*shapes)
        self._bodies: list[pymunk.Body] = []
        self._probes: list[pymunk.Poly] = []
        self._shape_index: dict[pymunk.Shape, int] = {}
        side = cfg.robot_side
        for i in range(self.batch_size):
            # infinite moment: contacts never change the heading, which stays what was commanded
            body = pymunk.Body(1.0, math.inf)
            shape = pymunk.Poly.create_box(body, (side, side))
            shape.collision_type = _ROBOT_TYPE
            shape.filter = pymunk.ShapeFilter(categories=_CAT_ROBOT, mask=_CAT_OBSTACLE)
            shape.friction = cfg.friction
            shape.elasticity = 0.0
            space.add(body, shape)
            # the contact probe: the body grown by contact_margin, queried, never simulated
            probe = pymunk.Poly.create_box(body, (side + 2 * cfg.contact_margin,) * 2)
            probe.filter = pymunk.ShapeFilter(categories=_CAT_PROBE, mask=_CAT_OBSTACLE)
            self._bodies.append(body)
            self._probes.append(probe)
            self._shape_index[shape] = i
        space.on_collision(_ROBOT_TYPE, _OBSTACLE_TYPE, post_solve=self._on_post_solve)
        self._space = space
        self._recording = False
        self._hits: list[tuple[int, float, float, float]] = []
        self._use_attrs = self.batch_size <= _ATTR_MAX
        # rows of the robots in pymunk's native body order, for the batch get/set calls
        buf = pmb.Buffer()
        pmb.get_space_bodies(space, _F.BODY_ID, buf)
        ids = list(np.frombuffer(buf.int_buf(), dtype=np.uintp))
        self._rows = np.array([ids.index(b.id) for b in self._bodies])
        n_rec = len(ids)
        stride, off = _body_layout(_VEL)
        self._vel_rec, self._vel_off = np.zeros((n_rec, stride)), (off[_F.VELOCITY],
                                                                   off[_F.ANGULAR_VELOCITY])
        stride, off = _body_layout(_F.ANGLE)
        self._ang_rec, self._ang_off = np.zeros((n_rec, stride)), off[_F.ANGLE]
        self._pos_stride, off = _body_layout(_F.POSITION)
        self._pos_off = off[_F.POSITION]

    def _on_post_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        # Only pushes during the move phase (and the turn, with turn_contacts) are collisions.
        if not self._recording:
            return
        imp = arbiter.total_impulse
        if imp.x * imp.x + imp.y * imp.y <= _IMPULSE_EPS:
            return
        robot = arbiter.shapes[0]
        pos = robot.body.position
        pts = arbiter.contact_point_set.points
        px = sum(p.point_a.x + p.point_b.x for p in pts) / (2 * len(pts))
        py = sum(p.point_a.y + p.point_b.y for p in pts) / (2 * len(pts))
        # the heading at the push: a turn's contacts are placed on the body as it was then
        self._hits.append((self._shape_index[robot], px - pos.x, py - pos.y, robot.body.angle))

    # ---------------------------------------------------------------- pymunk state

    def _drive(self, v: np.ndarray | None, w: np.ndarray | None) -> None:
        """Set every robot's velocity (B, 2) and angular velocity (B,); None means zero."""
        self._apply_velocities(self._velocities(v, w), v, w)

    def _velocities(self, v: np.ndarray | None, w: np.ndarray | None) -> pmb.Buffer | None:
        """The pymunk batch buffer that sets these velocities (None where bodies are set by
        attribute), built once for the substeps that all set the same ones."""
        if self._use_attrs:
            return None
        rec = self._vel_rec
        ov, ow = self._vel_off
        rec[self._rows, ov:ov + 2] = 0.0 if v is None else v
        rec[self._rows, ow] = 0.0 if w is None else w
        buf = pmb.Buffer()
        buf.set_float_buf(rec.tobytes())
        return buf

    def _apply_velocities(self, buf: pmb.Buffer | None, v: np.ndarray | None,
                          w: np.ndarray | None) -> None:
        """Set the velocities of :meth:`_velocities` (its buffer, or ``v``, ``w`` by
        attribute)."""
        if buf is not None:
            pmb.set_space_bodies(self._space, _VEL, buf)
            return
        for i, body in enumerate(self._bodies):
            body.velocity = (0.0, 0.0) if v is None else (float(v[i, 0]), float(v[i, 1]))
            body.angular_velocity = 0.0 if w is None else float(w[i])

    def _set_angles(self, angle: np.ndarray) -> None:
        if self._use_attrs:
            for i, body in enumerate(self._bodies):
                body.angle = float(angle[i])
            return
        self._ang_rec[self._rows, self._ang_off] = angle
        buf = pmb.Buffer()
        buf.set_float_buf(self._ang_rec.tobytes())
        pmb.set_space_bodies(self._space, _F.ANGLE, buf)

    def _read_positions(self) -> np.ndarray:
        """Robot centres (B, 2) in each world's own coordinates."""
        if self._use_attrs:
            pos = np.array([tuple(b.position) for b in self._bodies])
        else:
            buf = pmb.Buffer()
            pmb.get_space_bodies(self._space, _F.POSITION, buf)
            rec = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self._pos_stride)
            pos = rec[self._rows, self._pos_off:self._pos_off + 2]
        return pos - self._offsets

    # ---------------------------------------------------------------- public API

    @property
    def poses(self) -> torch.Tensor:
        """Robot poses (B, 3) as (x, y, heading_deg), float64; heading in [-180, 180)."""
        return torch.from_numpy(self._pose_np())

    def _pose_np(self) -> np.ndarray:
        return np.concatenate([self._pos, _wrap_deg(np.degrees(self._angle))[:, None]], axis=1)

    @property
    def enabled(self) -> torch.Tensor:
        """(B, T) bool: which targets the target sensors can see (padding columns False)."""
        return torch.from_numpy(self._enabled.copy())

    def reset(self) -> None:
        """All robots back to their layouts' start poses; all targets enabled."""
        self._enabled = self._geom.target_valid.copy()
        starts = np.array([lay.start for lay in self.layouts], dtype=np.float64)
        self.place_robot(starts[:, 0], starts[:, 1], starts[:, 2])

    def place_robot(self, x: Any, y: Any, heading_deg: Any, *, index: int | None = None) -> None:
        """Put robots at poses: scalars or (B,) arrays for all worlds, or scalars for world
        ``index``; the robots are at rest and the contact sensors show what touches them.

        Raises ``ValueError`` naming the argument if x, y or heading_deg is not a finite number
        (or (B,) array of them), and :class:`~neffer.world.LayoutError` if a robot would be
        outside the arena or overlap an obstacle (touching is allowed and shows as a contact).
        """
        if index is not None and not 0 <= index < self.batch_size:
            raise IndexError(f"index {index} out of range for a batch of {self.batch_size}")
        worlds = np.arange(self.batch_size) if index is None else np.array([index])
        xs, ys, hs = (_pose_arg(name, v, worlds.shape, index is None)
                      for name, v in (("x", x), ("y", y), ("heading_deg", heading_deg)))
        for k, i in enumerate(worlds):
            check_robot_pose(self.layouts[i], float(xs[k]), float(ys[k]), float(hs[k]),
                             self.config.robot_side, what=f"place_robot (world {i})")
        self._set_poses(worlds, xs, ys, hs)
        self._contact[worlds] = self._resting_contacts(worlds) & self._working

    def _set_poses(self, worlds: np.ndarray, xs: np.ndarray, ys: np.ndarray, hs: np.ndarray
                   ) -> None:
        """Move the robots of ``worlds`` to (xs, ys, hs degrees), at rest; no checks."""
        for k, i in enumerate(worlds):
            body = self._bodies[i]
            body.position = (xs[k] + self._offsets[i, 0], ys[k] + self._offsets[i, 1])
            body.angle = math.radians(float(_wrap_deg(hs[k])))
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            self._space.reindex_shapes_for_body(body)
            self._pos[i] = (xs[k], ys[k])
            self._angle[i] = body.angle

    # ---------------------------------------------------------------- checkpoints

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Everything that changes while stepping, as plain tensors (copies):

        ``poses`` (B, 3) float64, each robot's (x, y, heading_deg) as :attr:`poses`;
        ``enabled`` (B, T) bool, the target mask as :attr:`enabled`; ``contact`` (B, 7) bool,
        the contact sensors of the last action (or placement); ``body`` (B, 3) float64, the
        pymunk bodies' (x, y, angle_rad) in the shared space, restored exactly.

        Restore it with :meth:`load_state_dict` into a batch built from the same layouts and
        config; a run that checkpoints with ``s = w.state_dict(); w.load_state_dict(s)`` and one
        resumed with ``w = WorldBatch(...); w.load_state_dict(s)`` then step bit-identically.
        """
        body = np.array([(*b.position, b.angle) for b in self._bodies], dtype=np.float64)
        return {"poses": torch.from_numpy(self._pose_np()),
                "enabled": torch.from_numpy(self._enabled.copy()),
                "contact": torch.from_numpy(self._contact.copy()),
                "body": torch.from_numpy(body)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict`: rebuild the pymunk space from scratch (no cached
        contacts or warm-start impulses survive), put the robots at the saved poses at rest,
        and restore the target mask and the contact sensors exactly as saved (not recomputed).

        Raises ``ValueError`` if a key is missing or unknown, or a value has the wrong shape or
        dtype, non-finite poses, or enables a padding target column. Poses are not checked
        against the layout (a saved pose may rest ~0.1 px inside an obstacle, as the solver
        allows).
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
        contact = _state_value(state, "contact", (n_b, len(OBSTACLE_SENSORS)), "bool",
                               "contact sensors per world")
        if not np.isfinite(poses).all():
            raise ValueError("state['poses'] must be finite")
        if (enabled & ~self._geom.target_valid).any():
            raise ValueError("state['enabled'] enables a padding column (a target index beyond "
                             "the world's layout)")
        self._build_space()
        body = _state_value(state, "body", (n_b, 3), "float",
                            "pymunk body (x, y, angle_rad) per world, in the shared space")
        self._set_poses(np.arange(n_b), poses[:, 0], poses[:, 1], poses[:, 2])
        # the bodies exactly as they were: the pose in degrees and each world's own frame
        # round to other last bits, and a resumed run must step exactly as the original
        for i, b in enumerate(self._bodies):
            b.position = (float(body[i, 0]), float(body[i, 1]))
            b.angle = float(body[i, 2])
            self._space.reindex_shapes_for_body(b)
        self._angle = body[:, 2].copy()
        self._pos = self._read_positions()
        self._enabled = enabled
        self._contact = contact

    def _sense_np(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(contact (B, 7) bool, proximity (B,) bool, floats (B, 9), collided (B,) bool): the
        float block holds distance (7), target distance and target orientation; collided is
        the aversive US, any contact sensor."""
        cfg, g = self.config, self._geom
        out = np.empty((self.batch_size, 9))
        flags = np.empty((2, self.batch_size), np.bool_)
        # one compiled call: obstacle distances (ray cast), target sensors and the USs of all
        # worlds
        _kernel.sense_all(self._pos, self._angle, self._fan, g.edges, g.circles, g.spans,
                          g.target_xy, self._enabled, _RAY_BACKOFF, float(cfg.obstacle_range),
                          float(cfg.target_range), out, self._contact,
                          float(cfg.proximity_range), flags)
        return self._contact.copy(), flags[0], out, flags[1]

    def _sense_np_numpy(self) -> np.ndarray:
        """The float block (B, 9) of :meth:`_sense_np` by the numpy reference implementations
        (``_obstacle_distances``, ``_target_sensors``): for tests."""
        cfg = self.config
        rot = np.exp(1j * self._angle)[:, None]  # (B, 1)
        centre = (self._pos[:, 0] + 1j * self._pos[:, 1])[:, None]
        out = np.empty((self.batch_size, 9))
        _obstacle_distances(self._geom, rot, centre, self._ray_origin_c, self._ray_dir_c,
                            cfg.obstacle_range, out[:, :7])
        out[:, 7], out[:, 8] = _target_sensors(self._geom.targets, self._enabled, rot, centre,
                                               cfg.target_range, self._rows_b)
        return out

    def distance_compiled(self) -> torch.Tensor:
        """The obstacle distance sensors (B, 7) alone, as :meth:`sense` computes them (the
        compiled ray cast of ``neffer.world._kernel``)."""
        g = self._geom
        out = np.empty((self.batch_size, len(OBSTACLE_SENSORS)))
        _kernel.obstacle_sensors(self._pos, self._angle, self._fan, g.edges, g.circles, g.spans,
                                 _RAY_BACKOFF, float(self.config.obstacle_range), out)
        return torch.from_numpy(out).to(torch.get_default_dtype())

    def distance_numpy(self) -> torch.Tensor:
        """Obstacle distance sensors (B, 7) by the vectorised numpy ray cast (one matmul over
        all edges and circles, ``_Geometry.cast``): the reference of the compiled kernel that
        :meth:`sense` uses, to rounding; for tests and the benchmark."""
        rot = np.exp(1j * self._angle)[:, None]
        centre = (self._pos[:, 0] + 1j * self._pos[:, 1])[:, None]
        out = _obstacle_distances(self._geom, rot, centre, self._ray_origin_c, self._ray_dir_c,
                                  self.config.obstacle_range, np.empty((self.batch_size, 7)))
        return torch.from_numpy(out).to(torch.get_default_dtype())

    def sense(self) -> Reading:
        """All sensors of all worlds (batched :class:`Reading`, leading dim B); ``cs`` is
        eq. (1) of the distances by :func:`neffer.sensing.cs_vector`."""
        return self._sense_arrays()[0]

    def _sense_arrays(self) -> tuple[Reading, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`sense` and, as :meth:`_sense_np` gives them, the numpy arrays its tensors
        are made of (the loop's entry point): (reading, contact, proximity, floats in the
        reading's float dtype, collided)."""
        contact, proximity, floats, collided = self._sense_np()
        reading, floats = _reading(contact, proximity, floats, self.config.scaling)
        return reading, contact, proximity, floats, collided

    def step(self, u: Any) -> StepResult:
        """Apply one action per world, ``u`` (B, 2) = (turn_deg, forward_px), through pymunk.

        Turns first, then moves; see :mod:`neffer.world`. Returns the batched
        :class:`StepResult` (contacts, target found, new poses). Raises ``ValueError`` if ``u``
        is not numeric, not of shape (B, 2), or not finite.
        """
        return self._step_arrays(u)[0]

    def _step_arrays(self, u: Any) -> tuple[StepResult, np.ndarray]:
        """:meth:`step`, and the result's ``found`` as the numpy bool array (B,) its tensor is
        a view of (the loop's entry point)."""
        return _step_result(*self._step_np(_as_actions(u, (self.batch_size, 2))))

    def _step_np(self, u: np.ndarray) -> tuple[np.ndarray, ...]:
        cfg = self.config
        # np.minimum / np.maximum: np.clip's Python wrapper costs more than the work here
        turn = np.minimum(np.maximum(u[:, 0], -cfg.max_turn), cfg.max_turn)
        fwd = np.minimum(np.maximum(u[:, 1], -cfg.max_back), cfg.max_forward)
        p0 = self._pos.copy()
        turn_rad = np.radians(turn)
        n_turn = math.ceil(float(np.abs(turn_rad).max()) * self._half * math.sqrt(2.0)
                           / self.substep_px)
        n_move = math.ceil(float(np.abs(fwd).max()) / self.substep_px)
        step = self._space.step
        self._hits.clear()
        self._recording = cfg.turn_contacts
        if n_turn:
            w = turn_rad / n_turn
            turning = self._velocities(None, w)
            for _ in range(n_turn):
                # reset each substep: a push off an obstacle during a turn must not persist
                self._apply_velocities(turning, None, w)
                step(1.0)
        # the heading is exactly the commanded one (infinite moment); keep it in [-pi, pi)
        self._angle = (self._angle + turn_rad + math.pi) % (2 * math.pi) - math.pi
        self._set_angles(self._angle)
        self._recording = True
        try:
            if n_move:
                v = (fwd / n_move)[:, None] * np.stack([np.cos(self._angle),
                                                        np.sin(self._angle)], axis=1)
                self._drive(v, None)  # set once: the solver only removes blocked components
                for _ in range(n_move):
                    step(1.0)
            self._drive(None, None)
            for _ in range(cfg.settle_substeps):
                step(1.0)
        finally:
            self._recording = False
        self._pos = self._read_positions()
        contact = self._resting_contacts(np.arange(self.batch_size))
        for i, dx, dy, heading in self._hits:
            contact[i] |= _classify(dx, dy, heading)
        self._hits.clear()
        contact &= self._working
        self._contact = contact
        found = self._find_targets(p0, self._pos)
        return np.stack([turn, fwd], axis=1), contact, found, self._pose_np()

    def _resting_contacts(self, worlds: np.ndarray) -> np.ndarray:
        """(len(worlds), 7) bool: obstacles within ``contact_margin`` of each robot's body, by a
        pymunk shape query with the grown probe, for the robots with an obstacle within the
        probe's circumradius (plus a pixel) of their centre (``_kernel.near_obstacles``): the
        others' queries would find nothing, and 64 of them cost ~130 us."""
        out = np.zeros((len(worlds), len(OBSTACLE_SENSORS)), dtype=bool)
        g = self._geom
        near = np.empty(len(worlds), dtype=bool)
        _kernel.near_obstacles(self._pos[worlds], g.edges, g.circles, g.spans[worlds],
                               self._probe_reach, near)
        for k in np.flatnonzero(near):
            i = worlds[k]
            infos = self._space.shape_query(self._probes[i])
            if not infos:
                continue
            bx, by = self._bodies[i].position
            for info in infos:
                pts = info.contact_point_set.points
                if pts:
                    px = sum(p.point_a.x + p.point_b.x for p in pts) / (2 * len(pts))
                    py = sum(p.point_a.y + p.point_b.y for p in pts) / (2 * len(pts))
                    out[k] |= _classify(px - bx, py - by, self._angle[i])
        return out

    def _find_targets(self, p0: np.ndarray, p2: np.ndarray) -> np.ndarray:
        """Target found this action per world (B,) int64, -1 if none: the nearest enabled target
        within ``found_radius`` of the centre's path (the segment from the position before to
        the one after the action), given the centres before ``p0`` and after ``p2``, (B, 2).
        Updates the enabled mask (found target off, the one found before it back on, §3)."""
        a = (p0[:, 0] + 1j * p0[:, 1])[:, None]
        ab = (p2[:, 0] + 1j * p2[:, 1])[:, None] - a
        ap = self._geom.targets - a  # (B, T)
        # Most actions end far from every target: the path cannot come within found_radius of a
        # target farther from its start than found_radius plus its length.
        reach = self.config.found_radius + np.abs(ab)
        if not (self._enabled & (np.abs(ap) <= reach)).any():
            return np.full(self.batch_size, -1, dtype=np.int64)
        s = np.minimum(np.maximum((ap * ab.conj()).real / np.maximum(np.abs(ab) ** 2, 1e-12),
                                  0.0), 1.0)
        d = np.where(self._enabled, np.abs(ap - s * ab), np.inf)
        k = d.argmin(axis=1)
        found = d[np.arange(self.batch_size), k] <= self.config.found_radius
        for i in np.flatnonzero(found):
            self._enabled[i] = self._geom.target_valid[i]
            self._enabled[i, k[i]] = False
        return np.where(found, k, -1).astype(np.int64)

    def distance_pymunk(self) -> torch.Tensor:
        """Reference obstacle distance sensors (B, 7) with one pymunk ``segment_query_first``
        per ray: same geometry as :meth:`sense`, slower; for tests and the benchmark."""
        cfg = self.config
        flt = pymunk.ShapeFilter(mask=_CAT_OBSTACLE)
        n_r = len(self._ray_angle)
        out = np.full((self.batch_size, n_r), np.inf)
        lx, ly = self._ray_origin[:, 0], self._ray_origin[:, 1]
        reach = cfg.obstacle_range + _RAY_BACKOFF
        for i in range(self.batch_size):
            (cx, cy), th, (ox, oy) = self._pos[i], self._angle[i], self._offsets[i]
            c, s = math.cos(th), math.sin(th)
            for j in range(n_r):
                sx, sy = cx + c * lx[j] - s * ly[j] + ox, cy + s * lx[j] + c * ly[j] + oy
                a = th + self._ray_angle[j]
                end = (sx + reach * math.cos(a), sy + reach * math.sin(a))
                hit = self._space.segment_query_first((sx, sy), end, 0.0, flt)
                if hit is not None:
                    out[i, j] = max(hit.alpha * reach - _RAY_BACKOFF, 0.0)
        out = out.reshape(self.batch_size, len(OBSTACLE_SENSORS), -1).min(axis=2)
        out[out > cfg.obstacle_range] = np.inf
        return torch.from_numpy(out).to(torch.get_default_dtype())


def _short(value: Any, n: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _as_actions(u: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``u`` as a float64 array of ``shape`` ((B, 2) or (2,)) of (turn_deg, forward_px);
    ``ValueError`` if it is not numeric (ints or floats), of another shape, or not finite."""
    try:
        arr = np.asarray(u.detach().cpu() if isinstance(u, torch.Tensor) else u)
    except (TypeError, ValueError):  # e.g. ragged nested lists
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise ValueError(f"u must be numeric (turn_deg, forward_px) of shape {shape}, "
                         f"got {_short(u)}")
    if arr.shape != shape:
        raise ValueError(f"u must have shape {shape} (turn_deg, forward), got {arr.shape}")
    arr = arr.astype(np.float64)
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




class World:
    """One world: the arena of ``layout`` with one robot (a :class:`WorldBatch` of size 1).

    ``World(layout, **config)``: ``layout`` is a dict / DictConfig / Layout or an arena name
    from ``neffer/conf/arena``; ``config`` holds :class:`WorldConfig` fields. Readings and
    results are the batched ones without the batch dimension; :meth:`state_dict` is the
    batch's (leading dimension 1).
    """

    def __init__(self, layout: Any, *, config: WorldConfig | None = None, **kwargs: Any) -> None:
        self._batch = WorldBatch([layout], config=config, **kwargs)

    @property
    def config(self) -> WorldConfig:
        """The :class:`WorldConfig` in use."""
        return self._batch.config

    @property
    def layout(self) -> Layout:
        """The validated layout."""
        return self._batch.layouts[0]

    @property
    def batch(self) -> WorldBatch:
        """The underlying batch of one (for code written against :class:`WorldBatch`)."""
        return self._batch

    @property
    def pose(self) -> tuple[float, float, float]:
        """The robot's (x, y, heading_deg), heading in [-180, 180)."""
        x, y, h = self._batch._pose_np()[0]
        return float(x), float(y), float(h)

    @property
    def enabled(self) -> torch.Tensor:
        """(T,) bool: which targets the target sensors can see."""
        return self._batch.enabled[0, : len(self.layout.targets)]

    @property
    def substep_px(self) -> float:
        """The largest move of any point of the robot within one physics substep, in px."""
        return self._batch.substep_px

    def reset(self) -> None:
        """Robot back to the layout's start pose; all targets enabled."""
        self._batch.reset()

    def place_robot(self, x: float, y: float, heading_deg: float) -> None:
        """Put the robot at (x, y) with the heading; raises ``ValueError`` naming the argument
        if one is not a finite number, ``LayoutError`` if the robot would overlap an obstacle
        or leave the arena."""
        self._batch.place_robot(x, y, heading_deg, index=0)

    def sense(self) -> Reading:
        """All sensors (:class:`Reading` with shapes (7,), (7,), (), (), (), (9,))."""
        contact, proximity, floats, _ = self._batch._sense_np()
        return _reading(contact[0], proximity[0], floats[0], self.config.scaling)[0]

    def step(self, u: Any) -> StepResult:
        """Apply one action ``u = (turn_deg, forward_px)``, shape (2,); returns the
        :class:`StepResult`. Raises ``ValueError`` if ``u`` is not numeric, of shape (2,) and
        finite."""
        arr = _as_actions(u, (2,))
        return _step_result(*(a[0] for a in self._batch._step_np(arr[None])))[0]

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The batch's :meth:`WorldBatch.state_dict`: ``poses`` (1, 3) float64, ``enabled``
        (1, T) bool, ``contact`` (1, 7) bool."""
        return self._batch.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` (see :meth:`WorldBatch.load_state_dict`)."""
        self._batch.load_state_dict(state)

    def distance_pymunk(self) -> torch.Tensor:
        """Reference obstacle distances (7,) by per-ray pymunk queries (see WorldBatch)."""
        return self._batch.distance_pymunk()[0]
