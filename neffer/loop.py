"""The sensing-perception-action loop (paper §2, Fig. 1): one iteration of B robots in lockstep.

One *iteration* (§2: "the set of operations leading to a single robot action"):

1. **sense**: all sensors of all robots (``WorldBatch.sense``): the CSs scaled by eq. (1), the
   contact sensors and the target proximity sensor (the USs);
2. **perceive**: the CSs set the RD-CNN's first layer through the afferent map (Fig. 2b) and
   one batched settle gives every robot's Turing pattern; the agent's encoder
   (``neffer.perception.encoders``) says what of it the motor map reads (the paper's: the
   settled pattern; a code without the dynamics runs no settle);
3. **learn**: the RF observes the new CSs (eq. (3)) and, where a US was sensed, updates its
   weights (eqs. (4)-(6)); DRF (eq. (7)) = RF(t) - RF(t-1), with the current weights, rates
   the robot's previous action, and the motor map learns from it where that action was its
   own and DRF passed its gate (§2.3);
4. **choose**: a reflex (UR) wherever a US is sensed; elsewhere the robot's policy
   (``neffer.policies``: the motor map, the hand-designed controller, a module of one's own),
   named per robot by ``Modes.policy``, or, for a robot without one, the explorative forward
   move; or an action given by the caller (an agent of the Gymnasium environment);
5. **act**: one ``WorldBatch.step``; a target found is an appetitive US of the next iteration.

Per-robot switches (:class:`Modes`) say which robots learn the RF, which policy acts for each,
which learn the motor map and explore with it, so the two phases of the protocol, the frozen
evaluation, the reflex-only control and the hand-designed robot are the same loop
(``neffer.protocol``). All random numbers come from one stream per robot (``RobotRNG``). Every
block runs on tensors of the whole batch; the loop has no Python loop over robots. What an
iteration did is its :class:`Iteration` record, which observers (the tuners, the protocol's
records) read.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import torch

from neffer._rng import RobotRNG
from neffer.designed import DesignedController
from neffer.learners.motor_map import MotorMap
from neffer.learners.reward import RewardFunction
from neffer.navigation import FRONT, Navigation
from neffer.perception import RDCNN, Settled, TemplateBank
from neffer.perception.encoders import Encoder
from neffer.perception.settle import settle
from neffer.policies import (
    NO_POLICY,
    DesignedPolicy,
    MotorMapPolicy,
    Observation,
    Policy,
    ScriptedPolicy,
)
from neffer.reflexes import US_NONE, Reflexes
from neffer.sensing import afferent_map
from neffer.world import Reading, StepResult, WorldBatch
from neffer.world.sensors import role_members

__all__ = ["Agent", "Iteration", "Loop", "Modes", "Perception"]

N_RANDOM = 3
"""Uniforms per robot and iteration: the escape-turn noise and the motor map's noise (2)."""

APPETITIVE = {
    "found": lambda reading, found: found,
    "proximity": lambda reading, found: reading.target_proximity,
}
"""The signal the RF learns from as its appetitive US, by ``RewardFunction.appetitive``
(``neffer.learners.reward.APPETITIVE_US``): the find of the previous action, or the proximity
sensor of this iteration's reading."""


@dataclass
class Agent:
    """What decides and learns: the reflexes, the RD-CNN with its settle options, the reward
    function and the motor map. Without ``net``, ``reward`` and ``motor_map`` it is the
    reflex-only robot of phase 1 (the pictures and the world benchmark use it so); without
    ``reflexes`` (the environment's ``reflexes=False``) every action is the caller's.

    ``tuner`` tunes ``net``'s templates (``cnn=tuned``, ``cnn=blackbox``); the loop never
    calls it: the protocol hands it each :class:`Iteration` (``Tuner.observe``)."""

    reflexes: Reflexes | None
    net: RDCNN | TemplateBank | None = None
    """The RD-CNN every robot perceives with, or a bank of them indexed by robot (a batch of
    robots with templates of their own: the candidates of ``cnn=evolved``)."""
    settle: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``settle(net, x0)``."""
    reward: RewardFunction | None = None
    motor_map: MotorMap | None = None
    feature: str = "output"
    """What the motor map reads of the settled pattern (``neffer.perception.features``)."""
    encoder: Encoder = field(default_factory=Encoder)
    """The code the motor map reads (``neffer.perception.encoders``): the settled pattern's
    ``feature`` (``turing``, the paper's), or a code that needs no settle (then the loop runs
    none, and the iterations have no pattern)."""
    tuner: Any = None
    """A :class:`~neffer.tuning.Tuner` or :class:`~neffer.tuning.BlackBoxTuner`, or None."""
    navigation: Navigation = field(default_factory=Navigation)
    """Where and how the motor map acts, and the afferent map's mode (``Navigation.paper()``
    for the paper's reading)."""
    designed: DesignedController | None = None
    """The hand-designed controller (the policy ``"designed"``)."""
    policies: dict[str, Policy] = field(default_factory=dict)
    """What acts where no reflex fires, by name; ``Modes.policy`` indexes them in order.
    Given empty, ``"motor_map"`` (a :class:`~neffer.policies.MotorMapPolicy` of
    ``motor_map`` and ``navigation``), ``"scripted"`` (a :class:`~neffer.policies.
    ScriptedPolicy`, only where ``navigation.policy`` names it) and ``"designed"`` (of
    ``designed``) are put in, for the parts the agent has."""

    def __post_init__(self) -> None:
        if not self.policies:
            forward = self.reflexes.explore_forward if self.reflexes is not None else None
            if self.motor_map is not None:
                self.policies["motor_map"] = MotorMapPolicy(self.motor_map, self.navigation,
                                                            forward)
            if self.navigation.policy == "scripted":
                if forward is None:
                    raise ValueError("Agent: navigation.policy='scripted' steps the reflexes' "
                                     "explorative forward step: the agent needs reflexes")
                self.policies["scripted"] = ScriptedPolicy(self.navigation.scripted_turn,
                                                           forward, self.navigation)
            if self.designed is not None:
                self.policies["designed"] = DesignedPolicy(self.designed)
        for name, policy in self.policies.items():
            if not isinstance(policy, Policy):
                raise ValueError(f"Agent.policies[{name!r}] must be a neffer.policies.Policy, "
                                 f"got {type(policy).__name__}")

    @property
    def learner_policy(self) -> str:
        """The name of the policy the experiment's learner acts by (``navigation.policy``:
        ``"motor_map"``, or ``"scripted"``, the arm without a map)."""
        return self.navigation.policy

    def policy_index(self, name: str) -> int:
        """The ``Modes.policy`` value of the policy ``name``."""
        names = list(self.policies)
        if name not in names:
            raise ValueError(f"Agent: no policy {name!r}; it has {names}")
        return names.index(name)


@dataclass
class Modes:
    """Per-robot switches, each (B,), checked on construction."""

    learn_rf: torch.Tensor
    """bool: update the RF weights on USs (phase 1, phase 2, control)."""
    policy: torch.Tensor
    """int64: the index in ``Agent.policies`` of the policy that acts where no US is sensed
    (:meth:`Agent.policy_index`); -1 (``NO_POLICY``): the explorative move."""
    learn_mm: torch.Tensor
    """bool: update the motor map where DRF passes its gate (phase 2)."""
    explore_mm: torch.Tensor
    """bool: add the motor map's exploration noise to its actions (phase 2)."""

    def __post_init__(self) -> None:
        shape = None
        for f in fields(self):
            x = getattr(self, f.name)
            dtype = torch.int64 if f.name == "policy" else torch.bool
            if not (isinstance(x, torch.Tensor) and x.dtype == dtype and x.dim() == 1):
                what = (f"{x.dtype} tensor of shape {tuple(x.shape)}"
                        if isinstance(x, torch.Tensor) else type(x).__name__)
                raise ValueError(f"Modes.{f.name} must be a (B,) {str(dtype)[6:]} tensor, "
                                 f"got {what}")
            if shape is not None and x.shape != shape:
                raise ValueError(f"Modes.{f.name} has shape {tuple(x.shape)}, the other "
                                 f"switches {tuple(shape)}: one entry per robot")
            shape = x.shape

    @property
    def batch_size(self) -> int:
        """The number of robots B the switches are for."""
        return self.learn_rf.shape[0]

    @classmethod
    def fill(cls, batch_size: int, *, learn_rf: bool = False, policy: int = NO_POLICY,
             learn_mm: bool = False, explore_mm: bool = False) -> Modes:
        """The same switches for every robot."""
        def full(v: bool) -> torch.Tensor:
            return torch.full((batch_size,), v, dtype=torch.bool)
        return cls(full(learn_rf), torch.full((batch_size,), int(policy), dtype=torch.int64),
                   full(learn_mm), full(explore_mm))


@dataclass(frozen=True)
class Perception:
    """What the robots sense and perceive of the world as it stands (steps 1 and 2)."""

    reading: Reading
    """The sensors (batched, leading B)."""
    x0: torch.Tensor | None
    """(B, 2, N, N) the RD-CNN's initial state, the afferent map of ``reading.cs`` (None
    without a net)."""
    settled: Settled | None
    """The settled patterns of ``x0`` (None without a net, or where the agent's encoder reads
    no settled pattern)."""
    unpruned: Reading | None = None
    """The reading before pruning, which the reflexes read (None: nothing is pruned, it is
    ``reading``)."""


@dataclass
class Iteration:
    """What one iteration did, all batched over B robots."""

    reading: Reading
    """The sensors at the start of the iteration (without the pruned CSs)."""
    x0: torch.Tensor | None
    """(B, 2, N, N) the RD-CNN's initial state set by the reading (None without a net)."""
    pattern: torch.Tensor | None
    """(B, N, N) settled first-layer output (None without a net, or without a settle: the
    agent's encoder reads no settled pattern)."""
    settle_time: torch.Tensor | None
    """(B,) CNN time to the settle certificate (None without a settle)."""
    converged: torch.Tensor | None
    """(B,) bool (None without a settle)."""
    rf: torch.Tensor | None
    """(B,) RF(t), eq. (2), with the weights before this iteration's update."""
    drf: torch.Tensor | None
    """(B,) DRF(t) = RF(t) - RF(t-1), eq. (7), both with those weights (0 at the start)."""
    rf_updated: torch.Tensor
    """(B,) bool: the RF weights were updated on a US (eqs. (4)-(6))."""
    mm_rated: torch.Tensor
    """(B,) bool: DRF rated the previous action, the motor map's, for its learning (its gate
    decides whether it learned: ``mm_updated``)."""
    mm_updated: torch.Tensor
    """(B,) bool: the motor map learned from the previous action."""
    collision: torch.Tensor
    """(B,) bool: aversive US, a contact sensor fired (after the previous action)."""
    found: torch.Tensor
    """(B,) bool: appetitive US, the previous action found a target."""
    us: torch.Tensor
    """(B,) int64 reflex code (``neffer.reflexes``): -1 none, 0..6 escape (by the paper's
    sensors, ``OBSTACLE_SENSORS``; an extra sensor's contact escapes as its role), 7
    approach."""
    used_mm: torch.Tensor
    """(B,) bool: the action came from the motor map (a policy's decision with a winner)."""
    winner: torch.Tensor
    """(B,) int64 winner neuron of the motor map (-1 where it did not act)."""
    action: torch.Tensor
    """(B, 2) the action chosen (turn_deg, forward_px)."""
    result: StepResult
    """What the action did (contacts, target found, new poses)."""
    modes: Modes
    """The switches the iteration ran with."""


class Loop:
    """B robots in lockstep: ``Loop(world, agent, rng).step(modes)`` runs one iteration.

    The loop's own state is what links one iteration to the next: the target found by the
    last action (a US of the next reading) and the motor map's last input, action and winner
    (rated by the next DRF). ``state_dict``/``load_state_dict`` checkpoint it together with
    the world, the learners and the random streams.

    The robots carry the sensors of ``world.config`` (the paper's seven, or more): the CS
    vector, the RF and the afferent map have one entry per sensor (``WorldConfig.cs_names``);
    the reflexes and the designed controller, defined on the paper's seven, read each extra
    sensor as its role (``Reading.by_role``).

    ``pruned`` (B, C) bool (order of ``WorldConfig.cs_names``), default None (nothing
    pruned): the CSs each robot does without. Their sensors read "none" for everything the
    CSs feed (the RD-CNN, the RF, the motor map's gate, the designed controller); the reflexes
    keep the full reading of their USs. A robot's RF weights of its pruned CSs must be 0
    (``RewardFunction.prune``): with the CS at 0 they then stay 0.
    """

    _LINKS = ("found", "prev_v", "prev_u", "prev_winner", "prev_mm")
    """The loop's links between iterations (tensors with leading B)."""

    def __init__(self, world: WorldBatch, agent: Agent, rng: RobotRNG | None = None,
                 pruned: torch.Tensor | None = None) -> None:
        b = world.batch_size
        if rng is not None and len(rng) != b:
            raise ValueError(f"Loop: rng has {len(rng)} streams for a batch of {b} robots")
        if agent.motor_map is not None and (agent.net is None or agent.reward is None):
            raise ValueError("Loop: Agent.motor_map needs Agent.net (its input) and "
                             "Agent.reward (DRF gates its learning)")
        for name in ("reward", "motor_map"):
            module = getattr(agent, name)
            if module is not None and module.batch_size != b:
                raise ValueError(f"Loop: Agent.{name} is built for {module.batch_size} robots, "
                                 f"the world has {b}")
        if rng is None and agent.reflexes is not None and agent.reflexes.turn_noise > 0:
            raise ValueError("Loop: Reflexes.turn_noise > 0 needs the loop's random streams: "
                             "pass rng=RobotRNG(seeds)")
        if agent.motor_map is not None and rng is None:
            raise ValueError("Loop: a motor map explores with the loop's random streams: pass "
                             "rng=RobotRNG(seeds)")
        self.world, self.agent, self.rng = world, agent, rng
        config = world.config
        self._cells = config.afferent_cells  # None: the paper's layout
        self.n_cs = len(config.cs_names)
        self._members = role_members(config.roles)  # None: the paper's seven, each its own role
        self._front = [i for i, s in enumerate(config.sensors) if s.role in FRONT]
        if agent.reward is not None and agent.reward.n_cs != self.n_cs:
            raise ValueError(f"Loop: Agent.reward has {agent.reward.n_cs} CSs, the world's "
                             f"sensors give {self.n_cs} ({list(config.cs_names)}): build it "
                             f"with n_cs=len(world.config.cs_names)")
        self.batch_size = b
        self.pruned: torch.Tensor | None = None
        self.set_pruned(pruned)
        width = 0
        if agent.net is not None:
            agent.encoder.check_net(agent.net)
            width = agent.encoder.dim(agent.feature, agent.net.size, self.n_cs)
        if agent.motor_map is not None and agent.motor_map.input_dim != width:
            raise ValueError(f"Loop: Agent.motor_map reads {agent.motor_map.input_dim} inputs, "
                             f"the {agent.encoder.name!r} code of feature {agent.feature!r} "
                             f"has {width}: build it with input_dim=Encoder.dim(...)")
        dtype = agent.motor_map.w_in.dtype if agent.motor_map is not None else torch.float64
        self.found = torch.zeros(b, dtype=torch.bool)
        self.prev_v = torch.zeros(b, width, dtype=dtype)
        self.prev_u = torch.zeros(b, 2, dtype=torch.float64)
        self.prev_winner = torch.full((b,), -1, dtype=torch.int64)
        self.prev_mm = torch.zeros(b, dtype=torch.bool)
        self._seen: Perception | None = None
        # constants of step(), never written to
        self._default_modes = Modes.fill(b)
        self._checked: Modes | None = None
        self._none = torch.zeros(b, dtype=torch.bool)
        self._no_winner = torch.full((b,), -1, dtype=torch.int64)
        self._no_us = torch.full((b,), US_NONE, dtype=torch.int64)

    def set_pruned(self, pruned: torch.Tensor | None) -> None:
        """The CSs each robot does without from the next sensing on: ``pruned`` (B, C) bool
        (None or all False: none; see the class docstring)."""
        b = self.batch_size
        if pruned is not None:
            if not (isinstance(pruned, torch.Tensor) and pruned.dtype == torch.bool
                    and pruned.shape == (b, self.n_cs)):
                what = (f"{pruned.dtype} tensor of shape {tuple(pruned.shape)}"
                        if isinstance(pruned, torch.Tensor) else type(pruned).__name__)
                raise ValueError(f"Loop: pruned must be a ({b}, {self.n_cs}) bool tensor "
                                 f"(robots x CSs), got {what}")
            pruned = pruned.clone() if bool(pruned.any()) else None
        self.pruned = pruned
        self._seen = None

    # ------------------------------------------------------------------ steps 1-2
    def observe(self) -> Perception:
        """Sense and perceive the world as it stands (steps 1 and 2); the next :meth:`step`
        starts from this perception instead of sensing again (the environment observes after
        each step, and its agent's action is chosen on what it observed)."""
        if self._seen is None:
            with torch.inference_mode():
                agent = self.agent
                reading = unpruned = self.world.sense()
                if self.pruned is not None:
                    reading = unpruned.without(self.pruned)
                x0 = settled = None
                if agent.net is not None:
                    net = agent.net
                    x0 = afferent_map(reading.cs, size=net.size, dtype=net.dtype,
                                      side=agent.navigation.side(reading.target_orientation),
                                      cells=self._cells)
                    if agent.encoder.needs_settle:
                        settled = settle(net, x0, **agent.settle)
                self._seen = Perception(reading, x0, settled,
                                        None if self.pruned is None else unpruned)
        return self._seen

    # ------------------------------------------------------------------ one iteration
    def step(self, modes: Modes | None = None, action: torch.Tensor | None = None
             ) -> Iteration:
        """One iteration of every robot (see the module docstring).

        ``modes`` the per-robot switches (default: all off, the reflex-only robot);
        ``action`` (B, 2) (turn_deg, forward_px): the caller's action for every robot where
        no reflex fires (instead of the explorative move or the motor map).

        The iteration runs under ``torch.inference_mode()`` (the learners' rules are not
        gradient steps, and it saves a fifth of an iteration's time at one robot): the
        tensors of the :class:`Iteration` are inference tensors, read freely but never
        recorded by autograd."""
        with torch.inference_mode():
            return self._step(modes, action)

    def _step(self, modes: Modes | None, action: torch.Tensor | None) -> Iteration:
        agent, b = self.agent, self.batch_size
        modes = self._default_modes if modes is None else modes
        if modes.batch_size != b:
            raise ValueError(f"Loop.step: modes are for {modes.batch_size} robots, the loop "
                             f"has {b}")
        if action is not None:
            action = torch.as_tensor(action, dtype=torch.float64)
            if action.shape != (b, 2):
                raise ValueError(f"Loop.step: action must have shape ({b}, 2) (turn_deg, "
                                 f"forward_px), got {tuple(action.shape)}")
        elif agent.reflexes is None:
            raise ValueError("Loop.step: an Agent without reflexes needs the action")
        noise = self.rng.uniform(N_RANDOM) if self.rng is not None else None

        # sense and perceive
        seen = self.observe()
        self._seen = None
        reading, settled = seen.reading, seen.settled
        collision = reading.contact.any(dim=-1)
        found = self.found
        v = None
        if seen.x0 is not None and (agent.motor_map is not None or agent.policies):
            v = agent.encoder(reading.cs, seen.x0, settled, agent.feature).to(self.prev_v.dtype)

        # learn: the RF from the USs, the motor map from DRF
        rf = drf = None
        rf_updated = rated = mm_updated = self._none
        if agent.reward is not None:  # DRF is 0 where there is no previous reading
            appetitive = APPETITIVE[agent.reward.appetitive](reading, found)
            rf, drf, rf_updated = agent.reward.step(reading.cs, collision, appetitive,
                                                    active=modes.learn_rf)
            if agent.motor_map is not None:
                rated = modes.learn_mm & self.prev_mm
                if bool(rated.any()):
                    mm_updated = agent.motor_map.learn(
                        self.prev_v, self.prev_u, self.prev_winner,
                        agent.motor_map.reinforcement(drf, collision), rated)

        # choose: reflexes override; else explore, the caller's action, or the motor map
        unpruned = reading if seen.unpruned is None else seen.unpruned
        chosen, us, used_mm, winner = self._choose(reading, unpruned, v, settled, noise,
                                                   modes, action)

        # act
        result = self.world.step(chosen)
        self.found = result.found
        self.prev_mm = used_mm
        if v is not None:
            self.prev_v, self.prev_u, self.prev_winner = v, chosen, winner
        pattern = None if settled is None else settled.pattern
        return Iteration(reading=reading, x0=seen.x0, pattern=pattern,
                         settle_time=None if settled is None else settled.time,
                         converged=None if settled is None else settled.converged,
                         rf=rf, drf=drf, rf_updated=rf_updated, mm_rated=rated,
                         mm_updated=mm_updated, collision=collision, found=found, us=us,
                         used_mm=used_mm, winner=winner, action=chosen, result=result,
                         modes=modes)

    def _choose(self, reading: Reading, unpruned: Reading, v: torch.Tensor | None,
                settled: Settled | None, noise: torch.Tensor | None, modes: Modes,
                action: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Step 4: (action (B, 2) float64, us (B,) int64, used_mm (B,) bool, winner (B,)
        int64, -1 where the motor map did not act). The reflexes read ``unpruned``; where
        they do not fire, each robot's policy acts (``Modes.policy``), where it has none the
        explorative move."""
        agent, no_winner = self.agent, self._no_winner
        reflexes = agent.reflexes
        if reflexes is None:
            return action, self._no_us, self._none, no_winner
        turn = None if reflexes.turn_noise == 0 else noise[:, 0]
        reflex = reflexes(unpruned.by_role(self._members), noise=turn)
        free = reflex.us == US_NONE
        if action is not None:
            return (torch.where(free[:, None], action, reflex.action), reflex.us, self._none,
                    no_winner)
        chosen, winner = reflex.action, no_winner
        if modes is not self._checked:
            self._check_policy(modes)
        policy = modes.policy
        if not bool((policy >= 0).any()):
            return chosen, reflex.us, self._none, no_winner
        # without streams (no noise anywhere) a policy's uniforms are 0.5: no wander, greedy
        own = noise[:, 1:] if noise is not None else torch.full((self.batch_size, 2), 0.5,
                                                                dtype=torch.float64)
        obs = Observation(reading=reading, member=self._members, feature=v, settled=settled,
                          noise=own, explore=modes.explore_mm, front=self._front)
        for k, pol in enumerate(agent.policies.values()):
            rows = (policy == k) & free
            if not bool(rows.any()):
                continue
            decision = pol(obs)
            if decision.acts is not None:
                rows = rows & decision.acts
            chosen = torch.where(rows[:, None], decision.action, chosen)
            if decision.winner is not None:
                winner = torch.where(rows, decision.winner, winner)
        return chosen, reflex.us, winner >= 0, winner

    def _check_policy(self, modes: Modes) -> None:
        """``Modes.policy`` names a policy of the agent (checked once per Modes object: a loop
        often reuses its modes)."""
        n = len(self.agent.policies)
        bad = (modes.policy < NO_POLICY) | (modes.policy >= n)
        if bool(bad.any()):
            raise ValueError(f"Loop.step: Modes.policy must lie in [-1, {n - 1}] (-1: none; "
                             f"the Agent's policies {list(self.agent.policies)}), got "
                             f"{sorted(set(modes.policy[bad].tolist()))}")
        self._checked = modes

    # ------------------------------------------------------------------ episodes
    def restart(self, rows: torch.Tensor) -> None:
        """Forget what links the ``rows`` (B,) bool robots' next iteration to their last one
        (the target found, the motor map's last action) and their RF's reading history: for
        robots the caller has just placed anew (``WorldBatch.reset(index=...)``,
        ``place_robot``). The next :meth:`observe` senses again."""
        rows = torch.as_tensor(rows, dtype=torch.bool)
        if rows.shape != (self.batch_size,):
            raise ValueError(f"Loop.restart: rows must have shape ({self.batch_size},), got "
                             f"{tuple(rows.shape)}")
        self.found = self.found & ~rows
        self.prev_mm = self.prev_mm & ~rows
        if self.agent.reward is not None:
            self.agent.reward.reset_state(rows)
        self._seen = None

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit: the loop's links between iterations,
        the world, the learners and the random streams (copies)."""
        state: dict[str, Any] = {k: getattr(self, k).clone() for k in self._LINKS}
        state["world"] = self.world.state_dict()
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:
                state[name] = {k: v.clone() for k, v in module.state_dict().items()}
        if self.rng is not None:
            state["rng"] = self.rng.get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`."""
        for k in self._LINKS:
            setattr(self, k, state[k].clone())
        self.world.load_state_dict(state["world"])
        for name in ("reward", "motor_map"):
            module = getattr(self.agent, name)
            if module is not None:
                module.load_state_dict(state[name])
        if self.rng is not None:
            self.rng.set_state(state["rng"])
        self._seen = None
