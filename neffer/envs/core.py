"""B robots of the navigation environment, stepped together: the part of the environment that
both :class:`~neffer.envs.NavigationEnv` (B = 1) and :class:`~neffer.envs.NavigationVectorEnv`
(B = N) run, so that the two compute the same things in the same way.

One environment step of each robot is one iteration of the paper's loop (§2, Fig. 1; as in
``neffer.loop.Loop``):

1. **choose**: where a US was sensed after the previous action (a contact sensor fired, or the
   target proximity sensor sees a target) and ``reflexes`` is on, the unconditioned response of
   §2.3 (escape, approach) replaces the agent's action; the escape-turn noise comes from the
   robot's own seeded generator;
2. **act**: one ``WorldBatch.step`` of every robot (pymunk, §2.1);
3. **sense**: all sensors, the CS vector of eq. (1) (``WorldBatch.sense``);
4. **perceive** (pattern observations): the CS vector sets the RD-CNN's first layer through the
   afferent map (Fig. 2b) and one batched ``RDCNN.settle`` gives every robot's Turing pattern
   (§2.2);
5. **rate**: the task reward (targets found, collisions) and the paper's RF: ``RF(t)`` of
   eq. (2) and ``DRF(t) = RF(t) - RF(t-1)`` of eq. (7), which rates the action just taken;
   the RF learns on the USs (eqs. (3)-(6)) unless its weights are fixed.

Rows that start an episode (``start``; the vector env's autoreset) are placed at their start
pose and their RF history is forgotten, so their first DRF is 0. Every random number comes from
the robot's own ``numpy.random.Generator`` (the env's ``np_random``), so a robot's trajectory
does not depend on the other rows' random draws.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from neffer.envs.options import NavigationOptions
from neffer.reflexes import US_NONE
from neffer.reward import N_CS, RewardFunction
from neffer.sensing import afferent_map
from neffer.world import Reading, WorldBatch

__all__ = ["NavigationCore", "Transition"]


@dataclass(frozen=True)
class Transition:
    """What one step (or start) did to the B robots, as numpy arrays with leading B."""

    cs: np.ndarray
    """(B, 9) float32: the CS vector of eq. (1) after the action, in [0, 1]."""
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
    """(B, 7) bool: the contact sensors after the action."""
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
    RD-CNN and RF (see the module docstring). ``rngs`` arguments are B
    ``numpy.random.Generator`` streams, one per robot."""

    def __init__(self, options: NavigationOptions, batch_size: int) -> None:
        self.options = options
        self.batch_size = b = int(batch_size)
        self.world = self._new_world()
        self.rf = RewardFunction(batch_size=b, **options.reward_kwargs)
        fixed = options.rf_weights is not None
        if fixed:
            with torch.no_grad():
                self.rf.m.copy_(torch.tensor(options.rf_weights, dtype=torch.float64))
        self._learn = torch.full((b,), not fixed, dtype=torch.bool)
        self._drawn = np.full(b, fixed)  # rows whose RF weights are set
        self.reading: Reading | None = None
        self._all = np.ones(b, dtype=bool)

    def _new_world(self) -> WorldBatch:
        opt = self.options
        return WorldBatch(opt.layout, batch_size=self.batch_size, config=opt.world)

    def new_world(self) -> None:
        """A fresh WorldBatch (a new pymunk space: no solver state of earlier episodes)."""
        self.world = self._new_world()

    # ------------------------------------------------------------------ episodes

    def start(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
              reseeded: np.ndarray) -> Transition:
        """Start episodes of ``rows`` (B,) bool; ``reseeded`` (B,) bool: rows whose generator was
        just seeded (their online RF weights are drawn afresh). Other rows keep their state; the
        returned transition has all rows (theirs as the world stands)."""
        self._place(rows, rngs, reseeded)
        b = self.batch_size
        return self._observe(found=np.zeros(b, dtype=bool),
                             found_target=np.full(b, -1, dtype=np.int64),
                             action=np.zeros((b, 2)), us=np.full(b, US_NONE, dtype=np.int64),
                             observed=rows)

    def _place(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
               reseeded: np.ndarray) -> None:
        opt, world, rf = self.options, self.world, self.rf
        idx = np.flatnonzero(rows)
        every = len(idx) == self.batch_size
        if every:
            world.reset()  # every robot at the layout's start, all targets enabled
        for i in idx:
            rng = rngs[i]
            if opt.rf_weights is None and (reseeded[i] or not self._drawn[i]):
                # the draw of RewardFunction.reset_parameters, from this robot's stream
                u = torch.from_numpy(rng.random(N_CS))
                with torch.no_grad():
                    rf.m[i] = rf.init_range * (2 * u - 1)
                self._drawn[i] = True
            x, y, heading = opt.start_pose(rng)
            if not every or opt.start == "random":
                world.place_robot(x, y, heading, index=int(i))
            if not every:
                _enable_targets(world, int(i))
        rf.reset_state(torch.from_numpy(rows))

    # ------------------------------------------------------------------ steps

    def step(self, u: np.ndarray, stepping: np.ndarray,
             rngs: Sequence[np.random.Generator]) -> Transition:
        """One step of the ``stepping`` rows (B,) bool with the agent's world actions ``u``
        (B, 2) float64; the other rows start a new episode (the vector env's autoreset) and
        their transition is their start."""
        action, us = self._choose(u, stepping, rngs)
        result = self.world.step(action)
        restarting = ~stepping
        if restarting.any():
            self._place(restarting, rngs, np.zeros(self.batch_size, dtype=bool))
        found = result.found.numpy() & stepping
        return self._observe(found=found,
                             found_target=np.where(stepping, result.found_target.numpy(), -1),
                             action=result.action.numpy(), us=us, observed=self._all)

    def _choose(self, u: np.ndarray, stepping: np.ndarray,
                rngs: Sequence[np.random.Generator]) -> tuple[torch.Tensor, np.ndarray]:
        """The actions applied (B, 2) float64: the reflex where a US is sensed (``reflexes``),
        else the agent's; zero for the rows not stepping. And the US codes (B,) int64."""
        b = self.batch_size
        if not self.options.reflexes:
            action = torch.from_numpy(np.where(stepping[:, None], u, 0.0))
            return action, np.full(b, US_NONE, dtype=np.int64)
        # one uniform per stepping robot and step, used or not: the streams advance alike
        noise = np.full(b, 0.5)
        for i in np.flatnonzero(stepping):
            noise[i] = rngs[i].random()
        reflex = self.options.reflex_rules(self.reading, noise=torch.from_numpy(noise))
        us = reflex.us.numpy().copy()
        us[~stepping] = US_NONE
        use = (us != US_NONE)[:, None]
        action = np.where(use, reflex.action.numpy(), np.where(stepping[:, None], u, 0.0))
        return torch.from_numpy(action), us

    def _observe(self, found: np.ndarray, found_target: np.ndarray, action: np.ndarray,
                 us: np.ndarray, observed: np.ndarray) -> Transition:
        """Sense, perceive and rate every row; the RF steps on the ``observed`` rows only."""
        opt = self.options
        reading = self.world.sense()
        self.reading = reading
        cs = reading.cs
        collision = reading.contact.any(dim=-1)
        pattern = converged = None
        if opt.pattern:
            net = opt.net
            x0 = afferent_map(cs, size=net.size, dtype=net.A.dtype)
            with torch.no_grad():
                res = net.settle(x0, **opt.settle)
            pattern = res.pattern.to(torch.float32).numpy()
            converged = res.converged.numpy()
        found_t = torch.from_numpy(found)
        y = cs.to(torch.float64)
        if observed.all():
            rf, drf, _ = self.rf.step(y, collision, found_t, active=self._learn)
        else:  # a partial reset: the other rows' RF must not observe (their state is kept)
            keep = {k: v.clone() for k, v in self.rf.state_dict().items()}
            rf, drf, _ = self.rf.step(y, collision, found_t, active=self._learn)
            rows = torch.from_numpy(~observed)
            with torch.no_grad():
                for k, v in self.rf.state_dict().items():
                    v[rows] = keep[k][rows]
        col = collision.numpy()
        task = opt.target_reward * found - opt.collision_penalty * col
        rf_np, drf_np = rf.numpy(), drf.numpy()
        reward = task + opt.drf_weight * drf_np if opt.drf_weight else task.copy()
        return Transition(cs=cs.to(torch.float32).numpy(), pattern=pattern,
                          converged=converged, reward=reward, task_reward=task,
                          rf=rf_np, drf=drf_np, collision=col, contact=reading.contact.numpy(),
                          target_found=found, found_target=found_target,
                          pose=self.world.poses.numpy(), action=action, us=us)


def _enable_targets(world: WorldBatch, i: int) -> None:
    """Enable every target of world ``i`` (its episode starts), leaving the others alone.

    ``WorldBatch`` has no public per-world reset (``reset()`` resets every world, and
    ``load_state_dict`` rebuilds the shared pymunk space, which would change the other worlds'
    solver state), so this sets the target mask ``reset()`` sets, for one row."""
    world._enabled[i] = world._geom.target_valid[i]
