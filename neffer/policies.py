"""What acts where no reflex fires (paper §2.3): the face the loop asks for an action.

The loop composes by priority, as the paper's robot does: wherever a US is sensed the reflexes
(UR) act; elsewhere the robot's :class:`Policy` does, or, for a robot without one, the
explorative forward move of phase 1 (the reflex-only robot, the control). A policy reads what
the robot perceives now (an :class:`Observation`: the reading, the motor map's input (the
agent's code, by default taken from the settled pattern), its own uniforms) and returns a
:class:`Decision` for every robot of the batch. Which policy acts for which robot is a
per-robot index, ``Modes.policy``, into the agent's named policies (``Agent.policies``), so the
learner, its control and the designed robot of one seed run in one lockstep batch. A new
controller is a new class here (or in a user's code), nothing else.

- :class:`MotorMapPolicy`: the learner's motor map, where its :class:`~neffer.navigation.
  Navigation` lets it act (the action DRF rates for the map's learning: ``Decision.winner``);
- :class:`ScriptedPolicy`: the navigator's prior alone, no map (an arm of the ablation,
  ``navigation.policy=scripted``): a fixed turn toward the target's side where the map would
  act;
- :class:`DesignedPolicy`: the hand-designed controller (``neffer.designed``), the ceiling;
- :class:`ModulePolicy`: any ``torch.nn.Module`` mapping the CS vector (or the pattern feature)
  to an action;
- ``neffer.envs.ModelPolicy``: a trained stable-baselines3 model, observing what the
  Gymnasium environment shows it.

The reflex-only control has no policy (``Modes.policy`` -1).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import torch

from neffer._checks import check_float
from neffer.designed import DesignedController
from neffer.navigation import Navigation, target_side

if TYPE_CHECKING:
    from neffer.learners.motor_map import MotorMap
    from neffer.perception import Settled
    from neffer.world import Reading

__all__ = ["NO_POLICY", "Decision", "DesignedPolicy", "ModulePolicy", "MotorMapPolicy",
           "Observation", "Policy", "ScriptedPolicy"]

NO_POLICY = -1
"""``Modes.policy`` of a robot that acts by no policy: the explorative move (phase 1, the
reflex-only control)."""


@dataclass
class Observation:
    """What the policies see on one iteration, all batched over B robots."""

    reading: Reading
    """The sensors as the robot's CSs see them (its pruned CSs read "none")."""
    member: torch.Tensor | None
    """(S, 7) bool: which of the paper's seven roles each sensor plays (None: the paper's
    seven), for :attr:`by_role`."""
    feature: torch.Tensor | None
    """(B, D) the motor map's input, the agent's code (``Agent.encoder``: the feature of the
    settled pattern, the paper's, or a code without the settle; None without a net or a
    motor map)."""
    settled: Settled | None
    """The settled patterns (None without a net, or where the encoder reads none)."""
    noise: torch.Tensor
    """(B, 2) uniforms in [0, 1) of each robot's own stream for its policy (the motor map's
    exploration, the designed controller's wander)."""
    explore: torch.Tensor
    """(B,) bool: the robot explores (``Modes.explore_mm``): a learning policy adds its noise."""
    front: list[int]
    """CS indices of the sensors ahead (those whose role is F, FL or FR)."""

    @cached_property
    def by_role(self) -> Reading:
        """The reading as the paper's seven sensors see it (``Reading.by_role``), for
        controllers defined on them."""
        return self.reading.by_role(self.member)


@dataclass(frozen=True)
class Decision:
    """A policy's answer for the whole batch."""

    action: torch.Tensor
    """(B, 2) float64 (turn_deg, forward_px)."""
    acts: torch.Tensor | None = None
    """(B,) bool: where the policy acts; elsewhere the explorative move (None: everywhere)."""
    winner: torch.Tensor | None = None
    """(B,) int64: the motor-map unit that chose the action, -1 where none. An action with a
    winner is the one the next DRF rates for the map's learning (None: no map)."""


class Policy(ABC):
    """What acts for a robot where no reflex fires: ``policy(observation) -> Decision``.

    Called on the whole batch (its answer is used for the robots whose ``Modes.policy`` names
    it and that sense no US); it must not draw random numbers of its own, but use
    ``Observation.noise``, so that a robot's run depends on its own stream only."""

    reads_pattern: bool = True
    """Whether it reads the settled pattern (``Observation.feature``, ``.settled``): a frozen
    evaluation runs the robots of a policy that does not in a batch that settles nothing
    (``neffer.evaluation.run_suite``)."""

    @abstractmethod
    def __call__(self, obs: Observation) -> Decision:
        """The decision for every robot of the batch."""


class MotorMapPolicy(Policy):
    """The motor map's action (§2.3): the winner unit's ``w_out`` plus its exploration noise
    where the robot explores, the greedy ``w_out`` elsewhere (frozen evaluation), where the
    :class:`~neffer.navigation.Navigation` lets the map act; with ``turn_only`` the forward
    step is ``forward`` (the explorative one)."""

    def __init__(self, motor_map: MotorMap, navigation: Navigation | None = None,
                 forward: float | None = None) -> None:
        self.motor_map = motor_map
        self.navigation = Navigation() if navigation is None else navigation
        if self.navigation.turn_only and forward is None:
            raise ValueError("MotorMapPolicy: navigation.turn_only needs the explorative "
                             "forward step (forward=Reflexes.explore_forward)")
        self.forward = forward

    def __call__(self, obs: Observation) -> Decision:
        if obs.feature is None:
            raise ValueError("MotorMapPolicy: the observation has no pattern feature (the "
                             "Agent needs a net)")
        where = self.navigation.where(obs.reading, obs.front)
        # noise 0.5 is xi = 0: the greedy action where the robot does not explore
        noise = torch.where(obs.explore[:, None], obs.noise, 0.5)
        action, winner = self.motor_map.act(obs.feature, noise)
        if self.navigation.turn_only:
            action[:, 1] = self.forward
        return Decision(action, where, winner)


class ScriptedPolicy(Policy):
    """The target navigator's prior without a map (the ``scripted`` arm of the ablation,
    ``docs/learners.md``): where the :class:`~neffer.navigation.Navigation` lets the map act
    (``navigation=target``: where a target is sensed), turn ``turn_deg`` toward the side the
    target is on, ``turn = turn_deg * sign(side)`` with ``side`` the sided afferent map's
    (:func:`~neffer.navigation.target_side`: > 0 left, the positive turn), and step
    ``forward`` (the explorative step, as ``turn_only``). A target straight ahead, or an
    orientation that reads "none" (the O sensor pruned), gives no side: no turn.

    It replaces the motor map's decision of §2.3 by a fixed rule: the map is neither asked nor
    rated (``Decision.winner`` None), so it learns nothing; the RF learns as always.

    Args:
        turn_deg: the turn's size, degrees, in (0, 180].
        forward: the forward step, pixels (``Reflexes.explore_forward``), in [0, 100].
        navigation: where it acts (default :meth:`Navigation.target`, where a target is
            sensed).
    """

    reads_pattern = False

    def __init__(self, turn_deg: float, forward: float,
                 navigation: Navigation | None = None) -> None:
        self.turn_deg = check_float("ScriptedPolicy", "turn_deg", turn_deg, 0.0, 180.0,
                                    lo_open=True)
        self.forward = check_float("ScriptedPolicy", "forward", forward, 0.0, 100.0)
        self.navigation = Navigation.target() if navigation is None else navigation

    def __call__(self, obs: Observation) -> Decision:
        reading = obs.reading
        side = target_side(torch.as_tensor(reading.target_orientation, dtype=torch.float64))
        turn = side.sign().mul_(self.turn_deg)
        action = torch.stack([turn, torch.full_like(turn, self.forward)], dim=-1)
        return Decision(action, self.navigation.where(reading, obs.front))


class DesignedPolicy(Policy):
    """The hand-designed controller (:class:`~neffer.designed.DesignedController`) on the
    paper's seven sensors (an extra sensor reads as its role), its wander from the robot's
    stream."""

    reads_pattern = False

    def __init__(self, controller: DesignedController | None = None) -> None:
        self.controller = DesignedController() if controller is None else controller

    def __call__(self, obs: Observation) -> Decision:
        return Decision(self.controller(obs.by_role, obs.noise[:, 0]))


_INPUTS = ("cs", "feature")


class ModulePolicy(Policy):
    """A ``torch.nn.Module`` as a policy: ``module(x)`` with ``x`` the CS vector (B, C)
    (``reads="cs"``) or the motor map's input from the settled pattern (B, D)
    (``reads="feature"``), float32 or the module's own dtype, returns (B, 2) (turn_deg,
    forward_px); the world clips it to its limits. It acts everywhere no reflex fires, without
    gradients."""

    def __init__(self, module: torch.nn.Module, reads: str = "cs") -> None:
        if reads not in _INPUTS:
            raise ValueError(f"ModulePolicy: reads must be one of {_INPUTS}, got {reads!r}")
        self.module, self.reads = module, reads
        self.reads_pattern = reads == "feature"

    def __call__(self, obs: Observation) -> Decision:
        x = obs.reading.cs if self.reads == "cs" else obs.feature
        if x is None:
            raise ValueError("ModulePolicy(reads='feature'): the observation has no pattern "
                             "feature (the Agent needs a net and a motor map)")
        param = next(self.module.parameters(), None)
        x = x.to(param.dtype if param is not None else torch.float32)
        with torch.no_grad():
            action = self.module(x)
        b = x.shape[0]
        if not isinstance(action, torch.Tensor) or action.shape != (b, 2):
            what = (tuple(action.shape) if isinstance(action, torch.Tensor)
                    else type(action).__name__)
            raise ValueError(f"ModulePolicy: the module must return a ({b}, 2) tensor "
                             f"(turn_deg, forward_px), got {what}")
        return Decision(action.to(torch.float64))
