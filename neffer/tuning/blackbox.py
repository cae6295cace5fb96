"""The black-box arm of the comparison: search over the five Turing scalars with Optuna
(``cnn=blackbox``), on the same budget of robot iterations as the gradient arm.

Phase 2 is cut into segments of ``segment`` iterations of the tuned robot; each segment is one
trial: Optuna's TPE sampler (seeded by the run's seed) proposes ``(mu, eps, s, D1, D2)``, the
RD-CNN settles with those templates for the segment while the motor map and the RF go on
learning, and the trial's score is the robot's mean RF over the segment (eq. (2): its own
learned reward, the signal the gradient arm learns from too; never the task's target and
collision counts). The first trial is the hand-set templates. A proposal outside the Turing
regime (``turing_analysis``) is told to Optuna as failed at once, without spending robot
iterations. When phase 2 ends (:meth:`BlackBoxTuner.finish`) the best trial's templates are
kept for the frozen evaluation.

Optuna is used directly (ask/tell), not through Hydra's Optuna sweeper: the sweeper runs each
trial as a separate job (a new robot, motor map and RF per trial, so its budget would be
trials x a whole run), its wheel pins optuna < 3, and its sqlite storage breaks with
SQLAlchemy 2; ask/tell inside one run keeps the budget equal to the other arms' and the run
checkpointable (the in-memory study is saved with the run's checkpoint).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn

from neffer.perception import RDCNN, TemplateError, turing_analysis, turing_templates
from neffer.tuning.parametrisation import TuringScalars, unstable_modes

__all__ = ["BlackBoxConfig", "BlackBoxTuner"]

_SCALARS = ("mu", "eps", "s", "d1", "d2")


@dataclass(frozen=True)
class BlackBoxConfig:
    """The ``cnn.blackbox`` options. ``ranges`` maps each Turing scalar to its search
    interval ``[low, high]`` (around the hand-set mu=-0.1, eps=1.1, s=1.2, D1=0.1, D2=3)."""

    segment: int = 500
    """Phase-2 iterations per trial (20000 / 500 = 40 trials by default)."""
    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: {
        "mu": (-0.4, 0.0), "eps": (0.7, 1.5), "s": (0.8, 1.6), "d1": (0.02, 0.3),
        "d2": (1.5, 5.0)})

    def __post_init__(self) -> None:
        if isinstance(self.segment, bool) or not isinstance(self.segment, int) or \
                self.segment < 1:
            raise ValueError(f"blackbox.segment must be an int >= 1, got {self.segment!r}")
        if set(self.ranges) != set(_SCALARS):
            raise ValueError(f"blackbox.ranges must name exactly {_SCALARS}, "
                             f"got {sorted(self.ranges)}")
        ranges = {}
        for k in _SCALARS:
            lo, hi = (float(x) for x in self.ranges[k])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"blackbox.ranges.{k} must be [low, high] with low < high, "
                                 f"got {self.ranges[k]!r}")
            ranges[k] = (lo, hi)
        object.__setattr__(self, "ranges", ranges)


class BlackBoxTuner(nn.Module):
    """Optuna search over the Turing scalars of ``net`` during phase 2 of robot ``robot``.

    The tuner interface: ``observe`` each loop iteration (which ticks once per phase-2
    iteration of the tuned robot), ``finish`` when phase 2 ends, ``checkpoint`` /
    ``restore``; ``log`` has one entry per trial.
    """

    def __init__(self, net: RDCNN, config: BlackBoxConfig, *, seed: int = 0,
                 robot: int = 0) -> None:
        super().__init__()
        try:
            import optuna
        except ImportError as exc:  # an optional dependency: say which extra has it
            raise ImportError("cnn=blackbox needs optuna: pip install 'neffer[study]'") from exc
        self.net, self.config, self.robot = net, config, robot
        self.param = TuringScalars(net)  # the hand-set start, and the scalars' bookkeeping
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(direction="maximize",
                                         sampler=optuna.samplers.TPESampler(seed=seed))
        self.study.enqueue_trial(dict(zip(_SCALARS, self.param.theta.tolist(), strict=True)))
        self.iterations = 0
        self.log: list[dict[str, float]] = []
        self.totals = {"trials": 0, "rejected": 0}
        self._trial: Any = None
        self._rf_sum, self._count = 0.0, 0
        self.finished = False
        self._next()

    def observe(self, it: Any, motor_map: Any) -> dict[str, float] | None:
        """One loop :class:`~neffer.loop.Iteration`: where the tuned robot learns its motor
        map (phase 2), one :meth:`tick` with its RF. Returns a finished trial's log entry, or
        None."""
        return self.tick(motor_map, it.rf) if bool(it.modes.learn_mm[self.robot]) else None

    def tick(self, motor_map: Any, rf: torch.Tensor | None = None) -> dict[str, float] | None:
        """One phase-2 iteration of the tuned robot, whose RF(t) (eq. (2)) is ``rf`` (B,);
        at the end of a segment, tell the trial its score and start the next."""
        if self.finished:
            return None
        self.iterations += 1
        if rf is not None:
            self._rf_sum += float(rf[self.robot])
            self._count += 1
        if self._count < self.config.segment:
            return None
        score = self._rf_sum / self._count
        self.study.tell(self._trial, score)
        entry = {"trial": self.totals["trials"], "iteration": self.iterations, "score": score,
                 **self._values(self._trial), "unstable_modes": unstable_modes(self.net)}
        self.log.append(entry)
        self.totals["trials"] += 1
        self._next()
        return entry

    def finish(self) -> None:
        """Phase 2 is over: keep the best trial's templates (the running one is dropped)."""
        if self.finished:
            return
        self.finished = True
        done = [t for t in self.study.trials if t.value is not None]
        if done:
            best = max(done, key=lambda t: t.value)
            self._write(best.params)

    def describe(self) -> dict[str, Any]:
        """The method, for the run's summary."""
        done = [t for t in self.study.trials if t.value is not None]
        best = max(done, key=lambda t: t.value) if done else None
        return {"method": "blackbox", "parametrisation": "turing", "sampler": "optuna TPE",
                "best_score": None if best is None else best.value,
                "best_trial": None if best is None else best.number}

    # ------------------------------------------------------------------ internals
    def _next(self) -> None:
        """Ask for the next proposal inside the Turing regime and settle with it."""
        import optuna

        while True:
            trial = self.study.ask()
            params = {k: trial.suggest_float(k, *self.config.ranges[k]) for k in _SCALARS}
            try:
                ok = turing_analysis(**params, size=self.net.size).ok
            except (TemplateError, ValueError):
                ok = False
            if ok:
                break
            self.study.tell(trial, state=optuna.trial.TrialState.FAIL)
            self.totals["rejected"] += 1
        self._trial = trial
        self._rf_sum, self._count = 0.0, 0
        self._write(params)

    @staticmethod
    def _values(trial: Any) -> dict[str, float]:
        return {k: float(trial.params[k]) for k in _SCALARS}

    @torch.no_grad()
    def _write(self, params: dict[str, float]) -> None:
        a, z = turing_templates(*(params[k] for k in _SCALARS), dtype=torch.float64)
        self.param.theta.copy_(torch.tensor([params[k] for k in _SCALARS],
                                            dtype=torch.float64))
        self.net.A.copy_(a.to(self.net.A.dtype))
        self.net.z.copy_(z.to(self.net.z.dtype))

    def checkpoint(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit (the Optuna study is copied whole)."""
        return {"study": copy.deepcopy(self.study), "trial": self._trial.number,
                "iterations": self.iterations, "rf_sum": self._rf_sum, "count": self._count,
                "log": [dict(e) for e in self.log], "totals": dict(self.totals),
                "finished": self.finished, "theta": self.param.theta.detach().clone()}

    def restore(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`checkpoint`."""
        self.study = copy.deepcopy(state["study"])
        self._trial = next(t for t in self._running() if t.number == state["trial"])
        self.iterations, self._rf_sum, self._count = (state["iterations"], state["rf_sum"],
                                                      state["count"])
        self.log = [dict(e) for e in state["log"]]
        self.totals = dict(state["totals"])
        self.finished = state["finished"]
        theta = state["theta"].tolist()
        self._write(dict(zip(_SCALARS, theta, strict=True)))

    def _running(self) -> list[Any]:
        import optuna

        return [optuna.trial.Trial(self.study, t._trial_id) for t in
                self.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))]
