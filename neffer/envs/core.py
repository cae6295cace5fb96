"""B robots of the navigation environment, stepped together: the part of the environment that
both :class:`~neffer.envs.NavigationEnv` (B = 1) and :class:`~neffer.envs.NavigationVectorEnv`
(B = N) run, on the experiment's own loop (:class:`neffer.loop.Loop`).

One environment step of each robot is one iteration of the paper's loop (§2, Fig. 1),
``Loop.step`` with the agent's action passed in:

1. **choose**: where a US is sensed (a contact sensor fired, or the target proximity sensor
   sees a target) and ``reflexes`` is on, the unconditioned response of §2.3 (escape,
   approach) replaces the agent's action; the escape-turn noise comes from the robot's own
   random stream;
2. **act**: one ``WorldBatch.step`` of every robot (pymunk, §2.1);
3. **sense** and **perceive** (``Loop.observe``): all sensors, the CS vector of eq. (1) and,
   for pattern observations, one batched ``settle(net, x0)`` of the afferent map (Fig. 2b,
   §2.2): the observation, which the next step's action is chosen on;
4. **rate**: the task reward (targets found, collisions) and the paper's RF: ``RF(t)`` of
   eq. (2) and ``DRF(t) = RF(t) - RF(t-1)`` of eq. (7), which rates the action just taken;
   the RF learns on the USs (eqs. (3)-(6)) in the loop's next iteration, unless its weights
   are fixed.

Rows that start an episode (``start``; the vector env's autoreset) are placed at their start
pose and the loop forgets their history (``Loop.restart``), so their first DRF is 0. Every
random number of a row comes from its own ``numpy.random.Generator`` (the env's
``np_random``: the start pose, the RF's initial weights, and, at every episode's start, the
seed of its stream of the loop's ``RobotRNG``), so a robot's trajectory does not depend on the
other rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from neffer._rng import RobotRNG
from neffer.envs.options import NavigationOptions
from neffer.learners.reward import RewardFunction
from neffer.loop import Agent, Loop, Modes
from neffer.policies import NO_POLICY
from neffer.reflexes import US_NONE
from neffer.world import Layout, Reading, WorldBatch

__all__ = ["NavigationCore", "Transition"]


@dataclass(frozen=True)
class Transition:
    """What one step (or start) did to the B robots, as numpy arrays with leading B."""

    cs: np.ndarray
    """(B, C) float32: the CS vector of eq. (1) after the action, in [0, 1] (C = 9 for the
    paper's sensors)."""
    pattern: np.ndarray | None
    """(B, N, N) float32: the settled first-layer output in [-1, 1] (None: not observed)."""
    converged: np.ndarray | None
    """(B,) bool: the settle reached its certificate (None without the pattern)."""
    reward: np.ndarray
    """(B,) float64: ``task_reward + drf_weight * drf``."""
    task_reward: np.ndarray
    """(B,) float64: ``target_reward * target_found - collision_penalty * collision``."""
    rf: np.ndarray
    """(B,) float64: RF(t) of eq. (2) of the new reading (weights before this step's update)."""
    drf: np.ndarray
    """(B,) float64: DRF(t) of eq. (7) (0 at the start of an episode)."""
    collision: np.ndarray
    """(B,) bool: aversive US, a contact sensor fired after the action."""
    contact: np.ndarray
    """(B, S) bool: the contact sensors after the action (S = 7 for the paper's)."""
    target_found: np.ndarray
    """(B,) bool: appetitive US, the action found a target."""
    found_target: np.ndarray
    """(B,) int64: its index in the layout's targets, -1 if none."""
    pose: np.ndarray
    """(B, 3) float64: the robot's (x, y, heading_deg) after the action."""
    action: np.ndarray
    """(B, 2) float64: the action applied (after the reflexes, clipped by the world)."""
    us: np.ndarray
    """(B,) int64: the US whose reflex chose the action (``neffer.reflexes`` codes), -1 where
    the agent's action was applied."""

    def info(self, i: int) -> dict[str, object]:
        """Row ``i`` as a single environment's ``info`` (Python scalars, small arrays)."""
        info: dict[str, object] = {
            "pose": self.pose[i], "collision": bool(self.collision[i]),
            "target_found": bool(self.target_found[i]),
            "found_target": int(self.found_target[i]), "contact": self.contact[i],
            "action": self.action[i], "us": int(self.us[i]),
            "task_reward": float(self.task_reward[i]), "rf": float(self.rf[i]),
            "drf": float(self.drf[i])}
        if self.converged is not None:
            info["converged"] = bool(self.converged[i])
        return info

    def infos(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        """All rows as a vector environment's ``info`` (Gymnasium's convention: each key a
        (B, ...) array and ``_key`` the (B,) bool mask of the rows that have it)."""
        arrays = {"pose": self.pose, "collision": self.collision,
                  "target_found": self.target_found, "found_target": self.found_target,
                  "contact": self.contact, "action": self.action, "us": self.us,
                  "task_reward": self.task_reward, "rf": self.rf, "drf": self.drf}
        if self.converged is not None:
            arrays["converged"] = self.converged
        infos: dict[str, np.ndarray] = {}
        for key, value in arrays.items():
            infos[key] = value
            infos[f"_{key}"] = mask.copy()
        return infos

    def observation(self, kind: str, i: int | None = None) -> object:
        """The observation of row ``i`` (None: all rows, batched) for ``observation=kind``."""
        rows = slice(None) if i is None else i
        if kind == "cs":
            return self.cs[rows]
        if kind == "pattern":
            return self.pattern[rows]
        return {"cs": self.cs[rows], "pattern": self.pattern[rows]}


class NavigationCore:
    """B robots in one :class:`~neffer.world.WorldBatch` with the experiment's reflexes,
    RD-CNN and RF, stepped by one :class:`~neffer.loop.Loop` (see the module docstring).
    ``rngs`` arguments are B ``numpy.random.Generator`` streams, one per robot."""

    def __init__(self, options: NavigationOptions, batch_size: int) -> None:
        self.options = options
        self.batch_size = b = int(batch_size)
        self.rf = RewardFunction(batch_size=b, n_cs=len(options.world.cs_names),
                                 **options.reward_kwargs)
        fixed = options.rf_weights is not None
        if fixed:
            with torch.no_grad():
                self.rf.m.copy_(torch.tensor(options.rf_weights, dtype=torch.float64))
        self._learn = torch.full((b,), not fixed, dtype=torch.bool)
        self._drawn = np.full(b, fixed)  # rows whose RF weights are set
        self._off = torch.zeros(b, dtype=torch.bool)
        self._no_policy = torch.full((b,), NO_POLICY, dtype=torch.int64)
        self.agent = Agent(reflexes=options.reflex_rules if options.reflexes else None,
                           net=options.net if options.pattern else None,
                           settle=dict(options.settle), reward=self.rf)
        self.rng = RobotRNG([0] * b)
        self.layout = options.layout
        self.new_world()

    def new_world(self, layout: Layout | None = None) -> None:
        """A fresh WorldBatch (new pymunk spaces: no solver state of earlier episodes) and
        its loop, in ``layout`` (None: the one it has)."""
        if layout is not None:
            self.layout = layout
        self.world = WorldBatch(self.layout, batch_size=self.batch_size,
                                config=self.options.world)
        self.loop = Loop(self.world, self.agent, self.rng)

    @property
    def reading(self) -> Reading:
        """What the robots sense now."""
        return self.loop.observe().reading

    # ------------------------------------------------------------------ episodes

    def start(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
              reseeded: np.ndarray) -> Transition:
        """Start episodes of ``rows`` (B,) bool; ``reseeded`` (B,) bool: rows whose generator was
        just seeded (their online RF weights and their loop stream are drawn afresh). Other
        rows keep their state; the returned transition has all rows (theirs as the world
        stands)."""
        self._place(rows, rngs, reseeded)
        b = self.batch_size
        return self._observe(found=np.zeros(b, dtype=bool),
                             found_target=np.full(b, -1, dtype=np.int64),
                             action=np.zeros((b, 2)), us=np.full(b, US_NONE, dtype=np.int64))

    def _place(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
               reseeded: np.ndarray) -> None:
        opt, world, rf = self.options, self.world, self.rf
        for i in np.flatnonzero(rows):
            rng = rngs[i]
            if opt.rf_weights is None and (reseeded[i] or not self._drawn[i]):
                # the draw of RewardFunction.reset_parameters, from this robot's stream
                u = torch.from_numpy(rng.random(rf.n_cs))
                with torch.no_grad():
                    rf.m[i] = rf.init_range * (2 * u - 1)
                self._drawn[i] = True
            x, y, heading = opt.start_pose(rng, self.layout)
            # every episode's loop stream is seeded from the row's generator: an episode does
            # not depend on how many values the last one drew
            self.rng.reseed(int(i), int(rng.integers(2**63)))
            world.reset(index=int(i))  # the layout's start, all targets enabled
            if opt.start == "random":
                world.place_robot(x, y, heading, index=int(i))
        self.loop.restart(torch.from_numpy(rows))

    # ------------------------------------------------------------------ steps

    def step(self, u: np.ndarray, stepping: np.ndarray,
             rngs: Sequence[np.random.Generator]) -> Transition:
        """One step of the ``stepping`` rows (B,) bool with the agent's world actions ``u``
        (B, 2) float64; the other rows start a new episode (the vector env's autoreset) and
        their transition is their start."""
        go = torch.from_numpy(stepping)
        off = self._off
        modes = Modes(learn_rf=self._learn & go, policy=self._no_policy, learn_mm=off,
                      explore_mm=off)
        it = self.loop.step(modes, action=torch.from_numpy(np.where(stepping[:, None], u, 0.0)))
        restarting = ~stepping
        if restarting.any():
            self._place(restarting, rngs, np.zeros(self.batch_size, dtype=bool))
        us = np.where(stepping, it.us.numpy(), US_NONE)
        return self._observe(found=it.result.found.numpy() & stepping,
                             found_target=np.where(stepping, it.result.found_target.numpy(), -1),
                             action=np.where(stepping[:, None], it.result.action.numpy(), 0.0),
                             us=us)

    def _observe(self, found: np.ndarray, found_target: np.ndarray, action: np.ndarray,
                 us: np.ndarray) -> Transition:
        """Sense and perceive every row (``Loop.observe``) and rate it."""
        opt = self.options
        seen = self.loop.observe()
        reading = seen.reading
        pattern = converged = None
        if seen.settled is not None:
            pattern = seen.settled.pattern.to(torch.float32).numpy()
            converged = seen.settled.converged.numpy()
        y = reading.cs.to(torch.float64)
        rf, drf = self.rf.value(y).numpy(), self.rf.delta(y).numpy()
        col = reading.contact.any(dim=-1).numpy()
        task = opt.target_reward * found - opt.collision_penalty * col
        reward = task + opt.drf_weight * drf if opt.drf_weight else task.copy()
        return Transition(cs=reading.cs.to(torch.float32).numpy(), pattern=pattern,
                          converged=converged, reward=reward, task_reward=task,
                          rf=rf, drf=drf, collision=col, contact=reading.contact.numpy(),
                          target_found=found, found_target=found_target,
                          pose=self.world.poses.numpy(), action=action, us=us)
