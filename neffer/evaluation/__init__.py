"""Evaluation of frozen robots on suites of episodes, and the field's statistics.

- :mod:`neffer.evaluation.suite`: which episodes (named arenas and procedural layouts, each
  from several start poses): :class:`SuiteConfig` (the ``eval`` config group),
  :func:`build_suite`;
- :mod:`neffer.evaluation.runner`: every :class:`Entrant` (a frozen robot acting by its
  policy) on every episode, in one lockstep batch: :func:`run_suite`;
- :mod:`neffer.evaluation.scores`: the normalised scores (0 the reflexes alone, 1 the
  hand-designed controller) and the primary endpoint;
- :mod:`neffer.evaluation.trained`: a trained run's robots on a suite, ``evaluation.json``,
  :func:`load_run` (``python -m neffer.evaluate``);
- :mod:`neffer.evaluation.statistics`: t intervals, Holm, TOST, Wilson, IQM and probability of
  improvement, from scipy, statsmodels and rliable.
"""

from neffer.evaluation.runner import Entrant, Evaluation, run_suite, stream_seed
from neffer.evaluation.scores import normalise, primary_endpoint
from neffer.evaluation.suite import Episode, SuiteConfig, build_suite, spread_starts
from neffer.evaluation.trained import TrainedRun, evaluate_experiment, load_run, report

__all__ = ["Entrant", "Episode", "Evaluation", "SuiteConfig", "TrainedRun", "build_suite",
           "evaluate_experiment", "load_run", "normalise", "primary_endpoint", "report",
           "run_suite", "spread_starts", "stream_seed"]
