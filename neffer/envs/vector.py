"""``neffer/Navigation-v0`` vectorised: N robots in one :class:`~neffer.world.WorldBatch`,
stepped with one world call, sensed with one call and their patterns settled in one batched
``settle(net, x0)`` per step (paper §2, Fig. 1: the loop of ``neffer.loop.Loop`` runs B robots in
lockstep the same way).

:class:`NavigationVectorEnv` is a Gymnasium 1.x ``VectorEnv`` (``gymnasium.make_vec(
"neffer/Navigation-v0", num_envs=N)`` builds it) with the single environment's options and
spaces, batched. Row i behaves as ``NavigationEnv`` seeded with ``seed + i`` under
``SyncVectorEnv`` (next-step autoreset, ``TimeLimit`` truncation after ``max_episode_steps``):
each row has its own seeded generator and the per-robot computations are the same, row by
row. What the rows share is the pymunk space, whose physics substeps are set by the largest
action in the batch; ``docs/envs.md`` says what that changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from neffer._checks import check_int
from neffer.envs.core import NavigationCore, Transition
from neffer.envs.options import DEFAULT_MAX_EPISODE_STEPS, NavigationOptions

__all__ = ["NavigationVectorEnv"]


class NavigationVectorEnv(VectorEnv):
    """N robots of the navigation task in lockstep; keyword arguments are
    :class:`~neffer.envs.NavigationOptions` fields.

    ``reset(seed=s)`` seeds row i with ``s + i`` (or a list of N seeds) and, when every row is
    seeded, builds a fresh pymunk space; ``options={"reset_mask": (N,) bool}`` resets some rows
    only. ``step(actions)`` takes (N, 2) (Box actions) or (N,) ints (discrete) and returns
    observations (N, ...) (a dict of them for ``observation="both"``), rewards (N,) float64,
    terminations (always False), truncations (after ``max_episode_steps`` steps of an episode)
    and infos in Gymnasium's vector convention (each key (N, ...) with its ``_key`` mask). A
    row that was truncated is reset at its next step (next-step autoreset): that step ignores
    its action and returns its first observation with reward 0.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None =
                 DEFAULT_MAX_EPISODE_STEPS, **options: Any) -> None:
        self.num_envs = check_int("NavigationVectorEnv", "num_envs", num_envs, 1)
        if max_episode_steps is not None:
            max_episode_steps = check_int("NavigationVectorEnv", "max_episode_steps",
                                          max_episode_steps, 1)
        self.max_episode_steps = max_episode_steps
        self.options = NavigationOptions.from_kwargs(**options)
        if self.options.layouts != "fixed":
            raise ValueError(f"NavigationVectorEnv.layouts must be 'fixed' (its rows share one "
                             f"world and one layout), got {self.options.layouts!r}; for a new "
                             f"layout per episode use NavigationEnv rows (gymnasium's "
                             f"SyncVectorEnv, stable-baselines3's DummyVecEnv)")
        self.single_observation_space = self.options.observation_space()
        self.single_action_space = self.options.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self.core = NavigationCore(self.options, self.num_envs)
        n = self.num_envs
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._started = False
        self._all = np.ones(n, dtype=bool)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start episodes of every row (or of ``options["reset_mask"]``'s). ``seed``: None
        (keep the rows' generators; unseeded ones get fresh entropy), an int (row i gets
        ``seed + i``) or a list of N ints or Nones."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"NavigationVectorEnv.reset: seed must be None, an int or a "
                                 f"list of {n} seeds, got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"NavigationVectorEnv.reset: options takes only 'reset_mask', got "
                             f"{sorted(options)}")
        if mask is None:
            mask = self._all.copy()
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"NavigationVectorEnv.reset: options['reset_mask'] must be a "
                                 f"({n},) bool array with at least one True, got {mask!r}")
        if not self._started and not mask.all():
            raise ValueError("NavigationVectorEnv.reset: the first reset must reset every row")
        reseeded = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
                reseeded[i] = seeds[i] is not None
        if mask.all() and reseeded.all():
            self.core.new_world()  # as NavigationEnv.reset(seed=...): a fresh pymunk space
        t = self.core.start(mask, self._rngs, reseeded)
        self._elapsed[mask] = 0
        self._autoreset[mask] = False
        self._started = True
        return t.observation(self.options.observation), t.infos(mask)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """One step of every row (the rows truncated at the last step start a new episode)."""
        if not self._started:
            raise RuntimeError("NavigationVectorEnv.step: call reset() first")
        n = self.num_envs
        u = self.options.world_actions(actions, n)
        stepping = ~self._autoreset
        t: Transition = self.core.step(u, stepping, self._rngs)
        rewards = np.where(stepping, t.reward, 0.0)
        self._elapsed = np.where(stepping, self._elapsed + 1, 0)
        terminations = np.zeros(n, dtype=bool)
        truncations = (stepping & (self._elapsed >= self.max_episode_steps)
                       if self.max_episode_steps is not None else np.zeros(n, dtype=bool))
        self._autoreset = terminations | truncations
        return (t.observation(self.options.observation), rewards, terminations, truncations,
                t.infos(self._all))

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""
