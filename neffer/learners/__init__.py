"""The two learners of paper §2.3: the reward function the robot learns from its USs
(``reward``: eqs. (2)-(7)) and the motor map that associates settled patterns with actions,
rewarded by the change of that function (``motor_map``)."""

from neffer.learners.motor_map import GATES, MotorMap
from neffer.learners.reward import N_CS, WEIGHT_NAMES, RewardFunction

__all__ = ["GATES", "MotorMap", "N_CS", "RewardFunction", "WEIGHT_NAMES"]
