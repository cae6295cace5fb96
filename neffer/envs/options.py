"""The options of the navigation environment (``neffer/Navigation-v0``): what it observes, how
it is driven, how it is rewarded, and the experiment's blocks it is built from.

:class:`NavigationOptions` is the one place the options are checked (a bad value raises
``ValueError`` naming the option and its allowed values or range) and turned into Gymnasium
spaces:

* observations: the CS vector of eq. (1) (paper §2.1), ``Box(0, 1, (9,))`` in the order of
  :data:`neffer.sensing.CS_NAMES` (one entry per sensor of ``world.sensors``, ``cs_names``);
  the settled Turing pattern of the RD-CNN's first layer (§2.2), ``Box(-1, 1, (N, N))``; or
  both, as a ``Dict``;
* actions: ``(turn_deg, forward_px)`` in the world's limits (``Box``), the same scaled to
  ``[-1, 1]`` (``normalized``), or one of a set of turns with a fixed forward step
  (``Discrete``);
* the blocks: the world, reflexes, RD-CNN, settle and RF options, passed in built
  (``components``: ``neffer.config.build(cfg)`` of a run's config) or, by default, those of
  the packaged experiment config (``neffer.config.default_components()``), so the environment
  is the experiment's world, sensors and reflexes unless the components say otherwise. The
  environment composes no config: Hydra stays in the app.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from gymnasium import spaces

from neffer._checks import check_bool, check_float, check_one_of, is_float
from neffer.config.arenas import arena_names, load_arena
from neffer.perception import RDCNN
from neffer.world import Layout, parse_layout

__all__ = ["ACTIONS", "DEFAULT_MAX_EPISODE_STEPS", "DEFAULT_TURNS", "LAYOUTS", "OBSERVATIONS",
           "STARTS", "NavigationOptions"]

OBSERVATIONS: tuple[str, ...] = ("cs", "pattern", "both")
"""``observation``: the CS vector (eq. (1)), the settled pattern (§2.2), or both (a Dict)."""
ACTIONS: tuple[str, ...] = ("continuous", "normalized", "discrete")
"""``action``: (turn_deg, forward_px) in world units, the same scaled to [-1, 1], or a turn
from ``turns`` with the forward step ``forward``."""
STARTS: tuple[str, ...] = ("layout", "random")
"""``start``: every episode at the arena's start pose (the experiment's), or at a random
free pose drawn from the environment's seeded generator."""
LAYOUTS: tuple[str, ...] = ("fixed", "random")
"""``layouts``: every episode in the ``arena``'s layout, or each episode in a new
:func:`~neffer.world.random_layout` of the arena's size (its seed drawn from the environment's
seeded generator): the training of an agent meant to generalise to arenas it never saw."""
DEFAULT_TURNS: tuple[float, ...] = (-90.0, -45.0, -15.0, 0.0, 15.0, 45.0, 90.0)
"""The turns (degrees) of the discrete actions."""
DEFAULT_MAX_EPISODE_STEPS = 1000
"""Episode length (actions) of ``gymnasium.make("neffer/Navigation-v0")`` (``TimeLimit``)."""

_OWNER = "NavigationEnv"
_START_TRIES = 10_000  # random start poses tried before giving up (a nearly full arena)


def _components(components: Any) -> Any:
    """The blocks the environment is made of: ``components`` as given, or the packaged
    experiment config's (each environment its own RD-CNN: nothing mutable is shared)."""
    if components is None:
        from neffer.config import default_components

        return default_components()
    missing = [k for k in ("world", "reflexes", "net", "settle", "reward")
               if not hasattr(components, k)]
    if missing:
        raise ValueError(f"{_OWNER}.components must be the built blocks of a config "
                         f"(neffer.config.build(cfg)), got {type(components).__name__} "
                         f"without {missing}")
    return components


@dataclass(frozen=True)
class NavigationOptions:
    """The environment's options (keyword arguments of ``gymnasium.make("neffer/Navigation-v0",
    ...)``, :class:`~neffer.envs.NavigationEnv` and :class:`~neffer.envs.NavigationVectorEnv`);
    see ``docs/envs.md``. Checked when built; derived blocks are attributes (``layout``,
    ``world``, ``reflex_rules``, ``net``, ``settle``, ``reward_kwargs``, ``turn_table``)."""

    arena: Any = "training"
    """An arena name from :func:`neffer.arena_names` (training, heldout_easy, heldout_hard), or
    a layout (a :class:`~neffer.world.Layout` or a mapping in the arena YAML format)."""
    observation: str = "cs"
    """One of :data:`OBSERVATIONS`."""
    action: str = "continuous"
    """One of :data:`ACTIONS`."""
    turns: tuple[float, ...] = DEFAULT_TURNS
    """Turns (degrees, within ``±world.max_turn``) of the discrete actions."""
    forward: float | None = None
    """Forward step (px, within ``[-world.max_back, world.max_forward]``) of the discrete
    actions; None: the reflexes' explorative step (``reflexes.explore_forward``, 8 px)."""
    reflexes: bool = True
    """The unconditioned responses of §2.3 override the agent's action wherever a US is sensed
    (a contact sensor fired: escape; a target in proximity: approach), as in the paper's loop."""
    start: str = "layout"
    """One of :data:`STARTS`."""
    layouts: str = "fixed"
    """One of :data:`LAYOUTS` (``"random"``: :class:`~neffer.envs.NavigationEnv` only; the
    vector env's rows share one world)."""
    target_reward: float = 1.0
    """Task reward per target found (>= 0)."""
    collision_penalty: float = 1.0
    """Task penalty per action after which a contact sensor fires (>= 0)."""
    drf_weight: float = 0.0
    """Weight of the paper's DRF (eq. (7)) added to the task reward."""
    rf_weights: tuple[float, ...] | None = None
    """Fixed RF weights ``(k_F .. k_BR, h, p)`` of eq. (2), in the order of ``CS_NAMES`` (of
    the world's ``cs_names`` where the components give it other sensors); None: the RF learns
    online on the USs as in the paper (eqs. (3)-(6))."""
    components: Any = field(default=None, repr=False, compare=False)
    """The experiment's built blocks the environment is made of (a
    :class:`neffer.config.Components`, e.g. ``build(compose_config("world.max_forward=5"))``):
    its world config, reflexes, RD-CNN, settle and RF options (its layout is not used:
    ``arena`` picks it). None: the packaged experiment config's
    (:func:`neffer.config.default_components`). Environments given the same components share
    their RD-CNN, which they only read."""

    layout: Layout = field(init=False, repr=False, compare=False)
    world: Any = field(init=False, repr=False, compare=False)
    reflex_rules: Any = field(init=False, repr=False, compare=False)
    net: Any = field(init=False, repr=False, compare=False)
    settle: dict[str, Any] = field(init=False, repr=False, compare=False)
    reward_kwargs: dict[str, Any] = field(init=False, repr=False, compare=False)
    turn_table: np.ndarray = field(init=False, repr=False, compare=False)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> NavigationOptions:
        """Build from keyword arguments; an unknown name raises ``ValueError`` listing the known
        ones."""
        known = [f.name for f in fields(cls) if f.init]
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            raise ValueError(f"unknown {_OWNER} options {unknown}; known: {known}")
        return cls(**kwargs)

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        check_one_of(_OWNER, "observation", self.observation, OBSERVATIONS)
        check_one_of(_OWNER, "action", self.action, ACTIONS)
        check_one_of(_OWNER, "start", self.start, STARTS)
        check_one_of(_OWNER, "layouts", self.layouts, LAYOUTS)
        put("reflexes", check_bool(_OWNER, "reflexes", self.reflexes))
        parts = _components(self.components)
        wc = parts.world
        put("layout", _layout(self.arena, wc.robot_side))
        put("world", wc)
        put("reflex_rules", parts.reflexes)
        if not isinstance(parts.net, RDCNN):  # cnn.templates=random of several seeds
            seeds = len(getattr(parts, "seeds", ()))
            raise ValueError(f"{_OWNER}.components: an environment perceives with one template "
                             f"set, the components hold one per seed ({seeds} seeds); give "
                             f"cnn.templates=random one seed")
        put("net", parts.net)
        put("settle", dict(parts.settle))
        put("reward_kwargs", dict(parts.reward))
        for name in ("target_reward", "collision_penalty"):
            put(name, check_float(_OWNER, name, getattr(self, name), 0.0))
        put("drf_weight", check_float(_OWNER, "drf_weight", self.drf_weight))
        if self.rf_weights is not None:
            w = _seq(self.rf_weights)
            names = wc.cs_names
            if w is None or len(w) != len(names) or not all(is_float(x) for x in w):
                raise ValueError(f"{_OWNER}.rf_weights must be None or {len(names)} finite "
                                 f"floats in the order {names}, got {self.rf_weights!r}")
            put("rf_weights", tuple(float(x) for x in w))
        turns = _seq(self.turns)
        if (not turns or not all(is_float(t) for t in turns)
                or not all(abs(float(t)) <= wc.max_turn for t in turns)):
            raise ValueError(f"{_OWNER}.turns must be a non-empty sequence of finite turns in "
                             f"[-{wc.max_turn:g}, {wc.max_turn:g}] degrees (world.max_turn), "
                             f"got {self.turns!r}")
        put("turns", tuple(float(t) for t in turns))
        fwd = self.reflex_rules.explore_forward if self.forward is None else self.forward
        fwd = check_float(_OWNER, "forward", fwd, -wc.max_back, wc.max_forward)
        put("turn_table", np.array([[t, fwd] for t in self.turns], dtype=np.float64))

    # ------------------------------------------------------------------ spaces

    @property
    def pattern(self) -> bool:
        """Whether observations need the settled pattern (one batched settle per step)."""
        return self.observation != "cs"

    def observation_space(self) -> spaces.Space:
        """``Box(0, 1, (C,), float32)`` (cs; C = 9 for the paper's sensors, else
        ``len(world.cs_names)``), ``Box(-1, 1, (N, N), float32)`` (pattern) or a ``Dict`` of
        both (keys ``cs``, ``pattern``)."""
        n = self.net.size
        cs = spaces.Box(0.0, 1.0, (len(self.world.cs_names),), dtype=np.float32)
        pattern = spaces.Box(-1.0, 1.0, (n, n), dtype=np.float32)
        if self.observation == "cs":
            return cs
        if self.observation == "pattern":
            return pattern
        return spaces.Dict({"cs": cs, "pattern": pattern})

    def action_space(self) -> spaces.Space:
        """``Box([-max_turn, -max_back], [max_turn, max_forward], float32)`` (continuous),
        ``Box(-1, 1, (2,), float32)`` (normalized) or ``Discrete(len(turns))``."""
        wc = self.world
        if self.action == "continuous":
            return spaces.Box(np.array([-wc.max_turn, -wc.max_back], dtype=np.float32),
                              np.array([wc.max_turn, wc.max_forward], dtype=np.float32),
                              dtype=np.float32)
        if self.action == "normalized":
            return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        return spaces.Discrete(len(self.turns))

    # ------------------------------------------------------------------ actions

    def world_actions(self, action: Any, batch: int | None) -> np.ndarray:
        """The agent's action(s) as world actions ``(turn_deg, forward_px)``, float64 (batch, 2)
        (``batch`` None: one action, (2,)). Raises ``ValueError`` for a wrong shape, a
        non-finite value or a discrete action out of range. The world clips to its limits."""
        shape = () if batch is None else (batch,)
        if self.action == "discrete":
            a = np.asarray(action)
            if a.shape == (1,) and batch is None:
                a = a.reshape(())
            n = len(self.turns)
            if (a.shape != shape or a.dtype.kind not in "iu"
                    or not ((a >= 0) & (a < n)).all()):
                raise ValueError(f"action must be an int in [0, {n}) (a turn of "
                                 f"{_OWNER}.turns) of shape {shape}, got {_short(action)}")
            return self.turn_table[a].copy()  # an int scalar index would give a view
        try:
            u = np.array(action, dtype=np.float64)
        except (TypeError, ValueError):
            u = None
        if u is None or u.shape != shape + (2,) or not np.isfinite(u).all():
            raise ValueError(f"action must be finite (turn, forward) of shape {shape + (2,)}, "
                             f"got {_short(action)}")
        if self.action == "normalized":
            wc = self.world
            np.clip(u, -1.0, 1.0, out=u)
            u[..., 0] *= wc.max_turn
            u[..., 1] *= np.where(u[..., 1] < 0, wc.max_back, wc.max_forward)
        return u

    # ------------------------------------------------------------------ starts

    def start_pose(self, rng: np.random.Generator, layout: Layout | None = None
                   ) -> tuple[float, float, float]:
        """An episode's start pose ``(x, y, heading_deg)`` in ``layout`` (None: the option's):
        the layout's, or (``start="random"``) uniform over the arena and headings, redrawn
        until the robot touches no obstacle and no target is within ``proximity_range`` (so no
        episode starts on a US)."""
        lay = self.layout if layout is None else layout
        if self.start == "layout":
            return tuple(float(v) for v in lay.start)  # type: ignore[return-value]
        from neffer.world.layout import check_robot_pose

        wc = self.world
        w, h = lay.size
        margin = wc.robot_side * math.sqrt(0.5)
        targets = lay.target_array
        for _ in range(_START_TRIES):
            x = float(rng.uniform(margin, w - margin))
            y = float(rng.uniform(margin, h - margin))
            heading = float(rng.uniform(-180.0, 180.0))
            if len(targets) and (np.hypot(targets[:, 0] - x, targets[:, 1] - y)
                                 <= wc.proximity_range).any():
                continue
            try:
                check_robot_pose(lay, x, y, heading, wc.robot_side)
            except ValueError:
                continue
            return x, y, heading
        raise RuntimeError(f"no free start pose found in {_START_TRIES} draws in arena "
                           f"{lay.name!r}")


def draw_layout(options: NavigationOptions, rng: np.random.Generator) -> Layout:
    """A new :func:`~neffer.world.random_layout` of ``options.layout``'s size for
    ``layouts="random"``, its seed drawn from ``rng`` (a seed whose layout cannot be placed
    is passed over)."""
    from neffer.world import TRAINING_LAYOUT_SEEDS, LayoutError, random_layout

    seeds = TRAINING_LAYOUT_SEEDS
    for _ in range(100):
        try:
            return random_layout(int(rng.integers(seeds.start, seeds.stop)),
                                 size=options.layout.size, robot_side=options.world.robot_side)
        except LayoutError:
            continue
    raise RuntimeError(f"{_OWNER}: no random layout of size {options.layout.size} could be "
                       f"placed in 100 seeds")


def _seq(value: Any) -> tuple | None:
    if isinstance(value, (str, bytes, Mapping)):
        return None
    try:
        return tuple(value)
    except TypeError:
        return None


def _short(value: Any, n: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _layout(arena: Any, robot_side: float) -> Layout:
    if isinstance(arena, str):
        names = tuple(arena_names())
        if arena not in names:
            raise ValueError(f"{_OWNER}.arena must be one of {names} or a layout, got {arena!r}")
        return load_arena(arena, robot_side=robot_side)
    if isinstance(arena, (Layout, Mapping)) or hasattr(arena, "keys"):
        try:
            return parse_layout(arena, robot_side=robot_side)
        except ValueError as exc:
            raise ValueError(f"{_OWNER}.arena: {exc}") from exc
    raise ValueError(f"{_OWNER}.arena must be one of {tuple(arena_names())} or a layout, "
                     f"got {_short(arena)}")
