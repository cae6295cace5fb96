"""The protocol's options and the claims of Fig. 4 (paper §3): :class:`ProtocolConfig`, the
names of the RF weights in the summary and the test of the claims on a set of weights."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from neffer._checks import check_bool, check_float, check_int, check_one_of
from neffer.protocol.phase1 import PRUNE_RULES, STOP_RULES
from neffer.sensing import OBSTACLE_SENSORS, TARGET_WEIGHTS

__all__ = ["CLAIMS", "RF_KEYS", "ProtocolConfig", "claims_hold"]

RF_KEYS: tuple[str, ...] = OBSTACLE_SENSORS + TARGET_WEIGHTS
"""Names of the nine RF weights of eq. (2) in the summary: k_F .. k_BR, h, p."""

CLAIMS: dict[str, str] = {
    "all_k_positive": "all k_i > 0",
    "k_F_largest": "k_F the largest obstacle weight",
    "h_negative": "h < 0",
    "p_negative": "p < 0",
    "abs_h_gt_abs_p": "|h| > |p|",
}
"""The claims of Fig. 4 / §3 about the learned RF weights."""


@dataclass(frozen=True)
class ProtocolConfig:
    """The protocol's lengths and switches (defaults: the ``protocol`` config group)."""

    phase1_stop: str = "updates"
    """When phase 1 ends (``neffer.protocol.phase1``): ``"updates"`` after
    ``phase1_rf_updates`` RF updates (the paper's), ``"stable"`` once the weights' signs and
    rank order have not changed for ``phase1_stable_window`` updates."""
    phase1_rf_updates: int = 100
    """RF updates (USs) after which a robot enters phase 2 (``phase1_stop="updates"``)."""
    phase1_stable_window: int = 20
    """``phase1_stop="stable"``: RF updates in a row without a change of the signature (20
    and the tolerance 0.05: the study of ``docs/sensors.md``)."""
    phase1_stable_tol: float = 0.05
    """``phase1_stop="stable"``: weights with ``|m_i| <= tol * max |m|`` count as 0 in the
    signature (their sign and place in the order are not compared)."""
    phase1_max_iterations: int = 20000
    """Phase 1 ends here even if the updates were not reached (flagged)."""
    phase2_iterations: int = 20000
    """Iterations of phase 2."""
    eval_iterations: int = 2000
    """Iterations of each frozen evaluation."""
    eval_arenas: tuple[str, ...] = ("heldout_easy", "heldout_hard")
    """Held-out arenas (names in ``conf/arena``) of the evaluation, beside the training one."""
    eval_explore: bool = False
    """Keep the motor map's exploration noise in the evaluation."""
    control: bool = True
    """Run the reflex-only control robot beside each learner."""
    designed: bool = True
    """Run the hand-designed controller (``neffer.designed``) beside each learner: the
    ceiling row, evaluated as the learner is."""
    prune_lowest: int = 0
    """After phase 1, prune the n CSs with the smallest ``|RF weight|`` for phase 2 and the
    evaluation (paper §4's "pruning of the low-weighted high level sensors")."""
    prune_highest: int = 0
    """After phase 1, prune the n CSs with the largest ``|RF weight|`` (a reference of the
    pruning study)."""
    prune_random: int = 0
    """After phase 1, prune n CSs drawn at random (a reference of the pruning study)."""
    prune_draw: int = 0
    """Which draw ``prune_random`` takes (a stream of its own per seed and draw)."""
    log_every: int = 10
    """A row of ``metrics.csv`` per robot every this many iterations."""
    checkpoint_every: int = 1000
    """Iterations between two checkpoints."""

    def __post_init__(self) -> None:
        check_one_of("ProtocolConfig", "phase1_stop", self.phase1_stop, STOP_RULES)
        check_int("ProtocolConfig", "phase1_rf_updates", self.phase1_rf_updates, 0, 10**7)
        check_int("ProtocolConfig", "phase1_stable_window", self.phase1_stable_window, 1, 10**6)
        check_float("ProtocolConfig", "phase1_stable_tol", self.phase1_stable_tol, 0.0, 1.0)
        for rule in PRUNE_RULES:
            check_int("ProtocolConfig", f"prune_{rule}", getattr(self, f"prune_{rule}"), 0,
                      64)  # at most the robot's CSs: the experiment checks against its sensors
        rules = [f"prune_{r}" for r in PRUNE_RULES if getattr(self, f"prune_{r}") > 0]
        if len(rules) > 1:
            raise ValueError(f"ProtocolConfig: at most one of prune_lowest, prune_highest, "
                             f"prune_random may be > 0, got {rules}")
        check_int("ProtocolConfig", "prune_draw", self.prune_draw, 0, 10**6)
        check_int("ProtocolConfig", "phase1_max_iterations", self.phase1_max_iterations, 1, 10**8)
        check_int("ProtocolConfig", "phase2_iterations", self.phase2_iterations, 0, 10**8)
        check_int("ProtocolConfig", "eval_iterations", self.eval_iterations, 0, 10**8)
        check_int("ProtocolConfig", "log_every", self.log_every, 1, 10**6)
        check_int("ProtocolConfig", "checkpoint_every", self.checkpoint_every, 1, 10**8)
        arenas = self.eval_arenas
        if isinstance(arenas, str) or not all(isinstance(a, str) for a in arenas):
            raise ValueError(f"ProtocolConfig.eval_arenas must be a list of arena names, "
                             f"got {arenas!r}")
        object.__setattr__(self, "eval_arenas", tuple(arenas))
        for name in ("eval_explore", "control", "designed"):
            check_bool("ProtocolConfig", name, getattr(self, name))

    @property
    def prune(self) -> tuple[str, int]:
        """The pruning after phase 1: (rule of ``neffer.protocol.phase1.PRUNE_RULES``, n);
        n = 0 where none is set."""
        for rule in PRUNE_RULES:
            n = getattr(self, f"prune_{rule}")
            if n > 0:
                return rule, n
        return "lowest", 0


def claims_hold(weights: Mapping[str, float]) -> dict[str, bool]:
    """Which claims of :data:`CLAIMS` a set of RF weights (keys :data:`RF_KEYS`, or a robot's
    ``WorldConfig.rf_keys``) satisfies. With extra obstacle sensors, "all k_i > 0" and "k_F
    the largest" are over all obstacle weights, the extra ones' too."""
    if "F" not in weights or not set(TARGET_WEIGHTS) <= set(weights):
        raise ValueError(f"claims_hold: the weights must name F and {list(TARGET_WEIGHTS)}, "
                         f"got {sorted(weights)}")
    k = {n: v for n, v in weights.items() if n not in TARGET_WEIGHTS}
    h, p = weights["target_distance"], weights["target_orientation"]
    return {"all_k_positive": all(v > 0 for v in k.values()),
            "k_F_largest": all(k["F"] > v for n, v in k.items() if n != "F"),
            "h_negative": h < 0, "p_negative": p < 0, "abs_h_gt_abs_p": abs(h) > abs(p)}
