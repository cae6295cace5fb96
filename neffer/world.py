"""The world block (paper §2.1, §3, Fig. 2a, Fig. 3): a pymunk arena, the square robot, its sensors
and the targets.

One *iteration* applies one action ``u = (turn_deg, forward)``: the robot first turns in place by
``turn_deg`` (clipped to ``±max_turn``), then drives ``forward`` pixels along its new heading
(clipped to ``[-max_back, max_forward]``). Both phases run through the pymunk solver in substeps
small enough that no point of the robot moves more than ``max_substep_px`` per substep (and never
more than a quarter of the thinnest obstacle), so it cannot tunnel; obstacles block it and, with
the default ``friction = 0``, it slides along them.

Coordinates are pixels with y up; headings are degrees counter-clockwise from +x. In the robot's
own frame x points forward and y to its left.

Sensors (all at the places of Fig. 2a, order :data:`OBSTACLE_SENSORS`):

* **contact** (7 binary, US): from real pymunk contacts. A sensor fires when, during the move
  phase of the last action, the solver had to push the robot back at that place (a collision),
  or when an obstacle is within ``contact_margin`` of that place at the end of the action
  (resting contact, found with a pymunk shape query). The place of a contact is the direction of
  its contact points from the robot's centre, in eight 45-degree sectors: F (front side centre),
  FL, FR (front corners), L, R (side centres), BL, BR (back corners); a contact in the back
  sector (the centre of the back side) fires both BL and BR. A turn in place that brushes an
  obstacle is not a collision; what still touches after the action is.
* **obstacle distance** (7, CS): each sensor looks outward from its place on the body (F 0, FL
  +45, FR -45, L +90, R -90, BL +135, BR -135 degrees from the heading) through a cone of
  half-angle ``cone_half_angle`` covered by ``rays_per_cone`` rays; it reads the nearest hit in
  pixels from its place (a touching obstacle reads 0), or ``inf`` ("none") beyond
  ``obstacle_range``. Walls are obstacles; targets are not.
* **target proximity** (binary, US): an enabled target within ``proximity_range`` of the centre.
* **target distance / orientation** (CS): distance (pixels) from the centre to the nearest enabled
  target within ``target_range``, and the signed angle (degrees, in (-180, 180], positive = target
  to the robot's left) from the heading to the robot-target direction; ``inf`` if none. Target
  sensors see through obstacles (the paper's Fig. 3 regions are plain discs around the targets).

A target is **found** when the robot's centre passes within ``found_radius`` of it during an
action. The found target is disabled (invisible to the target sensors) until another target is
found, which re-enables it (§3).

Obstacle rays are cast in vectorised numpy against the static convex geometry (walls, boxes,
polygons, circles), batched over worlds; :meth:`WorldBatch.distance_pymunk` is the per-ray pymunk
``segment_query_first`` reference it is tested and benchmarked against. Motion and contacts come
from pymunk. A :class:`WorldBatch` keeps B worlds side by side in one pymunk space (far enough
apart never to interact) so one solver step moves all robots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import pymunk
import pymunk.batch as pmb
import torch

from neffer._layout import (
    Layout,
    LayoutError,
    check_robot_pose,
    load_arena,
    parse_layout,
)
from neffer.sensing import OBSTACLE_SENSORS, Scaling

__all__ = [
    "OBSTACLE_SENSORS",
    "SENSOR_PLACES",
    "LayoutError",
    "Reading",
    "StepResult",
    "World",
    "WorldBatch",
    "WorldConfig",
]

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

WALL_THICKNESS = 50.0
"""Border walls are boxes this thick (pixels) just outside the arena."""

_WORLD_GAP = 200.0  # px of empty space between neighbouring worlds of a batch in the shared space
_ROBOT_TYPE, _OBSTACLE_TYPE = 1, 2
_CAT_OBSTACLE, _CAT_ROBOT, _CAT_PROBE = 0b001, 0b010, 0b100
_IMPULSE_EPS = 1e-9

# The eight 45-degree contact sectors, counter-clockwise from the front, and the sensors each
# one fires (the back sector, which has no sensor of its own, fires both back corners).
_SECTOR_SENSORS = np.zeros((8, len(OBSTACLE_SENSORS)), dtype=bool)
for _k, _names in enumerate([("F",), ("FL",), ("L",), ("BL",), ("BL", "BR"), ("BR",), ("R",),
                             ("FR",)]):
    for _n in _names:
        _SECTOR_SENSORS[_k, OBSTACLE_SENSORS.index(_n)] = True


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
    """Physical and sensor parameters of the world (defaults: ``conf/world/default.yaml``).

    Lengths in pixels, angles in degrees. See the module docstring for what each sensor does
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
    scaling: Scaling = field(default_factory=Scaling)
    """The gammas of eq. (1) per sensor kind (a mapping is converted)."""

    def __post_init__(self) -> None:
        if isinstance(self.scaling, Mapping):
            object.__setattr__(self, "scaling", Scaling(**dict(self.scaling)))
        elif not isinstance(self.scaling, Scaling):
            raise ValueError(f"WorldConfig.scaling must be a neffer.sensing.Scaling or a mapping "
                             f"with keys obstacle, target, orientation; got {self.scaling!r}")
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


@dataclass(frozen=True)
class Reading:
    """What the robot senses (paper §2.1); single (shapes as shown) or batched (leading B).

    ``contact`` (7,) bool, ``distance`` (7,) pixels, ``target_proximity`` () bool,
    ``target_distance`` () pixels, ``target_orientation`` () degrees ("none" is ``inf`` for
    the three distances and the orientation), and ``cs`` (9,), the CS vector of eq. (1) in the
    order of ``neffer.sensing.CS_NAMES``. Float tensors use torch's default dtype.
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
    ``contact`` (7,) bool, the contact sensors after the action (see the module docstring);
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


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles to [-180, 180) degrees."""
    return (a + 180.0) % 360.0 - 180.0


def _to_layout(layout: Any, robot_side: float) -> Layout:
    if isinstance(layout, str):
        return load_arena(layout, robot_side=robot_side)
    return parse_layout(layout, robot_side=robot_side)


_RAY_BACKOFF = 1.0  # px; rays start this far inside the body, so a slightly overlapping obstacle
# (the solver allows ~0.1 px) is still hit from outside and reads ~0 rather than its far side
_ATTR_MAX = 8  # up to this many worlds, body attributes beat pymunk's batch calls


class _Geometry:
    """Static geometry of B layouts, arranged for vectorised ray casting with one matmul.

    Every polygon edge (walls, boxes, polygons) is a segment ``a + u e``, ``u`` in [0, 1]; every
    circle ``(c, r)``. For a ray ``o + t d`` the quantities that decide a hit are linear in the
    ray features ``f = (dx, dy, ox, oy, 1, o.d, o x d, |o|^2)``:

    * edge: ``den = d x e``, ``t den = (a - o) x e``, ``u den = (a - o) x d``;
    * circle: ``b = (o - c).d`` and ``q = |o - c|^2 - r^2``, hit at ``t = -b - sqrt(b^2 - q)``.

    ``coef`` (B, 8, 3E + 2C) holds their coefficients, so ``f @ coef`` gives them all for all
    rays at once. Worlds with fewer edges / circles are padded by repeating a real one (a repeat
    changes no hit) or, for a world without circles, by a circle far out of range.
    Targets (B, T) are complex positions with ``target_valid`` (B, T).
    """

    def __init__(self, layouts: Sequence[Layout]) -> None:
        edges, circles = [], []
        for lay in layouts:
            polys = [np.array(p, float) for p in _wall_boxes(*lay.size)]
            polys += [o.vertices for o in lay.obstacles if o.kind != "circle"]
            a = np.concatenate(polys)
            b = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
            edges.append((a, b - a))
            circles.append([o.circle for o in lay.obstacles if o.kind == "circle"])
        n_b = len(layouts)
        n_e = max(len(a) for a, _ in edges)
        n_c = max(len(c) for c in circles)
        self.n_edges, self.n_circles = n_e, n_c
        coef = np.zeros((n_b, 8, 3 * n_e + 2 * n_c))
        for i, ((a, e), clist) in enumerate(zip(edges, circles, strict=True)):
            idx = np.arange(n_e) % len(a)
            (ax, ay), (ex, ey) = a[idx].T, e[idx].T
            den, tn, un = slice(0, n_e), slice(n_e, 2 * n_e), slice(2 * n_e, 3 * n_e)
            coef[i, 0, den], coef[i, 1, den] = ey, -ex  # d x e
            coef[i, 2, tn], coef[i, 3, tn], coef[i, 4, tn] = -ey, ex, ax * ey - ay * ex
            coef[i, 0, un], coef[i, 1, un], coef[i, 6, un] = -ay, ax, -1.0  # a x d - o x d
            if n_c:
                circ = np.array([clist[j % len(clist)] for j in range(n_c)] if clist
                                else [(-1e6, -1e6, 1.0)] * n_c)
                cx, cy, r = circ.T
                bq, qq = slice(3 * n_e, 3 * n_e + n_c), slice(3 * n_e + n_c, None)
                coef[i, 0, bq], coef[i, 1, bq], coef[i, 5, bq] = -cx, -cy, 1.0
                coef[i, 2, qq], coef[i, 3, qq] = -2 * cx, -2 * cy
                coef[i, 4, qq], coef[i, 7, qq] = cx * cx + cy * cy - r * r, 1.0
        self.coef = coef
        n_t = max(1, max(len(lay.targets) for lay in layouts))
        self.targets = np.zeros((n_b, n_t), dtype=np.complex128)
        self.target_valid = np.zeros((n_b, n_t), dtype=bool)
        for i, lay in enumerate(layouts):
            t = lay.target_array
            self.targets[i, : len(t)] = t[:, 0] + 1j * t[:, 1]
            self.target_valid[i, : len(t)] = True

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance (B, R) along unit rays from ``origins`` to the first obstacle or wall
        boundary crossed (``inf`` if none); origins and directions are complex (B, R)."""
        n_b, n_r = origins.shape
        f = np.empty((n_b, n_r, 8))
        f[..., 0:2] = dirs.view(np.float64).reshape(n_b, n_r, 2)
        f[..., 2:4] = origins.view(np.float64).reshape(n_b, n_r, 2)
        f[..., 4] = 1.0
        f[..., 5:7] = (origins.conj() * dirs).view(np.float64).reshape(n_b, n_r, 2)
        f[..., 7] = origins.real ** 2 + origins.imag ** 2
        y = f @ self.coef  # (B, R, 3E + 2C)
        n_e, n_c = self.n_edges, self.n_circles
        with np.errstate(divide="ignore", invalid="ignore"):
            tu = y[..., n_e:3 * n_e].reshape(n_b, n_r, 2, n_e) / y[..., None, :n_e]
            t, u = tu[..., 0, :], tu[..., 1, :]
            # NaN / inf from parallel edges fail both tests
            dist = np.where((t >= 0) & (np.abs(u - 0.5) <= 0.5), t, np.inf).min(axis=2)
            if n_c:
                bq, qq = y[..., 3 * n_e:3 * n_e + n_c], y[..., 3 * n_e + n_c:]
                t_c = -bq - np.sqrt(bq * bq - qq)  # NaN (a miss) where the discriminant is < 0
                dist = np.minimum(dist, np.where(t_c >= 0, t_c, np.inf).min(axis=2))
        return dist


def _wall_boxes(w: float, h: float) -> list[list[tuple[float, float]]]:
    """CCW corners of the four border walls (boxes ``WALL_THICKNESS`` thick outside the arena)."""
    t = WALL_THICKNESS
    boxes = [(-t, -t, t, h + 2 * t), (w, -t, t, h + 2 * t), (0, -t, w, t), (0, h, w, t)]
    return [[(x, y), (x + bw, y), (x + bw, y + bh), (x, y + bh)] for x, y, bw, bh in boxes]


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
    """B independent worlds stepped and sensed with one call (all tensors have leading B).

    ``WorldBatch(layouts, **config)`` with ``layouts`` a sequence of B layouts (dicts,
    DictConfigs, :class:`~neffer._layout.Layout` or arena names), or one layout and
    ``batch_size=B``. ``config`` holds :class:`WorldConfig` fields (or pass ``config=``).
    Every robot starts at its layout's ``start`` with all targets enabled.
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
        # Tunnel-proof substeps: no point of the robot moves more than a quarter of the thinnest
        # thing it could hit (an obstacle, or the robot itself) within one substep.
        thinnest = min([cfg.robot_side] + [o.thickness for lay in self.layouts
                                           for o in lay.obstacles])
        self.substep_px = min(cfg.max_substep_px, thinnest / 4.0)
        self._build_space()
        n = cfg.rays_per_cone
        spread = np.linspace(-cfg.cone_half_angle, cfg.cone_half_angle, n) if n > 1 else [0.0]
        places = np.array([SENSOR_PLACES[s] for s in OBSTACLE_SENSORS])
        self._ray_angle = np.radians(np.repeat(places[:, 2], n) + np.tile(spread, len(places)))
        origin = np.repeat(places[:, :2] * self._half, n, axis=0)  # (R, 2), robot frame
        origin -= _RAY_BACKOFF * np.stack([np.cos(self._ray_angle), np.sin(self._ray_angle)], 1)
        self._ray_origin = origin
        # robot-frame ray origins and directions as complex numbers: rotating by the heading
        # is then one multiplication
        self._ray_origin_c = origin[:, 0] + 1j * origin[:, 1]
        self._ray_dir_c = np.exp(1j * self._ray_angle)
        self._gammas = np.array([cfg.scaling.obstacle] * len(OBSTACLE_SENSORS)
                                + [cfg.scaling.target, cfg.scaling.orientation])
        self._rows_b = np.arange(self.batch_size)
        self._pos = np.zeros((self.batch_size, 2))
        self._angle = np.zeros(self.batch_size)
        self._enabled = self._geom.target_valid.copy()
        self._contact = np.zeros((self.batch_size, len(OBSTACLE_SENSORS)), dtype=bool)
        self.reset()

    # ---------------------------------------------------------------- construction

    def _build_space(self) -> None:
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
        self._hits: list[tuple[int, float, float]] = []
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
        # Only pushes during the move phase are collisions (see the module docstring).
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
        self._hits.append((self._shape_index[robot], px - pos.x, py - pos.y))

    # ---------------------------------------------------------------- pymunk state

    def _drive(self, v: np.ndarray | None, w: np.ndarray | None) -> None:
        """Set every robot's velocity (B, 2) and angular velocity (B,); None means zero."""
        if self._use_attrs:
            for i, body in enumerate(self._bodies):
                body.velocity = (0.0, 0.0) if v is None else (float(v[i, 0]), float(v[i, 1]))
                body.angular_velocity = 0.0 if w is None else float(w[i])
            return
        rec = self._vel_rec
        ov, ow = self._vel_off
        rec[self._rows, ov:ov + 2] = 0.0 if v is None else v
        rec[self._rows, ow] = 0.0 if w is None else w
        buf = pmb.Buffer()
        buf.set_float_buf(rec.tobytes())
        pmb.set_space_bodies(self._space, _VEL, buf)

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
        ``index``. Raises :class:`~neffer._layout.LayoutError` if a robot would be outside
        the arena or overlap an obstacle (touching is allowed and shows as a contact)."""
        if index is not None and not 0 <= index < self.batch_size:
            raise IndexError(f"index {index} out of range for a batch of {self.batch_size}")
        worlds = np.arange(self.batch_size) if index is None else np.array([index])
        xs, ys, hs = (np.broadcast_to(np.asarray(v, dtype=np.float64), worlds.shape).copy()
                      for v in (x, y, heading_deg))
        for k, i in enumerate(worlds):
            check_robot_pose(self.layouts[i], float(xs[k]), float(ys[k]), float(hs[k]),
                             self.config.robot_side, what=f"place_robot (world {i})")
        for k, i in enumerate(worlds):
            body = self._bodies[i]
            body.position = (xs[k] + self._offsets[i, 0], ys[k] + self._offsets[i, 1])
            body.angle = math.radians(float(_wrap_deg(hs[k])))
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            self._space.reindex_shapes_for_body(body)
            self._pos[i] = (xs[k], ys[k])
            self._angle[i] = body.angle
        self._contact[worlds] = self._resting_contacts(worlds)

    def _sense_np(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(contact (B, 7) bool, proximity (B,) bool, floats (B, 18)): the float block holds
        distance (7), target distance, target orientation and the CS vector (9)."""
        cfg = self.config
        rot = np.exp(1j * self._angle)[:, None]  # (B, 1)
        centre = (self._pos[:, 0] + 1j * self._pos[:, 1])[:, None]
        out = np.empty((self.batch_size, 18))
        self._obstacle_distances(rot, centre, out[:, :7])
        # target sensors: nearest enabled target in range, bearing relative to the heading
        rel = self._geom.targets - centre  # (B, T)
        r = np.where(self._enabled, np.abs(rel), np.inf)
        k = r.argmin(axis=1)
        t_dist = r[self._rows_b, k]
        seen = t_dist <= cfg.target_range
        z = rel[self._rows_b, k] / rot[:, 0]  # target direction in the robot frame
        out[:, 7] = np.where(seen, t_dist, np.inf)
        out[:, 8] = np.where(seen, np.degrees(np.arctan2(z.imag, z.real)), np.inf)
        # eq. (1), as neffer.sensing.cs_vector computes it (a test keeps the two equal)
        out[:, 9:] = np.exp(-self._gammas * np.abs(out[:, :9]))
        return self._contact.copy(), out[:, 7] <= cfg.proximity_range, out

    def _obstacle_distances(self, rot: np.ndarray, centre: np.ndarray, out: np.ndarray
                            ) -> np.ndarray:
        """The seven obstacle distance sensors (B, 7) into ``out``, given ``rot`` = exp(i
        heading) and the complex centres, both (B, 1)."""
        dist = self._geom.cast(centre + rot * self._ray_origin_c, rot * self._ray_dir_c)
        dist = dist.reshape(self.batch_size, len(OBSTACLE_SENSORS), -1).min(axis=2)
        np.maximum(dist - _RAY_BACKOFF, 0.0, out=out)
        out[dist > self.config.obstacle_range + _RAY_BACKOFF] = np.inf
        return out

    def distance_numpy(self) -> torch.Tensor:
        """The obstacle distance sensors (B, 7) alone, as :meth:`sense` computes them."""
        rot = np.exp(1j * self._angle)[:, None]
        centre = (self._pos[:, 0] + 1j * self._pos[:, 1])[:, None]
        out = self._obstacle_distances(rot, centre, np.empty((self.batch_size, 7)))
        return torch.from_numpy(out).to(torch.get_default_dtype())

    def sense(self) -> Reading:
        """All sensors of all worlds (batched :class:`Reading`, leading dim B)."""
        return _reading(*self._sense_np())

    def step(self, u: Any) -> StepResult:
        """Apply one action per world, ``u`` (B, 2) = (turn_deg, forward_px), through pymunk.

        Turns first, then moves; see the module docstring. Returns the batched
        :class:`StepResult` (contacts, target found, new poses).
        """
        return _step_result(*self._step_np(_as_actions(u, self.batch_size)))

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
        if n_turn:
            w = turn_rad / n_turn
            for _ in range(n_turn):
                # reset each substep: a push off an obstacle during a turn must not persist
                self._drive(None, w)
                step(1.0)
        # the heading is exactly the commanded one (infinite moment); keep it in [-pi, pi)
        self._angle = (self._angle + turn_rad + math.pi) % (2 * math.pi) - math.pi
        self._set_angles(self._angle)
        self._hits.clear()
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
        for i, dx, dy in self._hits:
            contact[i] |= _classify(dx, dy, self._angle[i])
        self._hits.clear()
        self._contact = contact
        found = self._find_targets(p0, self._pos)
        return np.stack([turn, fwd], axis=1), contact, found, self._pose_np()

    def _resting_contacts(self, worlds: np.ndarray) -> np.ndarray:
        """(len(worlds), 7) bool: obstacles within ``contact_margin`` of each robot's body, by a
        pymunk shape query with the grown probe (about 1 us when nothing is near)."""
        out = np.zeros((len(worlds), len(OBSTACLE_SENSORS)), dtype=bool)
        for k, i in enumerate(worlds):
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
        the one after the action). Updates the enabled mask (found target off, the one found
        before it back on, §3)."""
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


def _classify(dx: float, dy: float, heading_rad: float) -> np.ndarray:
    """(7,) bool: the contact sensor(s) in the direction (dx, dy) (world frame) from the centre
    of a robot with the given heading; one of eight 45-degree sectors."""
    sector = round((math.atan2(dy, dx) - heading_rad) / (math.pi / 4)) % 8
    return _SECTOR_SENSORS[sector]


def _as_actions(u: Any, batch_size: int) -> np.ndarray:
    u = np.asarray(u.detach().cpu() if isinstance(u, torch.Tensor) else u, dtype=np.float64)
    if u.shape != (batch_size, 2):
        raise ValueError(f"u must have shape ({batch_size}, 2) (turn_deg, forward), "
                         f"got {u.shape}")
    if not np.isfinite(u).all():
        raise ValueError("u must be finite")
    return u


def _reading(contact: np.ndarray, proximity: np.ndarray, floats: np.ndarray) -> Reading:
    f = torch.from_numpy(floats).to(torch.get_default_dtype())
    return Reading(contact=torch.from_numpy(contact), distance=f[..., :7],
                   target_proximity=torch.from_numpy(np.asarray(proximity)),
                   target_distance=f[..., 7], target_orientation=f[..., 8], cs=f[..., 9:])


def _step_result(action: np.ndarray, contact: np.ndarray, found: np.ndarray, pose: np.ndarray
                 ) -> StepResult:
    found = np.asarray(found)
    return StepResult(action=torch.from_numpy(action), contact=torch.from_numpy(contact),
                      collided=torch.from_numpy(np.asarray(contact.any(axis=-1))),
                      found=torch.from_numpy(np.asarray(found >= 0)),
                      found_target=torch.from_numpy(found), pose=torch.from_numpy(pose))


class World:
    """One world: the arena of ``layout`` with one robot (a :class:`WorldBatch` of size 1).

    ``World(layout, **config)``: ``layout`` is a dict / DictConfig / Layout or an arena name
    from ``conf/arena``; ``config`` holds :class:`WorldConfig` fields. Readings and results
    are the batched ones without the batch dimension.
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
        """Put the robot at (x, y) with the heading; raises ``LayoutError`` if it would overlap
        an obstacle or leave the arena."""
        self._batch.place_robot(x, y, heading_deg, index=0)

    def sense(self) -> Reading:
        """All sensors (:class:`Reading` with shapes (7,), (7,), (), (), (), (9,))."""
        contact, proximity, floats = self._batch._sense_np()
        return _reading(contact[0], proximity[0], floats[0])

    def step(self, u: Any) -> StepResult:
        """Apply one action ``u = (turn_deg, forward_px)``; returns the :class:`StepResult`."""
        arr = np.asarray(u.detach().cpu() if isinstance(u, torch.Tensor) else u, dtype=np.float64)
        if arr.shape != (2,):
            raise ValueError(f"u must have shape (2,) (turn_deg, forward), got {arr.shape}")
        return _step_result(*(a[0] for a in self._batch._step_np(_as_actions(arr[None], 1))))

    def distance_pymunk(self) -> torch.Tensor:
        """Reference obstacle distances (7,) by per-ray pymunk queries (see WorldBatch)."""
        return self._batch.distance_pymunk()[0]
