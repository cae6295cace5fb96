"""Suites of evaluation episodes: which layouts, from which start poses, for how long.

A suite (:class:`SuiteConfig`, the ``eval`` config group) is a list of :class:`Episode`:

- **held-out arenas** (``arenas``): named arenas of ``conf/arena`` (the training arena among
  them, and the two held-out layouts), each from ``starts`` start poses: the file's own, then
  poses drawn from the free space and spread over it (:func:`spread_starts`);
- **procedural layouts** (``layouts`` per level of ``levels``): :func:`~neffer.world.
  random_layout` of the level's obstacle count and size, their seeds from ``first_seed`` on,
  which lies above :data:`~neffer.world.TRAINING_LAYOUT_SEEDS`, the range that training on
  random layouts draws from (a suite that overlaps it is refused), each from ``starts`` start
  poses (the layout's own, then spread ones).

Every agent of a run is evaluated on the same episodes (``neffer.evaluation.run_suite``); an
episode's :attr:`Episode.key` seeds its robots' random streams together with the run's seed, so
the learner, its control and its designed robot meet the same noise (common random numbers).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from neffer._checks import check_int
from neffer.world import (
    TRAINING_LAYOUT_SEEDS,
    Layout,
    LayoutError,
    WorldConfig,
    random_layout,
)

__all__ = ["DEFAULT_LEVELS", "Episode", "SuiteConfig", "build_suite", "spread_starts"]

DEFAULT_LEVELS: dict[str, dict[str, Any]] = {
    "easy": {"n_obstacles": 4, "obstacle_scale": 1.0},
    "hard": {"n_obstacles": 9, "obstacle_scale": 1.3},
}
"""The procedural difficulty levels: ``random_layout``'s obstacle count and size scale (the
held-out arenas have 5 and 8 obstacles)."""

_LEVEL_KEYS = ("n_obstacles", "obstacle_scale", "n_targets")
_SKIP = 50
"""Seeds a level may pass over (a layout that cannot be placed) before the suite gives up."""


@dataclass(frozen=True)
class SuiteConfig:
    """A suite of evaluation episodes (the ``eval`` config group; the module docstring)."""

    name: str = "light"
    """The suite's name, written into ``evaluation.json``."""
    iterations: int = 1000
    """Iterations of every episode."""
    starts: int = 2
    """Start poses per layout (the layout's own first)."""
    arenas: tuple[str, ...] = ("training", "heldout_easy", "heldout_hard")
    """Named arenas (``conf/arena``, or a ``--config-dir``'s ``arena/``); empty: none."""
    layouts: int = 2
    """Procedural layouts per level (0: none)."""
    levels: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: {k: dict(v) for k, v in DEFAULT_LEVELS.items()})
    """Level name -> ``random_layout`` options (``n_obstacles``, ``obstacle_scale``,
    ``n_targets``)."""
    first_seed: int = 2**31
    """The first procedural layout seed; every one lies above the training draws'
    ``TRAINING_LAYOUT_SEEDS`` (0 .. 2**31 - 1)."""
    start_seed: int = 0
    """Seeds the draws of the spread start poses."""

    def __post_init__(self) -> None:
        own = "SuiteConfig"
        check_int(own, "iterations", self.iterations, 1, 10**7)
        check_int(own, "starts", self.starts, 1, 64)
        check_int(own, "layouts", self.layouts, 0, 10**4)
        check_int(own, "start_seed", self.start_seed, 0, 2**62)
        arenas = self.arenas
        if isinstance(arenas, str) or not all(isinstance(a, str) for a in arenas):
            raise ValueError(f"SuiteConfig.arenas must be a list of arena names, got {arenas!r}")
        object.__setattr__(self, "arenas", tuple(arenas))
        if not isinstance(self.levels, Mapping) or (self.layouts and not self.levels):
            raise ValueError(f"SuiteConfig.levels must map a level name to random_layout options "
                             f"{list(_LEVEL_KEYS)}, got {self.levels!r}")
        levels = {}
        for name, opts in self.levels.items():
            unknown = set(opts) - set(_LEVEL_KEYS)
            if unknown or "n_obstacles" not in opts:
                raise ValueError(f"SuiteConfig.levels.{name}: options are {list(_LEVEL_KEYS)} "
                                 f"(n_obstacles required), got {sorted(opts)}")
            check_int(f"SuiteConfig.levels.{name}", "n_obstacles", opts["n_obstacles"], 0, 40)
            levels[str(name)] = dict(opts)
        object.__setattr__(self, "levels", levels)
        check_int(own, "first_seed", self.first_seed, 0, 2**62)
        span = self.layouts + _SKIP
        lo, hi = TRAINING_LAYOUT_SEEDS.start, TRAINING_LAYOUT_SEEDS.stop
        if self.layouts and not (self.first_seed >= hi or self.first_seed + span * len(levels)
                                 <= lo):
            raise ValueError(f"SuiteConfig.first_seed={self.first_seed}: the procedural layouts' "
                             f"seeds must not overlap the training layouts' seeds {lo}.."
                             f"{hi - 1} (TRAINING_LAYOUT_SEEDS); use first_seed >= {hi}")


    @property
    def empty(self) -> bool:
        """The suite has no episodes (``eval=none``: no suite evaluation)."""
        return not self.arenas and not self.layouts


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: a layout, a start pose and a length."""

    layout: Layout
    start: tuple[float, float, float]
    """(x, y, heading_deg)."""
    iterations: int
    level: str
    """The arena's name for a named arena, else the procedural level's name."""
    start_index: int
    """0: the layout's own start pose; 1..: the spread ones."""
    layout_seed: int | None = None
    """The ``random_layout`` seed of a procedural layout (None: a named arena)."""

    @property
    def name(self) -> str:
        """``<layout>/<start index>``."""
        return f"{self.layout.name}/{self.start_index}"

    @property
    def key(self) -> int:
        """A number naming the episode (from its layout's name and start index), which seeds
        its robots' streams with the run's seed."""
        return zlib.crc32(self.name.encode())


def spread_starts(layout: Layout, k: int, world: WorldConfig, seed: int = 0,
                  candidates: int = 256) -> list[tuple[float, float, float]]:
    """``k`` start poses in ``layout``: its own ``start`` first, then poses spread over the
    free space: from ``candidates`` valid poses drawn uniformly (the robot clear of every
    obstacle and wall by a robot side at any heading, no target within
    ``world.proximity_range``, so that no episode starts on a US), the one farthest from
    those taken so far, in turn
    (farthest-point sampling). Headings are uniform. The same arguments give the same poses.
    Raises :class:`~neffer.world.LayoutError` where too few free poses are found."""
    starts = [tuple(float(v) for v in layout.start)]
    if k == 1:
        return starts  # type: ignore[return-value]
    rng = np.random.default_rng([seed, zlib.crc32(layout.name.encode())])
    side = world.robot_side
    w, h = layout.size
    margin = side * math.sqrt(0.5)  # the circle round the robot at any heading
    n = candidates * 8
    lo = margin + side  # a robot side from the walls too
    xy = np.column_stack([rng.uniform(lo, w - lo, n), rng.uniform(lo, h - lo, n)])
    heading = rng.uniform(-180.0, 180.0, n)
    ok = np.ones(n, dtype=bool)
    for ob in layout.obstacles:  # clear of every obstacle by a robot side, at any heading
        ok &= ob.signed_distance(xy) >= margin + side
    targets = layout.target_array
    if len(targets):
        ok &= (np.hypot(xy[:, None, 0] - targets[:, 0], xy[:, None, 1] - targets[:, 1])
               > world.proximity_range).all(axis=1)
    keep = np.flatnonzero(ok)[:candidates]
    if len(keep) < k - 1:
        raise LayoutError(f"spread_starts: only {len(keep)} free start poses found in layout "
                          f"{layout.name!r}, {k - 1} needed; use fewer eval.starts")
    pool = [(round(float(xy[i, 0]), 3), round(float(xy[i, 1]), 3), round(float(heading[i]), 3))
            for i in keep]
    xy = np.array([p[:2] for p in pool])
    nearest = np.hypot(*(xy - np.array(starts[0][:2])).T)
    for _ in range(k - 1):
        i = int(np.argmax(nearest))
        starts.append(pool[i])
        nearest = np.minimum(nearest, np.hypot(*(xy - xy[i]).T))
    return starts  # type: ignore[return-value]


def build_suite(config: SuiteConfig, world: WorldConfig,
                load: Callable[[str], Layout]) -> list[Episode]:
    """The episodes of ``config``: the named arenas (``load(name)`` gives each layout), then
    per level its procedural layouts, each from ``config.starts`` start poses. A level's seed
    whose layout cannot be placed is passed over (the next one is taken)."""
    episodes: list[Episode] = []

    def add(layout: Layout, level: str, layout_seed: int | None) -> None:
        for j, start in enumerate(spread_starts(layout, config.starts, world,
                                                config.start_seed)):
            episodes.append(Episode(layout, start, config.iterations, level, j, layout_seed))

    for name in config.arenas:
        add(load(name), name, None)
    if config.layouts:
        for li, (level, opts) in enumerate(config.levels.items()):
            seed = config.first_seed + li * (config.layouts + _SKIP)
            last = seed + config.layouts + _SKIP
            made = 0
            while made < config.layouts:
                if seed >= last:
                    raise LayoutError(f"eval.levels.{level}: {_SKIP} random layouts could not "
                                      f"be placed with {dict(opts)}; use fewer or smaller "
                                      f"obstacles")
                try:
                    layout = random_layout(seed, robot_side=world.robot_side, **opts)
                except LayoutError:
                    seed += 1
                    continue
                add(_named(layout, f"{level}_{seed}"), level, seed)
                made += 1
                seed += 1
    return episodes


def _named(layout: Layout, name: str) -> Layout:
    from dataclasses import replace

    return replace(layout, name=name)


def levels_of(episodes: Sequence[Episode]) -> list[str]:
    """The levels of ``episodes`` in their order of first appearance."""
    return list(dict.fromkeys(e.level for e in episodes))
