"""The experimental protocol of paper §3: two learning phases, a frozen evaluation and the
reflex-only control, for B seeds in lockstep, with checkpoints and resume.

1. **Phase 1**, learning of the RF weights only: the robot explores (forward moves) and its
   reflexes fire on USs; every US updates the RF (eqs. (3)-(6)). A robot leaves phase 1 after
   ``phase1_rf_updates`` RF updates (§2.3: "after a prefixed number of RF weight updates"),
   or, with ``phase1_stop="stable"``, once its weights' signs and rank order have held for
   ``phase1_stable_window`` updates (``neffer.protocol.phase1``); at the latest at
   ``phase1_max_iterations`` (then flagged in the summary). Where a pruning is set
   (``prune_lowest`` and the like), the robot then does without the CSs it names, for phase 2
   and the evaluation; ``pruned`` names CSs it does without from the start.
2. **Phase 2**, refinement of the RF and learning of the motor map, for
   ``phase2_iterations``: where no US is sensed the motor map acts, and learns from DRF.
3. **Evaluation**, learning frozen, on the training arena and on each held-out arena, for
   ``eval_iterations`` from the arena's start pose; the motor map acts greedily unless
   ``eval_explore``.

The **control** is a reflex-only robot per seed (phase-1 behaviour continued for as many
iterations as its learner's phases 1 and 2, the same seed, so that its phase 1 is its
learner's), evaluated the same way. The **designed** robot (``protocol.designed``) runs the
hand-designed controller (``neffer.designed``) on the same reflexes, as long and evaluated the
same way: the ceiling. All run in one batch: robot ``r`` is the learner of ``seeds[r]``, robot
``n + r`` its control, then (``k`` groups before it) robot ``k n + r`` its designed robot.

Every ``checkpoint_every`` iterations the whole state (world, learners, random streams, the
records so far) is saved; a run resumed from any checkpoint repeats the uninterrupted run bit
for bit, and taking a checkpoint does not change the run.
"""


from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neffer._rng import RobotRNG
from neffer.loop import Agent, Iteration, Loop, Modes
from neffer.policies import NO_POLICY
from neffer.protocol.checkpoint import (
    CHECKPOINT,
    Interrupted,
    load_checkpoint,
    save_checkpoint,
)
from neffer.protocol.config import ProtocolConfig, claims_hold
from neffer.protocol.loggers import CsvLogger, MetricsLogger
from neffer.protocol.phase1 import Stability, choose_pruned
from neffer.protocol.records import Records, metric_columns
from neffer.sensing import pruned_mask
from neffer.world import Layout, WorldBatch, WorldConfig

__all__ = ["Experiment"]


@dataclass
class _Progress:
    """Where the run stands: the stage, the iteration in it, and each robot's phase."""

    stage: int = 0
    t: int = 0
    phase: torch.Tensor | None = None  # (B,) 1 or 2 (controls stay 1)
    switch: torch.Tensor | None = None  # (B,) iteration of the switch to phase 2 (-1: none)
    end: torch.Tensor | None = None  # (B,) iteration at which the robot's training ends
    reached: torch.Tensor | None = None  # (B,) bool: phase 1 reached its RF updates
    pruned: torch.Tensor | None = None  # (B, 9) bool: the CSs each robot does without
    m_switch: torch.Tensor | None = None  # (B, 9) the RF weights when phase 1 ended
    updates_switch: torch.Tensor | None = None  # (B,) RF updates when phase 1 ended

    def state_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Experiment:
    """The protocol for ``seeds`` (one learner, and one control if ``protocol.control``, per
    seed), built from its parts.

    Args:
        make_agent: ``make_agent(batch_size)`` -> :class:`~neffer.loop.Agent` with a reward
            function and a motor map for that many robots (initialised by the experiment
            from the robots' random streams).
        world_config: the world's :class:`~neffer.world.WorldConfig`.
        layout: the training arena; ``eval_layouts`` the held-out ones by name.
        seeds: one int per learner.
        protocol: the :class:`ProtocolConfig`.
        run_dir: where the metrics and ``checkpoint.pt`` go (None: nothing written).
        fingerprint: a plain dict identifying the run's config, saved in each checkpoint and
            compared on resume.
        logger: where the metrics rows go (:mod:`neffer.protocol.loggers`); default
            ``metrics.csv``.
        pruned: names of ``world_config.cs_names`` that every robot does without from the
            start (``sensing.pruned``).
        streams: the seed of each learner's random streams (None: its seed). Learners of
            one stream meet the same random numbers: the common random numbers of the
            candidates of a CMA-ES generation (``neffer.evolution``), whose robots
            are labelled apart by ``seeds`` and learn from the same draws.
    """

    def __init__(self, *, make_agent: Callable[[int], Agent], world_config: WorldConfig,
                 layout: Layout, eval_layouts: Mapping[str, Layout], seeds: Sequence[int],
                 protocol: ProtocolConfig, run_dir: str | Path | None = None,
                 fingerprint: Mapping[str, Any] | None = None,
                 logger: MetricsLogger | None = None, pruned: Sequence[str] = (),
                 streams: Sequence[int] | None = None) -> None:
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("seed: at least one seed is needed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seed: the seeds must differ, got {self.seeds}")
        self.streams = self.seeds if streams is None else [int(s) for s in streams]
        if len(self.streams) != len(self.seeds):
            raise ValueError(f"streams: one per seed ({len(self.seeds)}), got "
                             f"{len(self.streams)}")
        self.protocol = protocol
        self.cs_names, self.rf_keys = world_config.cs_names, world_config.rf_keys
        n_cs = len(self.cs_names)
        start_pruned = pruned_mask(pruned, cs_names=self.cs_names)
        rule, n_prune = protocol.prune
        if n_prune + int(start_pruned.sum()) > n_cs:
            raise ValueError(f"protocol.prune_{rule}: {n_prune} CSs to prune after phase 1, but "
                             f"only {n_cs - int(start_pruned.sum())} are left after "
                             f"sensing.pruned={list(pruned)}")
        self.n = n = len(self.seeds)
        self.groups = ["learner"] + (["control"] if protocol.control else []) + (
            ["designed"] if protocol.designed else [])
        self.batch_size = n * len(self.groups)
        self.world_config, self.layout = world_config, layout
        self.eval_layouts = {"training": layout, **dict(eval_layouts)}
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.fingerprint = dict(fingerprint or {})
        self.logger = logger if logger is not None else CsvLogger()
        self.agent = make_agent(self.batch_size)
        if self.agent.reward is None or self.agent.motor_map is None or self.agent.net is None:
            raise ValueError("the experiment needs an Agent with net, reward and motor_map")
        if self.agent.tuner is not None and self.agent.encoder.name != "turing":
            # the tuners tune the templates through the settled pattern the motor map reads
            raise ValueError(f"Agent.tuner tunes the templates through the settled pattern "
                             f"(Encoder('turing')); the motor map reads the "
                             f"{self.agent.encoder.name!r} code")
        robot_seeds = self.streams * len(self.groups)
        self.rng = RobotRNG(robot_seeds)
        # initial weights from each robot's own stream: a control starts as its learner
        self.agent.reward.reset_parameters(uniform=self.rng.uniform(n_cs))
        mm = self.agent.motor_map
        self.agent.motor_map.reset_parameters(
            uniform=self.rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
        self.agent.reward.prune(start_pruned.expand(self.batch_size, -1).clone())
        self.stages = ["train"] + [f"eval_{a}" for a in self.eval_layouts]
        segs = ["phase_1", "phase_2", "control", "designed"]
        for a in self.eval_layouts:
            segs += [f"eval_{a}", f"control_eval_{a}", f"designed_eval_{a}"]
        self.records = Records(segs, self.batch_size, world_config.obstacle_names,
                               settles=self.agent.encoder.needs_settle)
        group = torch.arange(self.batch_size) // n
        self.learner = group == 0
        self.designed = (group == self.groups.index("designed") if protocol.designed
                         else torch.zeros(self.batch_size, dtype=torch.bool))
        b = self.batch_size
        self.progress = _Progress(phase=torch.ones(b, dtype=torch.int64),
                                  switch=torch.full((b,), -1, dtype=torch.int64),
                                  end=torch.full((b,), -1, dtype=torch.int64),
                                  reached=torch.zeros(b, dtype=torch.bool),
                                  pruned=start_pruned.expand(b, -1).clone(),
                                  m_switch=torch.full((b, n_cs), float("nan"),
                                                      dtype=torch.float64),
                                  updates_switch=torch.full((b,), -1, dtype=torch.int64))
        self.stability = Stability(b, n_cs, protocol.phase1_stable_tol)
        self.loop: Loop | None = None
        self._csv_rows = 0
        self._stop: str | None = None

    # ------------------------------------------------------------------------ running
    def run(self, *, resume: bool = False, progress_bar: bool = True) -> list[dict[str, Any]]:
        """Run (or resume from ``run_dir/checkpoint.pt``) to the end; return one summary per
        seed. SIGINT/SIGTERM stop the run at the end of the iteration under way and raise
        :class:`Interrupted`; the last checkpoint stays on disk for ``resume``."""
        if resume:
            self._load_checkpoint()
            # the checkpoint follows the log of its iteration: the next step is the first unlogged
            self.logger.open(self.run_dir, resume=(self._csv_rows, self._log_step() + 1),
                             columns=metric_columns(self.rf_keys))
        elif self.run_dir is not None:  # a new run: nothing of an older one in its files
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / CHECKPOINT).unlink(missing_ok=True)
            self.logger.open(self.run_dir, columns=metric_columns(self.rf_keys))
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for s in old:
                signal.signal(s, self._on_signal)
        except ValueError:  # not the main thread: no signal handling
            old = {}
        try:
            while self.progress.stage < len(self.stages):
                self._run_stage(progress_bar)
                if self._stop:
                    raise Interrupted(f"run interrupted by {self._stop}")
                if self.stages[self.progress.stage] == "train" and self.agent.tuner is not None:
                    self.agent.tuner.finish()  # phase 2 is over: the templates to evaluate
                self.progress.stage += 1
                self.progress.t = 0
                self.loop = None
            self._checkpoint()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            if self.run_dir is not None:
                self.logger.close()
        return self.summaries()

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._stop:  # a second signal: stop now
            raise KeyboardInterrupt
        self._stop = signal.Signals(signum).name

    def _stage_world(self) -> WorldBatch:
        name = self.stages[self.progress.stage]
        layout = self.layout if name == "train" else self.eval_layouts[name[len("eval_"):]]
        return WorldBatch(layout, batch_size=self.batch_size, config=self.world_config)

    def _run_stage(self, progress_bar: bool) -> None:
        from tqdm import tqdm

        stage = self.stages[self.progress.stage]
        p = self.protocol
        if self.loop is None and stage != "train" and self._stage_done(stage):
            return  # an evaluation of 0 iterations: no world to build
        if self.loop is None:
            self.loop = Loop(self._stage_world(), self.agent, self.rng, self.progress.pruned)
            if self.progress.stage == 0 and self.progress.t == 0:
                self._checkpoint()  # an interrupt before the first periodic one restarts here
        seg_index = {s: i for i, s in enumerate(self.records.segments)}
        bar = self._bar(stage, tqdm, progress_bar)
        try:
            while not self._stage_done(stage):
                modes, seg, active = self._modes(stage, seg_index)
                t0 = time.perf_counter()
                it = self.loop.step(modes)
                if self.agent.tuner is not None:
                    self.agent.tuner.observe(it, self.agent.motor_map)
                wall = time.perf_counter() - t0
                self.records.add(seg, active, it, wall)
                if stage == "train":
                    self._track(it)
                else:
                    self.records.track_eval(stage, it)
                self.progress.t += 1
                switched = (stage == "train" and self._advance_phases(it)
                            and self._phase1_over())
                if switched:  # every learner in phase 2: its bar, of a known length, counts
                    bar.close()  # from the next iteration on
                    bar = self._bar(stage, tqdm, progress_bar)
                if self.progress.t % p.log_every == 0:
                    self._log(stage, it, active)
                if not switched:
                    self._bar_update(stage, bar)
                if self.progress.t % p.checkpoint_every == 0:
                    self._checkpoint()
                if self._stop:
                    return
        finally:
            bar.close()

    def _phase1_over(self) -> bool:
        return bool((self.progress.phase[self.learner] == 2).all())

    def _phase1_count(self) -> int:
        """Phase 1's progress: the RF updates of the slowest learner still in phase 1."""
        pr = self.progress
        left = self.learner & (pr.phase == 1)
        if not bool(left.any()):
            return self.protocol.phase1_rf_updates
        return int(self.agent.reward.n_updates[left].min())

    def _bar(self, stage: str, tqdm: Any, enabled: bool) -> Any:
        """The stage's progress bar, its total right from its start: an evaluation's
        iterations; in training, phase 1 as the slowest learner's RF updates (of
        ``phase1_rf_updates``; no total for the ``stable`` stop, whose length no count
        says), then phase 2 as its iterations."""
        p, kw = self.protocol, {"disable": not enabled, "leave": False, "dynamic_ncols": True}
        if stage != "train":
            return tqdm(total=p.eval_iterations, initial=self.progress.t, desc=stage,
                        unit="it", **kw)
        if not self._phase1_over():
            if p.phase1_stop != "updates":  # no count says how long the stable stop takes
                return tqdm(total=None, initial=self.progress.t, desc="phase 1", unit="it",
                            **kw)
            return tqdm(total=p.phase1_rf_updates,
                        initial=min(self._phase1_count(), p.phase1_rf_updates),
                        desc="phase 1 (RF updates)", unit="update", **kw)
        end = int(self.progress.end.max())
        return tqdm(total=p.phase2_iterations,
                    initial=max(0, self.progress.t - (end - p.phase2_iterations)),
                    desc="phase 2", unit="it", **kw)

    def _bar_update(self, stage: str, bar: Any) -> None:
        # a bar that shows nothing costs nothing; the phase-1 bar (the one counting RF
        # updates) reads the learners' counts, every other bar counts iterations
        if bar.disable:
            return
        if bar.unit == "update":
            n = self._phase1_count()
            if n != bar.n:
                bar.update(n - bar.n)
        else:
            bar.update(1)

    def _stage_total(self, stage: str) -> int:
        """The iterations of a stage: in training, the last robot's end once every learner
        is in phase 2, before that the most the stage can take (phase 1 ends when a robot
        reaches its RF updates, at the latest at ``phase1_max_iterations``)."""
        p = self.protocol
        if stage != "train":
            return p.eval_iterations
        end = self.progress.end
        if bool((end >= 0).all()):
            return int(end.max())
        return p.phase1_max_iterations + p.phase2_iterations

    def _log_step(self) -> int:
        """The iteration counted over the stages so far (train, then each evaluation): the
        global step of the metrics."""
        done = self.stages[:self.progress.stage]
        return sum(self._stage_total(s) for s in done) + self.progress.t

    def _stage_done(self, stage: str) -> bool:
        t = self.progress.t
        if stage != "train":
            return t >= self.protocol.eval_iterations
        end = self.progress.end
        return bool(((end >= 0) & (t >= end)).all())

    def _modes(self, stage: str, seg_index: Mapping[str, int]
               ) -> tuple[Modes, torch.Tensor, torch.Tensor]:
        b, lr, dz = self.batch_size, self.learner, self.designed
        none = torch.zeros(b, dtype=torch.bool)
        if stage == "train":
            end = self.progress.end
            active = (end < 0) | (self.progress.t < end)
            phase2 = lr & (self.progress.phase == 2) & active
            modes = Modes(learn_rf=active & ~dz, policy=self._policy(phase2), learn_mm=phase2,
                          explore_mm=phase2)
            seg = torch.where(lr, torch.where(self.progress.phase == 2, seg_index["phase_2"],
                                              seg_index["phase_1"]),
                              torch.where(dz, seg_index["designed"], seg_index["control"]))
            return modes, seg, active
        arena = stage[len("eval_"):]
        explore = lr if self.protocol.eval_explore else none
        modes = Modes(learn_rf=none, policy=self._policy(lr), learn_mm=none, explore_mm=explore)
        seg = torch.where(lr, seg_index[f"eval_{arena}"],
                          torch.where(dz, seg_index[f"designed_eval_{arena}"],
                                      seg_index[f"control_eval_{arena}"]))
        return modes, seg, torch.ones(b, dtype=torch.bool)

    def _policy(self, map_acts: torch.Tensor) -> torch.Tensor:
        """``Modes.policy``: the learner's policy (``Agent.learner_policy``: the motor map, or
        the scripted turn of that arm) where ``map_acts``, the designed controller for the
        designed robots, none (the explorative move) elsewhere."""
        agent = self.agent
        policy = torch.where(map_acts, agent.policy_index(agent.learner_policy), NO_POLICY)
        if self.protocol.designed:
            policy = torch.where(self.designed, agent.policy_index("designed"), policy)
        return policy

    def _advance_phases(self, it: Iteration) -> bool:
        """Learners whose phase 1 is over by its stop criterion (or the cap) switch to phase 2,
        with their pruning; the other robots of their seed get the same end and the same
        pruning. Returns whether any switched."""
        pr, p, t = self.progress, self.protocol, self.progress.t
        reward = self.agent.reward
        updates = reward.n_updates
        in_phase1 = self.learner & (pr.phase == 1)
        if p.phase1_stop == "stable":
            streak = self.stability.update(reward.m, it.rf_updated & in_phase1)
            stopped = streak >= p.phase1_stable_window
        else:
            stopped = updates >= p.phase1_rf_updates
        due = in_phase1 & (stopped | (t >= p.phase1_max_iterations))
        if not bool(due.any()):
            return False
        pr.reached |= due & stopped
        pr.phase = torch.where(due, 2, pr.phase)
        pr.switch = torch.where(due, t, pr.switch)
        pr.m_switch = torch.where(due[:, None], reward.m, pr.m_switch)
        pr.updates_switch = torch.where(due, updates, pr.updates_switch)
        pr.end = torch.where(due, t + p.phase2_iterations, pr.end)
        groups = len(self.groups)
        pr.end = pr.end[:self.n].repeat(groups)  # the other groups end with theirs
        rule, n_prune = p.prune
        if n_prune > 0:  # the learners due now choose; a seed's other robots follow
            rows = due[:self.n].nonzero().squeeze(1)
            chosen = pr.pruned[:self.n].clone()
            chosen[rows] = choose_pruned(rule, n_prune, reward.m[rows], chosen[rows],
                                         [self.streams[i] for i in rows.tolist()],
                                         p.prune_draw)
            mine = due[:self.n, None].repeat(groups, 1)
            pr.pruned = torch.where(mine, chosen.repeat(groups, 1), pr.pruned)
            reward.prune(pr.pruned)
            self.loop.set_pruned(pr.pruned)
        return True

    def _track(self, it: Iteration) -> None:
        n = self.n
        pose = it.result.pose[:n]
        row = np.empty((n, 5), dtype=np.float32)
        row[:, 0:2] = pose[:, :2].numpy()
        row[:, 2] = self.progress.phase[:n].numpy()
        row[:, 3] = it.result.collided[:n].numpy()
        row[:, 4] = it.result.found[:n].numpy()
        self.records.track(row)

    def _log(self, stage: str, it: Iteration, active: torch.Tensor) -> None:
        """Rows of the metrics for the robots active now; also the RF weight history."""
        m = self.agent.reward.m
        t = self.progress.t
        if stage == "train":
            w = np.concatenate([np.full((self.batch_size, 1), t), m.numpy()], axis=1)
            self.records.weights.append(w.astype(np.float64))
        if self.run_dir is None:
            self.records.interval.zero_()
            return
        interval = self.records.interval
        settle = it.settle_time  # None: the encoder reads no settled pattern, a NaN column
        rows = []
        for r in active.nonzero().squeeze(1).tolist():
            role = self.groups[r // self.n]
            if stage == "train":
                phase = f"phase_{int(self.progress.phase[r])}" if role == "learner" else role
            else:
                phase = stage if role == "learner" else f"{role}_{stage}"
            rows.append([stage, t, self.seeds[r % self.n], role,
                         phase, int(interval[0, r]), int(interval[1, r]),
                         float(it.rf[r]), float(it.drf[r]), *m[r].tolist(), int(it.winner[r]),
                         math.nan if settle is None else float(settle[r])])
        interval.zero_()
        self.logger.write(self._log_step(), rows)
        self._csv_rows += len(rows)

    # ---------------------------------------------------------------------- checkpoints
    def _checkpoint(self) -> None:
        """Save everything, each piece once (when there is a run_dir): within a stage the
        loop's state holds the world, the learners and the random streams; between stages
        the learners and the streams are saved on their own."""
        if self.run_dir is None:
            return
        agent = self.agent
        state = {"fingerprint": self.fingerprint, "seeds": self.seeds,
                 "progress": self.progress.state_dict(), "records": self.records.state_dict(),
                 "csv_rows": self._csv_rows, "stability": self.stability.state_dict(),
                 "tuner": agent.tuner.checkpoint() if agent.tuner is not None else None}
        if self.loop is not None:
            state["loop"] = self.loop.state_dict()
        else:
            state["learners"] = {"reward": agent.reward.state_dict(),
                                 "motor_map": agent.motor_map.state_dict(),
                                 "rng": self.rng.get_state()}
        self.logger.flush()  # what the checkpoint counts as logged is on disk before it
        save_checkpoint(state, self.run_dir)

    def _load_checkpoint(self) -> None:
        state = load_checkpoint(self.run_dir, self.fingerprint)
        for k, v in state["progress"].items():
            setattr(self.progress, k, v)
        self.records.load_state_dict(state["records"])
        if self.agent.tuner is not None:
            self.agent.tuner.restore(state["tuner"])
        self._csv_rows = state["csv_rows"]  # rows logged (metrics.csv or not) before it
        if "stability" in state:
            self.stability.load_state_dict(state["stability"])
        if "loop" in state:
            self.loop = Loop(self._stage_world(), self.agent, self.rng, self.progress.pruned)
            self.loop.load_state_dict(state["loop"])
        else:
            learners = state["learners"]
            self.agent.reward.load_state_dict(learners["reward"])
            self.agent.motor_map.load_state_dict(learners["motor_map"])
            self.rng.set_state(learners["rng"])

    # ------------------------------------------------------------------------- summaries
    def summaries(self) -> list[dict[str, Any]]:
        """One summary per seed (see the README for the keys)."""
        out = []
        rec, pr = self.records, self.progress
        m = self.agent.reward.m
        for i, seed in enumerate(self.seeds):
            weights = dict(zip(self.rf_keys, m[i].tolist(), strict=True))
            s: dict[str, Any] = {
                "seed": seed,
                "rf_weights": weights,
                "claims": claims_hold(weights),
                "phase_switch_iteration": int(pr.switch[i]),
                "phase1_reached_rf_updates": bool(pr.reached[i]),
                "phase1_stop": self.protocol.phase1_stop,
                "phase1_rf_update_count": int(pr.updates_switch[i]),
                "phase1_rf_weights": dict(zip(self.rf_keys, pr.m_switch[i].tolist(), strict=True)),
                "pruned": [c for c, x in zip(self.cs_names, pr.pruned[i].tolist(), strict=True)
                           if x],
                "phase_1": rec.segment("phase_1", i),
                "phase_2": rec.segment("phase_2", i),
            }
            for a in self.eval_layouts:
                s[f"eval_{a}"] = rec.segment(f"eval_{a}", i)
            if self.protocol.control:
                c = self.groups.index("control") * self.n + i
                cw = dict(zip(self.rf_keys, m[c].tolist(), strict=True))
                s["control"] = {**rec.segment("control", c), "rf_weights": cw,
                                "claims": claims_hold(cw)}
                for a in self.eval_layouts:
                    s[f"control_eval_{a}"] = rec.segment(f"control_eval_{a}", c)
            if self.protocol.designed:
                d = self.groups.index("designed") * self.n + i
                s["designed"] = rec.segment("designed", d)
                for a in self.eval_layouts:
                    s[f"designed_eval_{a}"] = rec.segment(f"designed_eval_{a}", d)
            s["motor_map_winners"] = int((self.agent.motor_map.wins[i] > 0).sum())
            out.append(s)
        return out

    def weight_history(self) -> np.ndarray:
        """(K, B, 10): iteration and the nine RF weights of every robot at each log point of
        the training stage."""
        if not self.records.weights:
            return np.zeros((0, self.batch_size, 1 + len(self.rf_keys)))
        return np.stack(self.records.weights)
