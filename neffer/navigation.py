"""How the navigator of phase 2 uses its motor map (paper §2.3) and what the afferent map shows
it of the target (§2.2): three choices where the paper's reading (``Navigation()``, config
``navigation=paper``) leaves the motor map learning to stand still, and the departures of the
target navigator (``Navigation.target()``, config ``navigation=target``).

* **Where the map acts** (``map_acts``). The paper: wherever no US is sensed (``"free"``). Then
  the map learns to stand still or spin: the learned RF is a potential and DRF only its change,
  so a straight move in open space earns DRF = 0 and is never reinforced, while any cycle near
  a wall has steps where the wall leaves a cone, which are (``docs/learners.md``). The target
  navigator: ``"target"``, the map acts only where a target is sensed (its distance CS is
  > 0); elsewhere the explorative forward move and the reflexes run, in training and in
  evaluation. The avoiding navigator (config ``navigation=avoid``, with
  ``motor_map.two_sided``): ``"target_near"``, also where an obstacle ahead is nearer than
  ``near_range`` (the near zone), so the map learns to veer (``docs/learners.md``).
* **What the map's action is** (``turn_only``). The paper learns both components, turn and
  forward step. The target navigator learns the turn only; the forward step is the
  explorative one (``Reflexes.explore_forward``), so the map cannot learn to stop.
* **What the pattern shows of the target** (``afferent``). The paper writes the target's
  distance and orientation CSs on two cells each "for sake of symmetry" (``"symmetric"``): the
  pattern cannot tell a target on the left from one on the right, and a map that steers turns
  one way and loops. The target navigator's ``"sided"`` writes them on the side the target is
  on (:func:`neffer.sensing.afferent_map`).

And what the learner acts by there (``policy``): its motor map, or, as an arm of the ablation
(``docs/learners.md``), the navigator's prior alone (``"scripted"``: a fixed turn toward the
target's side, :class:`neffer.policies.ScriptedPolicy`), no map.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from neffer._checks import check_bool, check_float, check_one_of
from neffer.sensing import AFFERENT_MODES, CS_NAMES

if TYPE_CHECKING:
    from neffer.world import Reading

__all__ = ["LEARNER_POLICIES", "MAP_ACTS", "NEAR_RANGE", "Navigation", "target_side"]

MAP_ACTS: tuple[str, ...] = ("free", "target", "target_front", "target_near")
"""Values of ``Navigation.map_acts``: every US-free iteration (paper), where a target is
sensed, where a target or an obstacle ahead (the F, FL or FR distance sensor) is sensed, or
where a target or an obstacle ahead nearer than ``Navigation.near_range`` is sensed."""

LEARNER_POLICIES: tuple[str, ...] = ("motor_map", "scripted")
"""Values of ``Navigation.policy``: what the learner acts by where the map would act, its
motor map (§2.3) or the scripted turn toward the target (no map; an arm of the ablation)."""

FRONT: tuple[str, ...] = ("F", "FL", "FR")
"""The sensors ahead (``map_acts="target_front"``); an extra sensor counts by its role."""

NEAR_RANGE = 30.0
"""The default of ``Navigation.near_range`` (pixels): the hand-designed controller's
``veer_range``, where a roboticist's robot starts to veer from an obstacle ahead."""

SCRIPTED_TURN = 60.0
"""The default of ``Navigation.scripted_turn`` (degrees): the best of 5, 10, 20, 30, 45, 60, 90
on the training seeds 0..3 (``docs/learners.md``, "Arms of the ablation")."""

_TARGET = CS_NAMES.index("T") - len(CS_NAMES)  # from the end: T and O close every CS vector
_FRONT = [CS_NAMES.index(n) for n in FRONT]


def target_side(target_orientation: torch.Tensor) -> torch.Tensor:
    """The side the target is on, as the sided afferent map reads it (its sign: > 0 left, < 0
    right, 0 both or none): a reading's ``target_orientation`` (B,) degrees, with "none"
    (``inf``: no target, or the O sensor pruned) read as 0."""
    return target_orientation.nan_to_num(posinf=0.0, neginf=0.0)


@dataclass(frozen=True)
class Navigation:
    """Where and how the motor map acts, and the afferent map's mode (defaults: the paper's
    reading; :meth:`target` gives the target navigator)."""

    map_acts: str = "free"
    """``"free"``: the map acts wherever no US is sensed (paper); ``"target"``: only where a
    target is sensed, elsewhere the explorative move; ``"target_front"``: where a target or an
    obstacle ahead is sensed (within the sensors' range, 80 px); ``"target_near"``: where a
    target or an obstacle ahead nearer than ``near_range`` is sensed (the near zone)."""
    near_range: float = NEAR_RANGE
    """Pixels, in (0, 1000]: the near zone of ``map_acts="target_near"`` (default the designed
    controller's veer range)."""
    turn_only: bool = False
    """The map's action is its turn, the forward step the explorative one; False: the map
    learns both (paper)."""
    afferent: str = "symmetric"
    """``"symmetric"`` (paper) or ``"sided"``: see :data:`neffer.sensing.AFFERENT_MODES`."""
    policy: str = "motor_map"
    """What the learner acts by where the map would act (:data:`LEARNER_POLICIES`):
    ``"motor_map"`` (§2.3) or ``"scripted"``, the navigator's prior without a map: turn
    ``scripted_turn`` degrees toward the target's side (:func:`target_side`), the forward step
    the explorative one (:class:`~neffer.policies.ScriptedPolicy`; the map is built but never
    acts, so it never learns)."""
    scripted_turn: float = SCRIPTED_TURN
    """Degrees of the scripted turn (``policy="scripted"``), in (0, 180]: chosen on the
    training seeds 0..3 (``docs/learners.md``, "Arms of the ablation")."""

    def __post_init__(self) -> None:
        check_one_of("Navigation", "map_acts", self.map_acts, MAP_ACTS)
        check_bool("Navigation", "turn_only", self.turn_only)
        check_float("Navigation", "near_range", self.near_range, 0.0, 1000.0, lo_open=True)
        check_one_of("Navigation", "afferent", self.afferent, AFFERENT_MODES)
        check_one_of("Navigation", "policy", self.policy, LEARNER_POLICIES)
        check_float("Navigation", "scripted_turn", self.scripted_turn, 0.0, 180.0,
                    lo_open=True)

    @classmethod
    def paper(cls) -> Navigation:
        """The paper's reading (the defaults): the map acts wherever no US is sensed, learns
        turn and step, and the target's CSs are written on both of their cells."""
        return cls()

    @classmethod
    def target(cls) -> Navigation:
        """The target navigator: the map acts only where a target is sensed, learns the turn
        only, and the target's CSs are written on the target's side."""
        return cls(map_acts="target", turn_only=True, afferent="sided")

    def side(self, target_orientation: torch.Tensor) -> torch.Tensor | None:
        """The ``side`` argument of :func:`~neffer.sensing.afferent_map` for a reading's
        ``target_orientation`` (B,): the orientation where ``afferent="sided"``, else None.
        An orientation that reads "none" (``inf``: no target, or the O sensor pruned) tells no
        side: the target's CSs go on both of their cells."""
        if self.afferent != "sided":
            return None
        return target_side(target_orientation)

    def where(self, reading: Reading, front: list[int] | None = None) -> torch.Tensor | None:
        """(B,) bool: where the map may act for a batched ``reading`` (its CS vectors ``cs``
        (B, C) and, for the near zone, its obstacle ``distance`` (B, S) pixels), or None where
        it may act everywhere (``map_acts="free"``). ``front``: the CS indices of the sensors
        ahead (default those of :data:`FRONT` in ``CS_NAMES``; for other sensors the ones
        whose role is in :data:`FRONT`); a CS index is its obstacle sensor's index."""
        if self.map_acts == "free":
            return None
        front = _FRONT if front is None else front
        seen = reading.cs[:, _TARGET] > 0
        if self.map_acts == "target_front":
            seen = seen | (reading.cs[:, front] > 0).any(dim=1)
        elif self.map_acts == "target_near":
            seen = seen | (reading.distance[:, front] < self.near_range).any(dim=1)
        return seen
