"""Arena layouts (paper §3, Fig. 3): parsing, validation, reading a layout file, random layouts.

A layout is plain data, as written in ``conf/arena/<name>.yaml`` or built in code::

    size: [w, h]                      # arena in pixels, walls on the border, y up
    obstacles:                        # static convex shapes, all inside the arena
      - box: [x, y, w, h]             # (x, y) = lower-left corner
      - circle: [x, y, r]
      - polygon: [[x, y], [x, y], ...]  # convex, either winding
    targets: [[x, y], ...]            # points the robot can drive over
    start: [x, y, heading_deg]        # robot centre and heading (degrees CCW from +x)

``name`` and ``description`` are optional. Every problem is reported as a :class:`LayoutError`
(a ``ValueError``) that names the offending item, e.g.
``"obstacles[2] (box [10, 10, 50, 50]) overlaps obstacles[0] (box [0, 0, 40, 40])"``.

Shapes may touch (two boxes sharing an edge make one wall) but not overlap. Checks that need
the robot's size (the start pose) take it as an argument; :class:`neffer.world.World` passes its
configured side.

The world reads layouts it is given, as data or as a file (:func:`read_layout`); the named
arenas of the config tree (``conf/arena``) are found by the config layer
(``neffer.config.arenas.load_arena``, re-exported as ``neffer.load_arena``), which passes
their paths in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

MIN_FEATURE_PX = 2.0
"""Thinnest allowed obstacle (box side, circle diameter, polygon width), in pixels. Thinner
shapes would need a needlessly large number of physics substeps to be tunnel-proof."""

_TOL = 1e-6  # px; overlaps and boundary crossings smaller than this count as touching
_LAYOUT_KEYS = {"size", "obstacles", "targets", "start", "name", "description"}
_KINDS = ("box", "circle", "polygon")


class LayoutError(ValueError):
    """A layout that cannot work; the message names the offending item."""


def _fmt(values: Any) -> str:
    """Compact rendering of numbers / nested lists for error messages: ``[10, 10.5, 3]``."""
    if isinstance(values, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_fmt(v) for v in values) + "]"
    if isinstance(values, float) and values.is_integer():
        return str(int(values))
    if isinstance(values, float):
        return f"{values:g}"
    return str(values)


@dataclass(frozen=True)
class Obstacle:
    """One static convex obstacle of a layout.

    ``kind`` is ``"box"``, ``"circle"`` or ``"polygon"``; ``spec`` the numbers as written in
    the layout (box ``(x, y, w, h)``, circle ``(x, y, r)``, polygon ``((x, y), ...)``);
    ``index`` its place in ``obstacles`` (for messages).
    """

    kind: str
    spec: tuple
    index: int

    def describe(self) -> str:
        """``"obstacles[i] (kind [...])"``, the name used in every error message."""
        return f"obstacles[{self.index}] ({self.kind} {_fmt(list(self.spec))})"

    @property
    def vertices(self) -> np.ndarray:
        """Counter-clockwise vertices (K, 2) of a box or polygon; raises for a circle."""
        if self.kind == "box":
            x, y, w, h = self.spec
            return np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], dtype=np.float64)
        if self.kind == "polygon":
            v = np.array(self.spec, dtype=np.float64)
            return v if _signed_area(v) > 0 else v[::-1].copy()
        raise TypeError(f"{self.describe()} is a circle and has no vertices")

    @property
    def circle(self) -> tuple[float, float, float]:
        """Centre and radius ``(x, y, r)`` of a circle; raises for other kinds."""
        if self.kind != "circle":
            raise TypeError(f"{self.describe()} is not a circle")
        return tuple(float(v) for v in self.spec)  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds ``(xmin, ymin, xmax, ymax)``."""
        if self.kind == "circle":
            x, y, r = self.circle
            return (x - r, y - r, x + r, y + r)
        v = self.vertices
        return (*v.min(axis=0), *v.max(axis=0))

    @property
    def thickness(self) -> float:
        """Smallest width in pixels (box side, circle diameter, polygon width)."""
        if self.kind == "circle":
            return 2.0 * self.circle[2]
        return _width(self.vertices)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (N,) from points (N, 2) to the shape; negative inside."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if self.kind == "circle":
            x, y, r = self.circle
            return np.hypot(points[:, 0] - x, points[:, 1] - y) - r
        return _polygon_signed_distance(self.vertices, points)


@dataclass(frozen=True)
class Layout:
    """A validated arena layout (see the module docstring for the format).

    ``size`` is ``(w, h)`` in pixels; ``targets`` a tuple of ``(x, y)``; ``start`` is
    ``(x, y, heading_deg)``. Use :attr:`target_array` for a (T, 2) array.
    """

    size: tuple[float, float]
    obstacles: tuple[Obstacle, ...]
    targets: tuple[tuple[float, float], ...]
    start: tuple[float, float, float]
    name: str = "layout"
    description: str = ""

    @property
    def target_array(self) -> np.ndarray:
        """Targets as a float64 array of shape (T, 2)."""
        return np.array(self.targets, dtype=np.float64).reshape(-1, 2)

    def to_dict(self) -> dict[str, Any]:
        """The layout as plain data, in the YAML format (round-trips through ``parse_layout``)."""
        return {
            "name": self.name,
            "size": list(self.size),
            "obstacles": [{o.kind: _to_list(o.spec)} for o in self.obstacles],
            "targets": [list(t) for t in self.targets],
            "start": list(self.start),
        }


def _to_list(spec: Any) -> Any:
    return [_to_list(s) for s in spec] if isinstance(spec, (list, tuple)) else spec


# --------------------------------------------------------------------------------------------
# geometry helpers (convex shapes only)


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_halfplanes(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (K, 2) and offsets (K,) of a CCW convex polygon (K, 2): a point p
    is inside iff ``normals @ p <= offsets`` for every edge."""
    e = np.roll(v, -1, axis=0) - v
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.sum(n * v, axis=1)


def _width(v: np.ndarray) -> float:
    n, _ = polygon_halfplanes(v)
    proj = v @ n.T  # (K vertices, K axes); the minimal width of a convex polygon is along a normal
    return float(np.min(proj.max(axis=0) - proj.min(axis=0)))


def _polygon_signed_distance(v: np.ndarray, p: np.ndarray) -> np.ndarray:
    n, d = polygon_halfplanes(v)
    plane = p @ n.T - d  # (N, K)
    inside = plane.max(axis=1)
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nkd,kd->nk", p[:, None, :] - a, ab) / np.sum(ab * ab, axis=1), 0, 1)
    closest = a + t[..., None] * ab
    outside = np.linalg.norm(p[:, None, :] - closest, axis=2).min(axis=1)
    return np.where(inside <= 0, inside, outside)


def separation(a: Obstacle, b: Obstacle) -> float:
    """A lower bound on the distance between two obstacles; negative iff they overlap.

    Exact for circle-circle and circle-polygon; for two polygons it is the largest gap of the
    projections on any edge normal (the separating-axis test), which decides overlap exactly
    and never exceeds the true distance.
    """
    if a.kind == "circle" and b.kind == "circle":
        (x1, y1, r1), (x2, y2, r2) = a.circle, b.circle
        return math.hypot(x1 - x2, y1 - y2) - r1 - r2
    if a.kind == "circle" or b.kind == "circle":
        circ, poly = (a, b) if a.kind == "circle" else (b, a)
        x, y, r = circ.circle
        return float(poly.signed_distance(np.array([[x, y]]))[0]) - r
    return _polygon_separation(a.vertices, b.vertices)


def _polygon_separation(va: np.ndarray, vb: np.ndarray) -> float:
    axes = np.concatenate([polygon_halfplanes(va)[0], polygon_halfplanes(vb)[0]])
    pa, pb = va @ axes.T, vb @ axes.T
    gaps = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
    return float(gaps.max())


def robot_vertices(x: float, y: float, heading_deg: float, side: float) -> np.ndarray:
    """CCW corners (4, 2) of the square robot of the given side centred at (x, y)."""
    h = side / 2.0
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    local = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


# --------------------------------------------------------------------------------------------
# parsing


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise LayoutError(f"{what}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise LayoutError(f"{what}: expected a finite number, got {value!r}")
    return value


def _numbers(value: Any, n: int | None, what: str) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise LayoutError(f"{what}: expected a list of {n or 'some'} numbers, got {value!r}")
    if n is not None and len(value) != n:
        raise LayoutError(f"{what}: expected {n} numbers, got {len(value)}: {_fmt(list(value))}")
    return tuple(_number(v, what) for v in value)


def _plain(data: Any) -> Any:
    """DictConfig / ListConfig -> plain containers; anything else unchanged."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf comes with hydra-core
        return data
    if isinstance(data, (DictConfig, ListConfig)):
        return OmegaConf.to_container(data, resolve=True)
    return data


def _parse_obstacle(item: Any, i: int) -> Obstacle:
    what = f"obstacles[{i}]"
    if not isinstance(item, Mapping) or len(item) != 1 or next(iter(item)) not in _KINDS:
        raise LayoutError(f"{what}: expected one of {{box: [x, y, w, h]}}, {{circle: [x, y, r]}}"
                          f" or {{polygon: [[x, y], ...]}}, got {item!r}")
    kind, spec = next(iter(item.items()))
    if kind == "box":
        ob = Obstacle("box", _numbers(spec, 4, f"{what} (box)"), i)
        if ob.spec[2] <= 0 or ob.spec[3] <= 0:
            raise LayoutError(f"{ob.describe()}: width and height must be > 0, "
                              f"got w={_fmt(ob.spec[2])}, h={_fmt(ob.spec[3])}")
    elif kind == "circle":
        ob = Obstacle("circle", _numbers(spec, 3, f"{what} (circle)"), i)
        if ob.spec[2] <= 0:
            raise LayoutError(f"{ob.describe()}: radius must be > 0, got {_fmt(ob.spec[2])}")
    else:
        if isinstance(spec, (str, bytes, Mapping)) or not isinstance(spec, Sequence):
            raise LayoutError(f"{what} (polygon): expected a list of [x, y] points, got {spec!r}")
        pts = tuple(_numbers(p, 2, f"{what} (polygon) point {j}") for j, p in enumerate(spec))
        ob = Obstacle("polygon", pts, i)
        _check_convex(ob)
    if ob.thickness < MIN_FEATURE_PX:
        raise LayoutError(f"{ob.describe()}: thinner than {MIN_FEATURE_PX:g} px "
                          f"(width {ob.thickness:.3g} px)")
    return ob


def _check_convex(ob: Obstacle) -> None:
    v = np.array(ob.spec, dtype=np.float64)
    if len(v) < 3:
        raise LayoutError(f"{ob.describe()}: a polygon needs at least 3 points, got {len(v)}")
    e = np.roll(v, -1, axis=0) - v
    if np.any(np.linalg.norm(e, axis=1) < _TOL):
        raise LayoutError(f"{ob.describe()}: repeated consecutive points")
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    turning = np.sum(np.arctan2(cross, np.sum(e * np.roll(e, -1, axis=0), axis=1)))
    # convex and simple: every turn has the same sign and the turns add up to one full circle
    if not (np.all(cross > _TOL) or np.all(cross < -_TOL)) or abs(abs(turning) - 2 * np.pi) > 1e-6:
        raise LayoutError(f"{ob.describe()}: polygon must be convex, simple and non-degenerate "
                          "(split a concave shape into convex polygons)")


def _check_inside(bounds: tuple[float, float, float, float], size: tuple[float, float],
                  what: str) -> None:
    w, h = size
    x0, y0, x1, y1 = bounds
    if x0 < -_TOL or y0 < -_TOL or x1 > w + _TOL or y1 > h + _TOL:
        raise LayoutError(f"{what} lies outside the arena [0, {_fmt(w)}] x [0, {_fmt(h)}] "
                          f"(spans x {x0:g}..{x1:g}, y {y0:g}..{y1:g})")


def check_robot_pose(layout: Layout, x: float, y: float, heading_deg: float, side: float,
                     what: str = "robot") -> None:
    """Raise :class:`LayoutError` if the square robot (side ``side``) at the pose is outside
    the arena or overlaps an obstacle (touching is fine)."""
    corners = robot_vertices(x, y, heading_deg, side)
    label = f"{what} {_fmt([x, y, heading_deg])}: robot (side {_fmt(side)})"
    _check_inside((*corners.min(axis=0), *corners.max(axis=0)), layout.size, label)
    robot = Obstacle("polygon", tuple(map(tuple, corners)), -1)
    for ob in layout.obstacles:
        if separation(robot, ob) < -_TOL:
            raise LayoutError(f"{label} overlaps {ob.describe()}")


def parse_layout(data: Any, *, robot_side: float | None = None, name: str | None = None
                 ) -> Layout:
    """Validate a layout given as a dict, a DictConfig or a :class:`Layout`.

    With ``robot_side`` the start pose is checked too (robot inside the arena and not
    overlapping anything). Raises :class:`LayoutError` naming the first bad item.
    """
    if isinstance(data, Layout):
        layout = data
    else:
        layout = _parse(_plain(data), name)
    if robot_side is not None:
        check_robot_pose(layout, *layout.start, side=robot_side, what="start")
    return layout


def _parse(data: Any, name: str | None) -> Layout:
    if not isinstance(data, Mapping):
        raise LayoutError(f"a layout must be a mapping with keys size, obstacles, targets, start;"
                          f" got {type(data).__name__}")
    unknown = set(data) - _LAYOUT_KEYS
    if unknown:
        raise LayoutError(f"unknown layout keys {sorted(unknown)}; allowed: {sorted(_LAYOUT_KEYS)}")
    for key in ("size", "start"):
        if key not in data:
            raise LayoutError(f"layout is missing '{key}'")
    size = _numbers(data["size"], 2, "size")
    if size[0] <= 0 or size[1] <= 0:
        raise LayoutError(f"size {_fmt(list(size))}: width and height must be > 0")
    obstacles_data = data.get("obstacles") or []
    if not isinstance(obstacles_data, Sequence) or isinstance(obstacles_data, (str, bytes)):
        raise LayoutError(f"obstacles: expected a list, got {obstacles_data!r}")
    obstacles = tuple(_parse_obstacle(item, i) for i, item in enumerate(obstacles_data))
    for ob in obstacles:
        _check_inside(ob.bounds, size, ob.describe())
    for j, b in enumerate(obstacles):
        for a in obstacles[:j]:
            if separation(a, b) < -_TOL:
                raise LayoutError(f"{b.describe()} overlaps {a.describe()}")
    targets_data = data.get("targets") or []
    if not isinstance(targets_data, Sequence) or isinstance(targets_data, (str, bytes)):
        raise LayoutError(f"targets: expected a list of [x, y], got {targets_data!r}")
    targets = tuple(_numbers(t, 2, f"targets[{k}]") for k, t in enumerate(targets_data))
    for k, (tx, ty) in enumerate(targets):
        what = f"targets[{k}] {_fmt([tx, ty])}"
        _check_inside((tx, ty, tx, ty), size, what)
        for ob in obstacles:
            if ob.signed_distance(np.array([[tx, ty]]))[0] <= _TOL:
                raise LayoutError(f"{what} is inside {ob.describe()}")
    start = _numbers(data["start"], 3, "start")
    return Layout(size=size, obstacles=obstacles, targets=targets, start=start,  # type: ignore[arg-type]
                  name=str(data.get("name") or name or "layout"),
                  description=str(data.get("description") or ""))


# --------------------------------------------------------------------------------------------
# config files and random layouts


def read_layout(path: Traversable | str | Path, *, robot_side: float | None = None,
                name: str | None = None) -> Layout:
    """Read and validate the layout in the arena YAML file ``path`` (its ``name`` field, else
    ``name``, else the file's stem)."""
    where = Path(path) if isinstance(path, str) else path
    if not where.is_file():
        raise FileNotFoundError(f"no layout file {str(path)!r}")
    stem = name or (where.name.rsplit(".", 1)[0] if where.name.endswith((".yaml", ".yml"))
                    else where.name)
    return parse_layout(load_config_file(where), robot_side=robot_side, name=stem)


def load_config_file(path: Traversable | str) -> Any:
    """A config-group YAML file (e.g. ``CONF_DIR / "arena" / "training.yaml"``) as a
    DictConfig, read directly rather than composed by Hydra: its Hydra ``defaults`` list, if any,
    is dropped (it names the group's schema, whose defaults are the code's own)."""
    from omegaconf import DictConfig, OmegaConf

    path = Path(path) if isinstance(path, str) else path
    with path.open("r", encoding="utf-8") as f:
        cfg = OmegaConf.load(f)
    if isinstance(cfg, DictConfig) and "defaults" in cfg:
        cfg.pop("defaults")
    return cfg


TRAINING_LAYOUT_SEEDS = range(0, 2**31)
"""The seeds of :func:`random_layout` that training draws from (the environment's
``layouts="random"``); an evaluation suite's procedural layouts take theirs above it."""


def random_layout(seed: int, *, size: tuple[float, float] = (640.0, 480.0),
                  n_obstacles: int = 8, n_targets: int = 4, robot_side: float = 20.0,
                  gap: float | None = None, target_spacing: float = 100.0,
                  kinds: Sequence[str] = _KINDS, max_tries: int = 2000,
                  obstacle_scale: float = 1.0) -> Layout:
    """A random valid layout, the same for the same arguments.

    Obstacles (sizes 30-120 px, times ``obstacle_scale``) keep at least ``gap`` pixels (default
    2 robot sides) from each other and from the walls, so every free region is connected by
    passages the robot fits through; targets keep one robot side from obstacles and walls and
    ``target_spacing`` from each other; the start pose keeps ``gap / 2`` from obstacles and 2
    robot sides from targets.
    Raises :class:`LayoutError` if an item cannot be placed in ``max_tries`` draws.
    """
    unknown = set(kinds) - set(_KINDS)
    if not kinds or unknown:
        raise ValueError(f"kinds must be a non-empty subset of {_KINDS}, got {list(kinds)}")
    if n_obstacles < 0 or n_targets < 0:
        raise ValueError("n_obstacles and n_targets must be >= 0")
    if not 0.25 <= obstacle_scale <= 4.0:
        raise ValueError(f"obstacle_scale must be in [0.25, 4], got {obstacle_scale!r}")
    rng = np.random.default_rng(seed)
    w, h = float(size[0]), float(size[1])
    gap = 2.0 * robot_side if gap is None else float(gap)
    walls = _wall_obstacles(w, h)

    def clear(ob: Obstacle, others: Sequence[Obstacle], margin: float) -> bool:
        return all(separation(ob, o) >= margin for o in others)

    obstacles: list[Obstacle] = []
    for i in range(n_obstacles):
        for _ in range(max_tries):
            ob = _random_obstacle(rng, str(rng.choice(list(kinds))), w, h, gap, i,
                                  obstacle_scale)
            if ob is not None and clear(ob, obstacles + walls, gap):
                obstacles.append(ob)
                break
        else:
            raise LayoutError(f"random_layout(seed={seed}): could not place obstacles[{i}] "
                              f"with gap {gap:g} px; use fewer obstacles or a larger arena")
    targets: list[tuple[float, float]] = []
    for k in range(n_targets):
        for _ in range(max_tries):
            p = (round(float(rng.uniform(robot_side, w - robot_side)), 2),
                 round(float(rng.uniform(robot_side, h - robot_side)), 2))
            dot = Obstacle("circle", (*p, robot_side / 2), -1)
            if clear(dot, obstacles, robot_side / 2) and all(
                    math.dist(p, q) >= target_spacing for q in targets):
                targets.append(p)
                break
        else:
            raise LayoutError(f"random_layout(seed={seed}): could not place targets[{k}]")
    for _ in range(max_tries):
        x, y = rng.uniform(robot_side, w - robot_side), rng.uniform(robot_side, h - robot_side)
        heading = float(rng.uniform(-180.0, 180.0))
        body = Obstacle("circle", (float(x), float(y), robot_side * math.sqrt(0.5)), -1)
        if clear(body, obstacles + walls, gap / 2) and all(
                math.dist((x, y), q) >= 2 * robot_side for q in targets):
            start = (round(float(x), 3), round(float(y), 3), round(heading, 3))
            break
    else:
        raise LayoutError(f"random_layout(seed={seed}): could not place the start pose")
    data = {"size": [w, h], "obstacles": [{o.kind: _to_list(o.spec)} for o in obstacles],
            "targets": [list(t) for t in targets], "start": list(start)}
    return parse_layout(data, robot_side=robot_side, name=f"random_{seed}")


def _wall_obstacles(w: float, h: float, t: float = 50.0) -> list[Obstacle]:
    """The four border walls as boxes outside the arena (for clearance checks)."""
    specs = [(-t, -t, t, h + 2 * t), (w, -t, t, h + 2 * t), (0, -t, w, t), (0, h, w, t)]
    return [Obstacle("box", s, -1) for s in specs]


def _random_obstacle(rng: np.random.Generator, kind: str, w: float, h: float, gap: float,
                     i: int, scale: float = 1.0) -> Obstacle | None:
    if kind == "box":
        bw, bh = rng.uniform(30, 120, size=2) * scale
        if bw + 2 * gap > w or bh + 2 * gap > h:
            return None
        x, y = rng.uniform(gap, w - gap - bw), rng.uniform(gap, h - gap - bh)
        return Obstacle("box", tuple(round(float(v), 2) for v in (x, y, bw, bh)), i)
    r = (float(rng.uniform(15, 50)) if kind == "circle" else float(rng.uniform(25, 60))) * scale
    if 2 * (r + gap) > min(w, h):
        return None
    cx, cy = rng.uniform(gap + r, w - gap - r), rng.uniform(gap + r, h - gap - r)
    if kind == "circle":
        return Obstacle("circle", (round(float(cx), 2), round(float(cy), 2), round(r, 2)), i)
    k = int(rng.integers(3, 7))
    # sorted angles on a circle give a convex polygon; a minimum spread keeps it fat enough
    ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
    if np.max(np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi]))) > 0.75 * np.pi:
        return None
    pts = tuple((round(float(cx + r * np.cos(a)), 2), round(float(cy + r * np.sin(a)), 2))
                for a in ang)
    ob = Obstacle("polygon", pts, i)
    try:
        _check_convex(ob)
    except LayoutError:
        return None
    return ob if ob.thickness >= 20 else None
