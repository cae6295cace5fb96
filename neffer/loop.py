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

Between the blocks an iteration stays in numpy arrays: the loop calls each block's
array-level entry point (``WorldBatch._sense_arrays`` and ``_step_arrays``, which hand over
the arrays their tensors are made of, ``RewardFunction._step_arrays``,
``MotorMap._learn_arrays``, the afferent map's ``_afferent_array``), which the blocks' checked
tensor methods call too, so both give the same numbers; the choice (step 4) runs the
reflexes' and the motor map's compiled code in one call (``neffer._choice_kernel``) where
both have it, else their entry points ``Reflexes._decide`` and ``MotorMap._act_arrays``;
tensors are made for the :class:`Iteration` record. At one robot the checks and conversions
of a dozen tensor calls cost more than the blocks' arithmetic (docs/performance.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from neffer._choice_kernel import choose
from neffer._rng import RobotRNG
from neffer.motor_map import MotorMap
from neffer.perception import RDCNN
from neffer.perception.features import _feature_array, _feature_source, feature_dim
from neffer.reflexes import US_NONE, Reflexes
from neffer.reward import RewardFunction
from neffer.sensing import _afferent_array
from neffer.tuning import BlackBoxTuner, Tuner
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
    feature: str = "output"
    """What the motor map reads of the settled pattern (``neffer.perception.features``)."""
    tuner: Tuner | BlackBoxTuner | None = None
    """Tuning of ``net``'s templates (``cnn=tuned``: gradient steps from its robot's rated
    motor-map actions; ``cnn=blackbox``: Optuna trials scored by the robot's RF), ticked once
    per phase-2 iteration of its robot."""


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

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The four switches as numpy views ``(learn_rf, use_mm, learn_mm, explore_mm)``,
        which share their memory (an in-place change shows), kept while the fields are the
        same tensors on the same memory: a loop run with the same modes reads them without a
        conversion per iteration."""
        tensors = (self.learn_rf, self.use_mm, self.learn_mm, self.explore_mm)
        # the same objects (the cache holds them, so no other can take their ids) on the same
        # memory
        key = (*map(id, tensors), *map(torch.Tensor.data_ptr, tensors))
        hit = self.__dict__.get("_views")
        if hit is not None and hit[0] == key:
            return hit[2]
        views = tuple(t.numpy() for t in tensors)
        self.__dict__["_views"] = (key, tensors, views)
        return views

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


def _and(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """``a & b`` for (B,) bool arrays, and whether any entry is set (for one robot from two
    Python bools: an array op costs more than the decision)."""
    if a.shape[0] == 1:  # a & b is a where a is unset or b is set, else b (both unset)
        if not a[0]:
            return a, False
        return (a, True) if b[0] else (b, False)
    mask = a & b
    return mask, bool(mask.any())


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
        if rng is None and agent.reflexes.turn_noise > 0:
            raise ValueError("Reflexes.turn_noise > 0 needs the loop's random streams: pass "
                             "rng=RobotRNG(seeds)")
        self.world, self.agent, self.rng = world, agent, rng
        self.batch_size = b
        # The loop's own state, as numpy arrays: between the blocks an iteration stays in
        # arrays (each block's array-level entry point, e.g. ``RewardFunction._step_arrays``),
        # and tensors are made for the ``Iteration`` record only.
        n = agent.net.size if agent.net is not None else 0
        width = feature_dim(agent.feature, n) if agent.net is not None else 0
        self.found = np.zeros(b, dtype=np.bool_)
        self._found_t = torch.from_numpy(self.found)
        self.prev_v = np.zeros((b, width))
        self.prev_x0 = torch.zeros(b, 2, n, n, dtype=agent.net.A.dtype if n else torch.float64)
        self.prev_u = np.zeros((b, 2))
        self.prev_winner = np.full(b, -1, dtype=np.int64)
        self.prev_mm = np.zeros(b, dtype=np.bool_)
        # constants of step(), built once (never written to)
        self._none = np.zeros(b, dtype=np.bool_)
        self._no_winner = np.full(b, -1, dtype=np.int64)
        self._half = np.full((b, 2), 0.5)
        self._x0_dtype = self.prev_x0.numpy().dtype  # the net's dtype, for the afferent map
        self._no_noise = np.zeros((0, _N_RANDOM))

    def step(self, modes: Modes | None = None) -> Iteration:
        """One iteration of every robot (see the module docstring)."""
        agent, b = self.agent, self.batch_size
        modes = modes or Modes.fill(b)
        learn_rf, use_mm, learn_mm, explore_mm = modes._arrays()
        noise = self.rng._uniform_array(_N_RANDOM) if self.rng is not None else None
        none = self._none

        # sense
        reading, contact, prox, floats, collision = self.world._sense_arrays()
        found, found_t = self.found, self._found_t

        # perceive
        pattern = settle_time = converged = x0 = res = output = None
        cs = reading.cs.numpy()
        if agent.net is not None:
            x0 = torch.from_numpy(_afferent_array(cs, agent.net.size, self._x0_dtype))
            with torch.no_grad():
                res = agent.net.settle(x0, **agent.settle)
            output = res.output.numpy()  # the pattern and the motor map's feature read it
            pattern, settle_time, converged = (torch.from_numpy(output[:, 0]), res.time,
                                               res.converged)

        # learn: the RF from the USs, the motor map from DRF
        rf = drf = mm_views = None
        rf_updated, mm_updated = none, none
        if agent.reward is not None:  # DRF is 0 where there is no previous reading
            rf, drf, rf_updated = agent.reward._step_arrays(cs, collision, found, learn_rf)
            if agent.motor_map is not None:
                active, any_active = _and(learn_mm, self.prev_mm)
                if any_active:
                    mm_views = agent.motor_map._views()  # for the choice too
                    mm_updated = agent.motor_map._learn_arrays(
                        self.prev_v, self.prev_u, self.prev_winner, drf, active, mm_views)
                    tuner = agent.tuner
                    if tuner is not None and active[tuner.robot]:
                        r = slice(tuner.robot, tuner.robot + 1)
                        tuner.record(self.prev_x0[r], torch.from_numpy(self.prev_u[r]),
                                     torch.from_numpy(drf[r]))

        # choose: reflexes override; else explore, or the motor map where it is on
        action, us, used_mm, winner, v = self._choose(contact, prox, floats[:, 7], floats[:, 8],
                                                      res, output, noise, use_mm, explore_mm,
                                                      mm_views)

        # act
        result, self.found = self.world._step_arrays(action)  # found: a fresh array
        self._found_t = result.found  # its tensor, the next Iteration's
        self.prev_mm = used_mm
        if v is not None:
            self.prev_v, self.prev_u, self.prev_winner = v, action.copy(), winner
            if agent.tuner is not None:
                self.prev_x0 = x0
        rf_t = None if rf is None else torch.from_numpy(rf)
        if agent.tuner is not None and learn_mm[agent.tuner.robot]:
            agent.tuner.tick(agent.motor_map, rf_t)
        return Iteration(reading=reading, pattern=pattern, settle_time=settle_time,
                         converged=converged, rf=rf_t,
                         drf=None if drf is None else torch.from_numpy(drf),
                         rf_updated=torch.from_numpy(rf_updated),
                         mm_updated=torch.from_numpy(mm_updated),
                         collision=torch.from_numpy(collision), found=found_t,
                         us=torch.from_numpy(us), used_mm=torch.from_numpy(used_mm),
                         winner=torch.from_numpy(winner), action=torch.from_numpy(action),
                         result=result)

    def _choose(self, contact: np.ndarray, prox: np.ndarray, t_dist: np.ndarray,
                t_or: np.ndarray, res: Any, output: np.ndarray | None,
                noise: np.ndarray | None, use_mm: np.ndarray, explore_mm: np.ndarray,
                mm_views: tuple[np.ndarray, ...] | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Step 4 of an iteration: every robot's reflex action and US code, replaced by the
        motor map's action where ``use_mm`` is set and no US is sensed (with its exploration
        noise where ``explore_mm`` is set). The reading: ``contact`` (B, 7), ``prox``, the
        target distance and orientation (B,); ``res`` the settle and ``output`` the numpy
        view of its output; ``noise`` (B, 3) the iteration's uniforms; ``mm_views`` the motor
        map's buffer views where the step has looked them up.

        Returns (action (B, 2), us (B,) int64, used_mm (B,) bool, winner (B,) int64, -1
        where the motor map did not act, and v (B, feature_dim) float64, its input, or None
        where no robot used it). Where both blocks run their compiled code and the feature
        is a selection of the settle's tensors, one compiled call does it
        (``_choice_kernel.choose``); else the blocks' array entry points, with the same
        numbers."""
        agent, b = self.agent, self.batch_size
        reflexes, mm = agent.reflexes, agent.motor_map
        turn = None if reflexes.turn_noise == 0 else noise[:, 0]
        views = mm_views if mm_views is not None or mm is None else mm._views()
        source = (_feature_source(res, agent.feature, output)
                  if views is not None and self._compiled_choice else None)
        operands = None if source is None else reflexes._operands(turn)
        if operands is not None:
            action, us = np.empty((b, 2)), np.empty(b, np.int64)
            winner, used_mm = np.empty(b, np.int64), np.empty(b, np.bool_)
            v = np.empty((b, source[1]))
            any_mm = choose(contact, prox, t_dist, t_or, operands, use_mm, explore_mm,
                            self._no_noise if noise is None else noise, *source,
                            mm._act_operands(views), action, us, winner, used_mm, v)
            return action, us, used_mm, winner, v if any_mm else None
        action, us = reflexes._decide(contact, prox, t_dist, t_or, turn)
        used_mm, any_mm = _and(use_mm, us == US_NONE)
        if mm is None or not any_mm:
            return action, us, used_mm, self._no_winner, None
        v = _feature_array(res, agent.feature)
        # noise 0.5 is xi = 0: the greedy action where exploration is off
        if noise is None:
            mm_noise = self._half
        elif b == 1:  # one robot: a Python decision instead of a select
            mm_noise = noise[:, 1:3] if explore_mm[0] else self._half
        else:
            mm_noise = np.where(explore_mm[:, None], noise[:, 1:3], 0.5)
        mm_action, mm_winner = mm._act_arrays(v, mm_noise)
        if b == 1:  # used_mm is set (any_mm): the motor map's action and winner
            return mm_action, us, used_mm, mm_winner, v
        return (np.where(used_mm[:, None], mm_action, action), us, used_mm,
                np.where(used_mm, mm_winner, self._no_winner), v)

    _compiled_choice = True
    """Whether :meth:`_choose` may make the choice in one compiled call; False has it call the
    blocks' entry points (for the test that compares the two and the benchmark that times the
    reflexes and the motor map apart)."""

    _STATE = ("found", "prev_v", "prev_u", "prev_winner", "prev_mm")
    """The loop's links between iterations kept as arrays (``prev_x0`` is a tensor)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit: the loop's links between iterations,
        the world, the learners and the random streams."""
        state: dict[str, Any] = {k: torch.from_numpy(getattr(self, k).copy())
                                 for k in self._STATE}
        state["prev_x0"] = self.prev_x0.clone()
        state["world"] = self.world.state_dict()
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:  # copies: the buffers are updated in place
                state[name] = {k: v.clone() for k, v in module.state_dict().items()}
        if self.agent.tuner is not None:
            state["tuner"] = self.agent.tuner.checkpoint()
        if self.rng is not None:
            state["rng"] = self.rng.get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (the world's pymunk space is rebuilt)."""
        for k in self._STATE:
            setattr(self, k, state[k].numpy().copy())
        self._found_t = torch.from_numpy(self.found)
        self.prev_x0 = state["prev_x0"].clone()
        self.world.load_state_dict(state["world"])
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:
                module.load_state_dict(state[name])
        if self.agent.tuner is not None:
            self.agent.tuner.restore(state["tuner"])
        if self.rng is not None:
            self.rng.set_state(state["rng"])

