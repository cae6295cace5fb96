"""The sensing-perception-action loop (paper §2, Fig. 1): one iteration of B robots in lockstep.

One *iteration* (§2: "the set of operations leading to a single robot action"):

1. **sense**: all sensors of all robots (``WorldBatch.sense``): the CSs scaled by eq. (1), the
   contact sensors and the target proximity sensor (the USs);
2. **perceive**: the CSs set the RD-CNN's first layer through the afferent map (Fig. 2b) and
   one batched settle gives every robot's Turing pattern;
3. **learn**: the RF observes the new CSs (eq. (3)) and, where a US was sensed, updates its
   weights (eqs. (4)-(6)); DRF (eq. (7)) = RF(t) - RF(t-1), with the current weights, rates
   the robot's previous action, and the motor map learns from it where that action was its
   own and DRF passed its gate (§2.3);
4. **choose**: a reflex (UR) wherever a US is sensed; otherwise the explorative forward move,
   or, where the motor map is on, its winner neuron's action plus exploration noise;
5. **act**: one ``WorldBatch.step``; a target found is an appetitive US of the next iteration.

Per-robot switches (:class:`Modes`) say which robots learn the RF, use and learn the motor map
and explore with it, so the two phases of the protocol, the frozen evaluation and the
reflex-only control robot are the same loop (``neffer.protocol``). All random numbers come
from one stream per robot (``RobotRNG``). The loop has no Python loop over robots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from neffer._rng import RobotRNG
from neffer.motor_map import MotorMap
from neffer.perception import RDCNN
from neffer.reflexes import US_NONE, Reflexes
from neffer.reward import RewardFunction
from neffer.sensing import afferent_map
from neffer.world import Reading, StepResult, WorldBatch

__all__ = ["Agent", "Iteration", "Loop", "Modes"]

_N_RANDOM = 3  # uniforms per robot and iteration: escape-turn noise, motor-map noise (2)


@dataclass
class Agent:
    """What decides and learns: the reflexes (always), the RD-CNN with its settle options, the
    reward function and the motor map. Without ``net``, ``reward`` and ``motor_map`` it is the
    reflex-only robot of phase 1 (the pictures and the world benchmark use it so)."""

    reflexes: Reflexes
    net: RDCNN | None = None
    settle: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``RDCNN.settle``."""
    reward: RewardFunction | None = None
    motor_map: MotorMap | None = None


@dataclass
class Modes:
    """Per-robot switches, each (B,) bool."""

    learn_rf: torch.Tensor
    """Update the RF weights on USs (phase 1, phase 2, control)."""
    use_mm: torch.Tensor
    """Act by the motor map when no US is sensed (phase 2, evaluation)."""
    learn_mm: torch.Tensor
    """Update the motor map where DRF passes its gate (phase 2)."""
    explore_mm: torch.Tensor
    """Add the motor map's exploration noise to its actions (phase 2)."""

    @classmethod
    def fill(cls, batch_size: int, *, learn_rf: bool = False, use_mm: bool = False,
             learn_mm: bool = False, explore_mm: bool = False) -> Modes:
        """The same switches for every robot."""
        def full(v: bool) -> torch.Tensor:
            return torch.full((batch_size,), v, dtype=torch.bool)
        return cls(full(learn_rf), full(use_mm), full(learn_mm), full(explore_mm))


@dataclass
class Iteration:
    """What one iteration did, all batched over B robots."""

    reading: Reading
    """The sensors at the start of the iteration."""
    pattern: torch.Tensor | None
    """(B, N, N) settled first-layer output (None without a net)."""
    settle_time: torch.Tensor | None
    """(B,) CNN time to the settle certificate."""
    converged: torch.Tensor | None
    """(B,) bool."""
    rf: torch.Tensor | None
    """(B,) RF(t), eq. (2), with the weights before this iteration's update."""
    drf: torch.Tensor | None
    """(B,) DRF(t) = RF(t) - RF(t-1), eq. (7), both with those weights (0 at the start)."""
    rf_updated: torch.Tensor
    """(B,) bool: the RF weights were updated on a US (eqs. (4)-(6))."""
    mm_updated: torch.Tensor
    """(B,) bool: the motor map learned from the previous action."""
    collision: torch.Tensor
    """(B,) bool: aversive US, a contact sensor fired (after the previous action)."""
    found: torch.Tensor
    """(B,) bool: appetitive US, the previous action found a target."""
    us: torch.Tensor
    """(B,) int64 reflex code (``neffer.reflexes``): -1 none, 0..6 escape, 7 approach."""
    used_mm: torch.Tensor
    """(B,) bool: the action came from the motor map."""
    winner: torch.Tensor
    """(B,) int64 winner neuron of the motor map (-1 where it did not act)."""
    action: torch.Tensor
    """(B, 2) the action chosen (turn_deg, forward_px)."""
    result: StepResult
    """What the action did (contacts, target found, new poses)."""


class Loop:
    """B robots in lockstep: ``Loop(world, agent, rng).step(modes)`` runs one iteration.

    The loop's own state is what links one iteration to the next: the target found by the
    last action (a US of the next reading) and the motor map's last input, action and winner
    (rated by the next DRF). ``state_dict``/``load_state_dict`` checkpoint it together with
    the world, the learners and the random streams.
    """

    def __init__(self, world: WorldBatch, agent: Agent, rng: RobotRNG | None = None) -> None:
        b = world.batch_size
        if rng is not None and len(rng) != b:
            raise ValueError(f"rng has {len(rng)} streams for a batch of {b} robots")
        if agent.motor_map is not None and (agent.net is None or agent.reward is None):
            raise ValueError("Agent.motor_map needs Agent.net (its input) and Agent.reward "
                             "(DRF gates its learning)")
        for name in ("reward", "motor_map"):
            module = getattr(agent, name)
            if module is not None and module.batch_size != b:
                raise ValueError(f"Agent.{name} is built for {module.batch_size} robots, the "
                                 f"world has {b}")
        self.world, self.agent, self.rng = world, agent, rng
        self.batch_size = b
        self.found = torch.zeros(b, dtype=torch.bool)
        n = agent.net.size if agent.net is not None else 0
        self.prev_v = torch.zeros(b, n * n, dtype=torch.float64)
        self.prev_u = torch.zeros(b, 2, dtype=torch.float64)
        self.prev_winner = torch.full((b,), -1, dtype=torch.int64)
        self.prev_mm = torch.zeros(b, dtype=torch.bool)
        # constants of step(), built once (never written to)
        self._none = torch.zeros(b, dtype=torch.bool)
        self._no_winner = torch.full((b,), -1, dtype=torch.int64)

    def step(self, modes: Modes | None = None) -> Iteration:
        """One iteration of every robot (see the module docstring)."""
        agent, b = self.agent, self.batch_size
        modes = modes or Modes.fill(b)
        noise = self.rng.uniform(_N_RANDOM) if self.rng is not None else None
        none = self._none

        # sense
        reading = self.world.sense()
        y = reading.cs.to(torch.float64)
        collision = reading.contact.any(dim=-1)
        found = self.found

        # perceive
        pattern = settle_time = converged = None
        if agent.net is not None:
            with torch.no_grad():
                res = agent.net.settle(afferent_map(y.to(agent.net.A.dtype),
                                                    size=agent.net.size), **agent.settle)
            pattern, settle_time, converged = res.pattern, res.time, res.converged

        # learn: the RF from the USs, the motor map from DRF
        rf = drf = None
        rf_updated, mm_updated = none, none
        if agent.reward is not None:
            rf_m = agent.reward
            rf = rf_m.value(y)
            drf = rf_m.delta(y)  # 0 where there is no previous reading
            rf_m.observe(y)
            rf_updated = rf_m.learn(collision, found, active=modes.learn_rf)
            if agent.motor_map is not None:
                active = modes.learn_mm & self.prev_mm
                if bool(active.any()):
                    mm_updated = agent.motor_map.learn(self.prev_v, self.prev_u,
                                                       self.prev_winner, drf, active=active)

        # choose: reflexes override; else explore, or the motor map where it is on
        reflex = agent.reflexes(reading, noise=None if noise is None else noise[:, 0])
        action, us = reflex.action, reflex.us
        used_mm = modes.use_mm & (us == US_NONE)
        winner = self._no_winner
        v = None
        if agent.motor_map is not None and bool(used_mm.any()):
            v = pattern.reshape(b, -1).to(torch.float64)
            # noise 0.5 is xi = 0: the greedy action where exploration is off
            mm_noise = torch.full((b, 2), 0.5, dtype=torch.float64) if noise is None else \
                torch.where(modes.explore_mm[:, None], noise[:, 1:3], 0.5)
            mm_action, mm_winner = agent.motor_map.act(v, noise=mm_noise, explore=True)
            action = torch.where(used_mm[:, None], mm_action, action)
            winner = torch.where(used_mm, mm_winner, winner)

        # act
        result = self.world.step(action)
        self.found = result.found.clone()
        self.prev_mm = used_mm
        if v is not None:
            self.prev_v, self.prev_u, self.prev_winner = v, action.clone(), winner
        return Iteration(reading=reading, pattern=pattern, settle_time=settle_time,
                         converged=converged, rf=rf, drf=drf, rf_updated=rf_updated,
                         mm_updated=mm_updated, collision=collision, found=found, us=us,
                         used_mm=used_mm, winner=winner, action=action, result=result)

    _STATE = ("found", "prev_v", "prev_u", "prev_winner", "prev_mm")

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit: the loop's links between iterations,
        the world, the learners and the random streams."""
        state: dict[str, Any] = {k: getattr(self, k).clone() for k in self._STATE}
        state["world"] = self.world.state_dict()
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:  # copies: the buffers are updated in place
                state[name] = {k: v.clone() for k, v in module.state_dict().items()}
        if self.rng is not None:
            state["rng"] = self.rng.get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (the world's pymunk space is rebuilt)."""
        for k in self._STATE:
            setattr(self, k, state[k].clone())
        self.world.load_state_dict(state["world"])
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:
                module.load_state_dict(state[name])
        if self.rng is not None:
            self.rng.set_state(state["rng"])

