"""The experimental protocol of paper §3 (two learning phases, the frozen evaluation and the
reflex-only control, with checkpoints and resume), one module per concept:

- ``config``: :class:`ProtocolConfig` and the claims of Fig. 4 (:data:`CLAIMS`,
  :func:`claims_hold`);
- ``experiment``: :class:`Experiment`, the stages run for B seeds in lockstep;
- ``phase1``: how phase 1 ends (:data:`STOP_RULES`) and which CSs the robot then prunes
  (:data:`PRUNE_RULES`);
- ``records``: what a run records (counts per segment, trajectories, the metrics rows);
- ``loggers``: where the metrics rows go (``metrics.csv`` or TensorBoard event files);
- ``checkpoint``: the checkpoints and the resume check.
"""

from neffer.protocol.checkpoint import CHECKPOINT, Interrupted, ResumeError
from neffer.protocol.config import CLAIMS, RF_KEYS, ProtocolConfig, claims_hold
from neffer.protocol.experiment import Experiment
from neffer.protocol.loggers import LoggerConfig, MetricsLogger, make_logger
from neffer.protocol.phase1 import PRUNE_RULES, STOP_RULES
from neffer.protocol.records import METRICS

__all__ = ["CHECKPOINT", "CLAIMS", "METRICS", "PRUNE_RULES", "RF_KEYS", "STOP_RULES",
           "Experiment", "Interrupted",
           "LoggerConfig", "MetricsLogger", "ProtocolConfig", "ResumeError", "claims_hold",
           "make_logger"]
