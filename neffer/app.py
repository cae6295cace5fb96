"""The Hydra entry point: ``python -m neffer`` / ``neffer`` (``make run``).

``task=experiment`` (the default) runs the paper's experiment (``neffer.protocol``) and writes
into the run directory:

- ``metrics.csv`` (``logger=csv``, the default): a row per robot every ``protocol.log_every``
  iterations; ``logger=tensorboard``: the same as TensorBoard event files under
  ``tensorboard/`` (:mod:`neffer.protocol.loggers`);
- ``summary.json`` (strict JSON: a statistic without data is ``null``): per seed, the learned
  RF weights, which claims of Fig. 4 hold, and for phase 1, phase 2, each frozen evaluation
  and the reflex-only control: iterations, targets and collisions per 1000 iterations,
  distinct patterns, settle statistics (null where the encoder runs no settle), wall time;
  ``partial`` (true for an interrupted run, with ``stopped_at`` and ``interrupted``, the
  command that continues it);
- ``rf_weights.png``: the Fig. 4 analogue; ``trajectory.png``: the learner's path;
- ``checkpoint.pt``: the last checkpoint (``resume=<run dir>`` continues from it, with the
  overrides the run was started with, read from its ``.hydra/overrides.yaml``);
- with ``cnn=evolved``: ``evolution/`` (the search's state and each generation's training
  metrics and checkpoint), ``evolution.json`` (every candidate: its scalars, its fitness on
  the training layouts, its validation score, the one selected) and ``templates.pt``.

``task=demo`` runs the perception demo (settle sensor-like inputs, report the vocabulary).
``--help`` is the app's own (``hydra.help`` in ``conf/config.yaml``: the config groups and
their options, the common overrides, the outputs); ``--version`` prints neffer's version. An
arena of one's own is an option of the ``arena`` group in a ``--config-dir``.
Every config value can be overridden on the command line or swept with ``--multirun``; the
start callback (:class:`ConfigCheck`) builds every block before anything is written, so a bad
value exits with status 2 and a message naming the key, and then compiles the run's kernels
(:func:`warm_up`): the first run after an install says so and takes about a minute longer;
Ctrl-C there ends the run at once, before its directory exists.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import logging
import os
import shlex
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from numba.core import event as numba_event
from omegaconf import DictConfig, OmegaConf

from neffer.cli import config_dirs_of, version
from neffer.config import (
    CONF_SEARCH_PATH,
    Components,
    ConfigError,
    build,
    register_configs,
    to_plain,
)
from neffer.evolution import FOLDER, STATE, Evolution
from neffer.perception import TemplateBank, turing_analysis
from neffer.perception.settle import settle
from neffer.protocol import (
    CHECKPOINT,
    METRICS,
    Experiment,
    Interrupted,
    ResumeError,
    make_logger,
)
from neffer.protocol.checkpoint import load_checkpoint
from neffer.protocol.summary import SUMMARY, Summary, arena_verdicts, strict_json, verdict_lines
from neffer.sensing import afferent_map, sensor_like
from neffer.tuning import TuringScalars, save_templates, unstable_modes
from neffer.tuning.bank import TEMPLATES_DIR

__all__ = ["ConfigCheck", "config_dirs", "group_options", "main", "resume_arguments",
           "run_demo", "run_experiment", "version", "warm_up"]

EXIT_CONFIG = 2
EXIT_INTERRUPTED = 130
_TIMING_SUFFIX = "wall_time_s"


def _run_dir(resume: str | None) -> str:
    """``hydra.run.dir``: the resumed run's directory, or a new one that no other run shares
    (date, time, microseconds and the process id)."""
    if resume:
        return str(resume)
    now = datetime.datetime.now()
    return f"outputs/{now:%Y-%m-%d_%H-%M-%S}-{now:%f}-{os.getpid()}"


def group_options(group: str, width: int = 96, indent: int = 17) -> str:
    """``${neffer_options:<group>}`` of the help template where Hydra renders it: the group's
    options as the shipped tree has them (``neffer.cli.help_text`` renders the app's own
    ``--help``, marking the selected ones)."""
    from neffer.cli import group_files, options_line

    return options_line(group_files().get(group, []), None, width, indent)


OmegaConf.register_new_resolver("neffer_run_dir", _run_dir, use_cache=True, replace=True)
OmegaConf.register_new_resolver("neffer_options", group_options, replace=True)
register_configs()


class ConfigCheck(Callback):
    """Before Hydra creates the run directory: builds every block of the composed config (a
    bad value ends the run with a message naming the key, exit status 2), then compiles the
    task's kernels (:func:`warm_up`; Ctrl-C there ends the run with status 130, nothing
    written)."""

    def _check(self, config: DictConfig) -> None:
        try:
            parts = build(config, config_dirs=config_dirs(config.hydra))
        except ConfigError as exc:
            print(f"neffer: config error: {exc}", file=sys.stderr)
            sys.exit(EXIT_CONFIG)
        with _exit_on_sigint():
            warm_up(parts, task=config.task.name)

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._check(config)


_INTERRUPTED_COMPILING = "\nneffer: interrupted while compiling kernels; nothing was written"


class _exit_on_sigint:  # noqa: N801  (a context manager, named for what it does)
    """While compiling, before anything is written: Ctrl-C ends the process at once (status
    130). A KeyboardInterrupt would not do: raised while a finalizer runs (llvmlite frees
    objects all through a compilation), Python prints it as ignored and goes on."""

    def __enter__(self) -> None:
        import signal
        import threading

        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._stop)

    @staticmethod
    def _stop(signum: int, frame: Any) -> None:
        print(_INTERRUPTED_COMPILING, file=sys.stderr, flush=True)
        os._exit(EXIT_INTERRUPTED)

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        if exc_type is KeyboardInterrupt:  # a SIGINT raised before the handler was in place
            print(_INTERRUPTED_COMPILING, file=sys.stderr, flush=True)
            sys.exit(EXIT_INTERRUPTED)


def config_dirs(hydra_cfg: Any) -> list[str]:
    """The directories of a Hydra config's search path (``hydra.runtime.config_sources`` of
    schema ``file``: a ``--config-dir``, a ``hydra.searchpath`` entry), where
    ``protocol.eval_arenas`` finds arenas beside the shipped ones."""
    sources = OmegaConf.select(hydra_cfg, "runtime.config_sources") or []
    return [str(s.path) for s in sources if s.schema == "file" and s.path]


def fingerprint(cfg: DictConfig) -> dict[str, Any]:
    """The run's config as plain data, without ``resume``, ``figures`` (what the run draws
    changes nothing it computes) and Hydra's own node: what a resumed run must share with
    the checkpoint."""
    plain = to_plain(cfg)
    for key in ("hydra", "resume", "figures"):
        plain.pop(key, None)
    return plain


# ---------------------------------------------------------------------------------- warm-up
COMPILING = "neffer: compiling kernels (once per install, ~1 min) ..."
"""What :func:`warm_up` prints when numba compiles (its on-disk cache is cold)."""


class _CompileNotice(numba_event.Listener):
    """Prints :data:`COMPILING` once, at the first real compilation while it is registered:
    numba fires ``numba:compile`` on a cache miss only, never for a kernel it loads from its
    on-disk cache."""

    def __init__(self) -> None:
        self.t0: float | None = None

    def on_start(self, event: Any) -> None:
        if self.t0 is None:
            self.t0 = time.perf_counter()
            print(COMPILING, end="", file=sys.stderr, flush=True)

    def on_end(self, event: Any) -> None:
        pass

    def __enter__(self) -> _CompileNotice:
        numba_event.register("numba:compile", self)
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        numba_event.unregister("numba:compile", self)
        if self.t0 is not None and exc_type is None:
            print(f" done in {time.perf_counter() - self.t0:.0f} s", file=sys.stderr,
                  flush=True)


def warm_up(parts: Components, task: str = "experiment") -> bool:
    """Compile, or load from numba's on-disk cache, every kernel the task will call: for the
    experiment a few iterations of its blocks on a throwaway batch of its size (learning and
    exploring, then frozen), for the demo one settle. Kernels are cached on disk
    (``cache=True``), so only the first run after an install (or after a kernel's source
    changed) compiles; it then prints :data:`COMPILING` once. Returns whether it compiled."""
    import dataclasses

    from neffer import Loop, Modes, RobotRNG, WorldBatch

    with _CompileNotice() as notice, torch.no_grad():
        if task == "demo":
            w = parts.world
            cs = sensor_like(2, torch.Generator().manual_seed(0), scaling=w.scaling,
                             obstacle_range=w.obstacle_range, target_range=w.target_range,
                             n_obstacle=len(w.sensors))
            settle(parts.net, afferent_map(cs, size=parts.net.size, cells=w.afferent_cells),
                             **parts.settle)
        else:
            b = len(parts.seeds) * (2 if parts.protocol.control else 1)
            agent = dataclasses.replace(parts, tuning=None).make_agent(b)
            loop = Loop(WorldBatch(parts.layout, batch_size=b, config=parts.world), agent,
                        RobotRNG(list(range(b))))
            mm = agent.policy_index("motor_map")
            learning = Modes.fill(b, learn_rf=True, policy=mm, learn_mm=True, explore_mm=True)
            for _ in range(3):  # the motor map learns from its previous action
                loop.step(learning)
            loop.step(Modes.fill(b, policy=mm))
    return notice.t0 is not None


# ----------------------------------------------------------------------------- experiment
def run_experiment(cfg: DictConfig, out_dir: Path, *, progress_bar: bool = True,
                   config_dirs: Sequence[str | Path] = ()) -> dict[str, Any]:
    """The paper's experiment with the composed config; writes the outputs listed in the
    module docstring into ``out_dir`` and returns the summary. ``config_dirs``: the run's
    extra config directories, where ``protocol.eval_arenas`` finds arenas of its own."""
    parts = build(cfg, config_dirs=config_dirs)
    torch.set_num_threads(parts.threads)
    if cfg.get("resume"):
        done = _finished_summary(out_dir, parts, fingerprint(cfg))
        if done is not None:  # nothing to continue: the run's outputs stay as they are
            print(f"neffer: the run in {out_dir} has finished (summary.json"
                  f"{'' if parts.suite.empty else ', evaluation.json'}); nothing to resume")
            return done
    out_dir.mkdir(parents=True, exist_ok=True)
    evolved = None
    if parts.evolution is not None:  # the search first: the run's seeds learn with its pick
        parts, evolved = _evolve(parts, out_dir, resume=bool(cfg.get("resume")),
                                 progress_bar=progress_bar)
    logger = make_logger(parts.logger)
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=parts.seeds,
                     protocol=parts.protocol, run_dir=out_dir, fingerprint=fingerprint(cfg),
                     logger=logger, pruned=parts.pruned)
    t0 = time.perf_counter()
    interrupted = None
    try:
        # an evolved run interrupted in its search has no checkpoint of its own yet
        runs = exp.run(resume=bool(cfg.get("resume")) and (out_dir / CHECKPOINT).is_file(),
                       progress_bar=progress_bar)
    except Interrupted as exc:
        interrupted = str(exc)
        runs = exp.summaries()
    wall = time.perf_counter() - t0
    templates, own_templates = _templates_summary(exp.agent, parts.templates)
    job: dict[str, Any] = {"wall_time_s": wall, "templates": templates,
                           "partial": interrupted is not None}
    if exp.agent.tuner is not None:
        job["tuning"], own_tuning = _write_tuning(exp.agent.tuner, exp.seeds, out_dir)
    else:
        own_tuning = None
    if evolved is not None:
        job["tuning"] = evolved.describe()
    if own_templates is not None:  # each seed's own templates (and tuner) in its record
        runs = [{**r, "templates": own_templates[i],
                 **({"tuning": own_tuning[i]} if own_tuning is not None else {})}
                for i, r in enumerate(runs)]
    hint = f"continue with: {resume_command(out_dir)}"
    if interrupted:
        stage = exp.stages[min(exp.progress.stage, len(exp.stages) - 1)]
        job["stopped_at"] = {"stage": stage, "iteration": int(exp.progress.t)}
        job["interrupted"] = f"{interrupted}; {hint}"
    summary = Summary.from_runs(runs, **job)
    if parts.suite.empty:  # else the suite's verdict, below, once it has run
        summary = dataclasses.replace(summary, verdict={"on": "arenas", "seeds": [
            {"seed": r.seed, "arenas": arena_verdicts(r)} for r in summary.runs]})
    written_summary = summary.write(out_dir / SUMMARY)
    evaluated = None
    if interrupted is None and not parts.suite.empty:
        # the training's summary is on disk first: a Ctrl-C in the suite loses nothing (a
        # resume of the finished run evaluates again)
        evaluated = _evaluate_suite(parts, exp, out_dir, progress_bar)
        from neffer.evaluation.trained import verdict as suite_verdict

        summary = dataclasses.replace(
            summary, evaluation={k: evaluated[k] for k in (
                "suite", "levels", "procedural_levels", "by_level", "primary_endpoint",
                "fallback_layouts", "wall_time_s") if k in evaluated},
            verdict={"on": "suite", **suite_verdict(evaluated)})
        written_summary = summary.write(out_dir / SUMMARY)
    written = _write_figures(parts, exp, summary, out_dir, interrupted is not None) \
        if parts.figures else []
    if evaluated is not None:
        written += evaluated.pop("figures")
    _print_experiment(summary, out_dir, logger.output, evaluated, _short_list(written))
    if interrupted:
        where = summary.stopped_at
        print(f"neffer: {interrupted} at {where['stage']} iteration {where['iteration']} "
              f"(summary.json is partial); {hint}", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    return written_summary


def _write_figures(parts: Components, exp: Experiment, summary: Summary, out_dir: Path,
                   interrupted: bool) -> list[str]:
    """The run's figures in ``out_dir`` (``figures=true``): the RF weights, the learning
    curves, each seed's training path and the first seed's frozen paths per arena; returns
    the names written."""
    from neffer.viz.plots import (
        eval_trajectories_png,
        learning_curves,
        learning_curves_png,
        rf_weights_png,
        trajectory_png,
    )

    runs = summary.runs
    partial = " (partial)" if interrupted else ""
    history = exp.weight_history()[:, : exp.n]
    rf_weights_png(out_dir / "rf_weights.png", history, parts.world.rf_keys,
                   [r.phase_switch_iteration for r in summary.runs], parts.seeds,
                   title=(f"seed {parts.seeds[0]}" if len(runs) == 1 else
                          f"{len(runs)} seeds") + partial)
    written: list[str] = ["rf_weights.png"]
    metrics_csv = out_dir / "metrics.csv"
    if metrics_csv.is_file() and learning_curves_png(
            out_dir / "learning_curves.png", learning_curves(metrics_csv),
            [r.phase_switch_iteration for r in summary.runs],
            title=f"{len(runs)} seed(s): targets and collisions per 1000 training iterations "
                  f"(band: lowest to highest seed){partial}"):
        written.append("learning_curves.png")
    traj = exp.records.trajectory_array()
    for i, seed in enumerate(parts.seeds):
        name = "trajectory.png" if i == 0 else f"trajectory_seed{seed}.png"
        if traj.shape[0]:
            written.append(name)
            trajectory_png(out_dir / name, parts.layout, parts.world, traj[:, i],
                           title=f"{parts.layout.name}, seed {seed}: {traj.shape[0]} training "
                                 f"iterations (phase 2 from "
                                 f"{summary.runs[i].phase_switch_iteration})"
                                 f"{partial}")
    for name in parts.eval_layouts:
        track = exp.records.eval_track(f"eval_{name}")
        if track.shape[0]:
            written.append(f"eval_{name}.png")
            n = exp.n
            paths = {role: track[:, g * n] for g, role in enumerate(exp.groups)}
            eval_trajectories_png(out_dir / f"eval_{name}.png", parts.eval_layouts[name],
                                  parts.world, paths,
                                  title=f"{name}, seed {parts.seeds[0]}: {track.shape[0]} "
                                        f"frozen iterations{partial}")
    return written


def _evaluate_suite(parts: Components, exp: Experiment, out_dir: Path,
                    progress_bar: bool) -> dict[str, Any]:
    """The trained robots on the run's suite (``eval``): ``evaluation.json`` and
    ``evaluation_paths.png`` in ``out_dir``; returns the report."""
    from neffer.evaluation.trained import (
        evaluate_experiment,
        report,
        suite_episodes,
        write_outputs,
    )

    t0 = time.perf_counter()
    evaluation = evaluate_experiment(parts, exp.agent, exp.progress.pruned, exp.seeds,
                                     exp.groups, suite_episodes(parts),
                                     progress_bar=progress_bar)
    rep = report(evaluation, parts.suite)
    rep["wall_time_s"] = time.perf_counter() - t0
    files = write_outputs(out_dir, evaluation, rep, parts.world, figures=parts.figures)
    # the figures written, for the run's list of outputs (not a key of the report)
    return {**rep, "figures": [f.name for f in files if f.suffix == ".png"]}


def _finished_summary(run_dir: Path, parts: Components,
                      config: dict[str, Any]) -> dict[str, Any] | None:
    """The summary of the finished run in ``run_dir`` (its training done, its suite evaluated
    where it has one), after checking that ``config`` (the resume's fingerprint) is the
    checkpoint's (``ResumeError`` if not); None where the run has not finished."""
    path = run_dir / "summary.json"
    if not path.is_file():
        return None
    summary = json.loads(path.read_text())
    if summary.get("partial", True) or (not parts.suite.empty and
                                        not (run_dir / "evaluation.json").is_file()):
        return None
    load_checkpoint(run_dir, config)  # a resume with another config is refused even here
    return summary


def resume_command(run_dir: Path) -> str:
    """The command that continues the run in ``run_dir`` (its overrides come from the run's
    own ``.hydra/overrides.yaml``; see :func:`resume_arguments`), with the interpreter that
    runs now, so that it works outside an activated virtual environment."""
    return f"{shlex.quote(sys.executable)} -m neffer resume={shlex.quote(str(run_dir))}"


_SHOW_ONLY = ("--cfg", "-c", "--help", "-h", "--hydra-help", "--info", "-i")
"""Hydra's flags that show the composed config or the help and run nothing."""


def resume_refusal(args: Sequence[str]) -> str | None:
    """What is wrong with the ``resume=<run dir>`` of ``args`` before anything is written
    (no such folder, or no checkpoint in it); None where it names a run to continue or
    ``args`` resume nothing."""
    value = next((a[len("resume="):] for a in args if a.startswith("resume=")), None)
    if not value or value in ("null", "None") or any(a in _SHOW_ONLY for a in args):
        return None
    path = Path(value)
    if not path.exists():
        return f"resume={value}: no such folder"
    if not path.is_dir():
        return f"resume={value}: not a folder (resume takes a run directory)"
    if not (path / CHECKPOINT).is_file() and not (path / FOLDER / STATE).is_file():
        return (f"resume={value}: no {CHECKPOINT} in it (not a neffer run directory, or a "
                "run that never reached its first checkpoint)")
    return None


def _evolve(parts: Components, out_dir: Path, *, resume: bool, progress_bar: bool
            ) -> tuple[Components, Any]:
    """The ``cnn=evolved`` search (``neffer.evolution``) in ``out_dir/evolution``, resumed
    where it stopped; writes ``evolution.json`` and ``templates.pt`` and returns the run's
    components with the selected templates, and the search's result. A Ctrl-C stops it at
    the end of the iteration under way (exit status 130, the command that continues it)."""
    search = Evolution(parts, parts.evolution, seed=parts.seeds[0],
                       run_dir=out_dir / FOLDER, progress_bar=progress_bar,
                       report=lambda line: print(line, flush=True))
    try:
        result = search.run(resume=resume)
    except Interrupted as exc:
        print(f"neffer: {exc} in the evolution's search; continue with: "
              f"{resume_command(out_dir)}", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    net = search.net(result.scalars)
    (out_dir / "evolution.json").write_text(json.dumps(strict_json(
        {**result.describe(), "candidates": result.candidates}), indent=1))
    save_templates(net, out_dir / "templates.pt", method="evolved")
    return dataclasses.replace(parts, net=net, evolution=None), result


def _templates_summary(agent: Any, templates: str = "handset"
                       ) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """What the run's templates were at its end, for the summary's ``templates``: where they
    came from (``cnn.templates``), the feature and the code (``encoder``) the motor map read,
    the growing modes of the linear region and the Turing scalars (fixed templates: read
    back from them; tuned: the tuner's, where it tunes them; None for full templates).
    Where each learner has templates of its own (a ``TemplateBank``: the tuned or random
    templates of several seeds), the job's say so (``per_seed``) and the second value holds
    each learner's, in the seeds' order; else it is None."""
    tuner = agent.tuner
    tuners = getattr(tuner, "tuners", None)
    source = templates if tuner is None else {"gradient": "tuned", "blackbox": "blackbox"}[
        (tuners[0] if tuners else tuner).describe()["method"]]
    common = {"source": source, "feature": agent.feature, "encoder": agent.encoder.name}

    def of(net: Any, tuner: Any) -> dict[str, Any]:
        try:
            turing = TuringScalars(net).turing() if tuner is None else tuner.param.turing()
        except ValueError:  # not of the Turing form
            turing = None
        return {**common, "unstable_modes": unstable_modes(net), "turing": turing}

    if not isinstance(agent.net, TemplateBank):
        return of(agent.net, tuner), None
    learners = tuners if tuners else [None] * len(agent.net.nets)
    nets = [agent.net.net_of(i) for i in range(len(learners))]
    return {**common, "per_seed": True}, [of(n, t) for n, t in zip(nets, learners,
                                                                   strict=True)]


def _write_tuning(tuner: Any, seeds: Sequence[int], out_dir: Path
                  ) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """Write the tuned templates (``templates.pt``, or per seed ``templates/seed<s>.pt`` for a
    :class:`~neffer.tuning.TunerBank`; they load with ``neffer.tuning.load_templates``) and
    ``tuning.csv`` (one row per gradient step or black-box trial, with its ``seed`` where
    there are several); return the summary's ``tuning`` and, for a bank, each seed's."""
    tuners = getattr(tuner, "tuners", None)
    if tuners is None:
        _write_log(tuner.log, out_dir / "tuning.csv")
        return _save_tuned(tuner, out_dir / "templates.pt"), None
    (out_dir / TEMPLATES_DIR).mkdir(exist_ok=True)
    own = [_save_tuned(t, out_dir / TEMPLATES_DIR / f"seed{s}.pt")
           for t, s in zip(tuners, seeds, strict=True)]
    _write_log([{"seed": s, **e} for t, s in zip(tuners, seeds, strict=True) for e in t.log],
               out_dir / "tuning.csv")
    return {"method": own[0]["method"], "per_seed": True}, own


def _save_tuned(tuner: Any, path: Path) -> dict[str, Any]:
    """Save one tuner's templates into ``path``; return its totals and method."""
    info = tuner.describe()
    save_templates(tuner.net, path, method=info["method"],
                   parametrisation=info["parametrisation"])
    return {**tuner.totals, **info}


def _write_log(rows: list[dict[str, Any]], path: Path) -> None:
    if rows:
        with open(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


def _short_list(names: list[str], keep: int = 5) -> list[str]:
    """File names for the report: the first ``keep``, then how many more."""
    return names if len(names) <= keep + 1 else [*names[:keep],
                                                 f"{len(names) - keep} more PNGs"]


def _report(lines: list[str]) -> None:
    """Print the run's report and write it into the run's log (Hydra's ``app.log``, where
    Hydra's job logging writes one), so that it is kept with the run."""
    text = "\n".join(lines)
    print(text)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.stream.write(text + "\n")
            handler.flush()


def _print_experiment(summary: Summary, out_dir: Path, metrics: str = METRICS,
                      evaluated: dict[str, Any] | None = None,
                      written: Sequence[str] = ()) -> None:
    runs = summary.runs
    out = [f"\nneffer experiment: {len(runs)} seed(s), {summary.wall_time_s:.1f} s",
           f"  {'segment':<26}{'iterations':>11}{'targets/1000':>14}{'collisions/1000':>17}"
           f"{'patterns':>10}{'cells':>8}"]
    for seg in runs[0].segments:
        rows = [r.segment(seg) for r in runs]

        def mean(key: str, rows: list = rows) -> float:
            return sum(getattr(x, key) for x in rows) / len(rows)
        # None: the encoder reads no settled pattern, so there are no patterns to count
        pa = (f"{mean('distinct_patterns'):>10.0f}" if rows[0].distinct_patterns is not None
              else f"{'-':>10}")
        out.append(f"  {seg:<26}{mean('iterations'):>11.0f}{mean('targets_per_1000'):>14.2f}"
                   f"{mean('collisions_per_1000'):>17.2f}{pa}{mean('cells_visited'):>8.0f}")
    for r in runs:
        w = " ".join(f"{k}={v:+.3g}" for k, v in r.rf_weights.items())
        failing = f"; fails: {', '.join(r.claims_failed)}" if r.claims_failed else ""
        pruned = f"; pruned: {' '.join(r.pruned)}" if r.pruned else ""
        out.append(f"  seed {r.seed}: RF {w}  ({sum(r.claims.values())}/{len(r.claims)} "
                   f"claims hold{failing}{pruned})")
    for r in runs if evaluated is None else []:  # the suite's verdict, where there is one
        lines = verdict_lines(r)
        if lines:
            out.append(f"  verdict, seed {r.seed} (frozen evaluation, one episode per "
                       "arena):")
            out += lines
    if evaluated is not None:
        from neffer.evaluation.trained import verdict_lines as suite_lines

        suite = evaluated["suite"]
        out.append(f"  verdict on the {suite['name']} suite ({len(evaluated['episodes'])} "
                   f"episodes, {len(runs)} seed(s); normalised targets score: 0 the reflexes "
                   f"alone, 1 the designed controller; 95% t interval):")
        out += suite_lines(evaluated)
    files = [metrics, SUMMARY, *written, *(["evaluation.json"] if evaluated else [])]
    out.append(f"  wrote {', '.join(files)} in {out_dir} (the verdict is in {SUMMARY} "
               "and app.log)")
    _report(out)


# ----------------------------------------------------------------------------------- demo
def run_demo(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """Settle ``task.n_inputs`` sensor-like inputs; write ``patterns.png`` and
    ``summary.json`` into ``out_dir`` and return the summary. Interrupting it (Ctrl-C) keeps
    what was settled so far and says so in the summary."""
    from tqdm import tqdm

    from neffer.viz.render import pattern_gallery

    demo = cfg.task
    for key in ("n_inputs", "chunk", "gallery", "top"):
        value = demo[key]
        if not isinstance(value, int) or value < 1:
            raise ConfigError(f"task.{key} must be an int >= 1, got {value!r}")
    if not 0.0 <= cfg.sensing.p_none <= 1.0:
        raise ConfigError(f"sensing.p_none must be in [0, 1], got {cfg.sensing.p_none!r}")
    parts = build(cfg)
    torch.set_num_threads(parts.threads)
    net, kwargs, world = parts.net, parts.settle, parts.world
    p = cfg.perception
    report = turing_analysis(p.mu, p.eps, p.s, p.d1, p.d2, size=net.size)
    gen = torch.Generator().manual_seed(parts.seeds[0])
    cs = sensor_like(demo.n_inputs, gen, p_none=cfg.sensing.p_none, scaling=world.scaling,
                     obstacle_range=world.obstacle_range, target_range=world.target_range,
                     n_obstacle=len(world.sensors))
    x0 = afferent_map(cs, size=net.size, cells=world.afferent_cells)

    patterns, times, converged = [], [], []
    interrupted = False
    t0 = time.perf_counter()
    with torch.no_grad(), tqdm(total=demo.n_inputs, desc="settling", unit="pattern") as bar:
        try:
            for start in range(0, demo.n_inputs, demo.chunk):
                res = settle(net, x0[start:start + demo.chunk], **kwargs)
                patterns.append(res.pattern)
                times.append(res.time)
                converged.append(res.converged)
                bar.update(len(res.time))
        except KeyboardInterrupt:
            interrupted = True
    elapsed = time.perf_counter() - t0
    if not patterns:
        raise KeyboardInterrupt("interrupted before the first chunk settled")
    pattern, time_, conv = torch.cat(patterns), torch.cat(times), torch.cat(converged)
    n = len(conv)
    keys = [tuple(int(v) for v in row) for row in pattern.sign().reshape(n, -1).tolist()]
    counts = Counter(keys)
    top = counts.most_common(max(demo.gallery, demo.top))
    out_dir.mkdir(parents=True, exist_ok=True)
    gallery = pattern_gallery(out_dir / "patterns.png",
                              [torch.tensor(k).view(net.size, net.size) for k, _ in
                               top[:demo.gallery]],
                              [c for _, c in top[:demo.gallery]], n)
    summary = {
        "inputs": n,
        "interrupted": interrupted,
        "settled_fraction": float(conv.float().mean()),
        "distinct_patterns": len(counts),
        "settle_time_mean": float(time_.mean()),
        "settle_time_max": float(time_.max()),
        "ms_per_pattern": elapsed / n * 1e3,
        "turing_conditions_ok": report.ok,
        "unstable_modes": [[m, k] for m, k, _, _ in report.unstable_modes],
        "top_patterns": [{"pattern": list(k), "count": c} for k, c in top[:demo.top]],
        "templates": to_plain(cfg.perception),
        "gallery": str(gallery),
    }
    summary = strict_json(summary)
    (out_dir / SUMMARY).write_text(json.dumps(summary, indent=2, allow_nan=False))
    _print_demo(summary, top[:demo.top], net.size, out_dir)
    if interrupted:
        sys.exit(EXIT_INTERRUPTED)
    return summary


def _print_demo(s: dict[str, Any], top, size: int, out_dir: Path) -> None:
    print(f"\nRD-CNN perception demo: {s['inputs']} sensor-like inputs"
          + (" (interrupted)" if s["interrupted"] else ""))
    print(f"  Turing conditions: {'ok' if s['turing_conditions_ok'] else 'FAIL'}, "
          f"{len(s['unstable_modes'])} unstable grid modes")
    print(f"  settled: {s['settled_fraction']:.2%}   distinct first-layer patterns: "
          f"{s['distinct_patterns']}")
    print(f"  settle time: mean {s['settle_time_mean']:.2f}, max {s['settle_time_max']:.2f} "
          f"(CNN time units); {s['ms_per_pattern']:.3f} ms per pattern")
    print("  most frequent patterns (+ = y 1, - = y -1, . = linear):")
    for k, c in top:
        rows = ["".join("+" if v > 0 else "-" if v < 0 else "." for v in k[r * size:(r + 1) * size])
                for r in range(size)]
        print(f"    {c / s['inputs']:6.2%}  " + " ".join(rows))
    print(f"  wrote {out_dir / 'patterns.png'} and {out_dir / 'summary.json'}")


@hydra.main(version_base="1.3", config_path=CONF_SEARCH_PATH, config_name="config")
def _hydra_main(cfg: DictConfig) -> dict[str, Any]:
    """Runs ``task`` into ``hydra.run.dir`` (or the sweep job's dir)."""
    hydra_cfg = HydraConfig.get()
    out_dir = Path(hydra_cfg.runtime.output_dir)
    try:
        if cfg.task.name == "demo":
            return run_demo(cfg, out_dir)
        return run_experiment(cfg, out_dir, config_dirs=config_dirs(hydra_cfg))
    except (ConfigError, ResumeError) as exc:
        print(f"neffer: config error: {exc}", file=sys.stderr)
        sys.exit(EXIT_CONFIG)
    except KeyboardInterrupt:  # before the run's own handler, or a second Ctrl-C
        hint = (f"; continue with: {resume_command(out_dir)}"
                if (out_dir / CHECKPOINT).exists() else "")
        print(f"\nneffer: interrupted{hint}", file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)


RUN_OVERRIDES = Path(".hydra") / "overrides.yaml"
"""Where Hydra keeps the overrides a run was started with, inside its run directory."""
RUN_HYDRA = Path(".hydra") / "hydra.yaml"
"""Where Hydra keeps the run's own Hydra config (its config search path among it)."""


def _override_key(arg: str) -> str:
    """The key an override sets: ``+study=x`` -> ``study``, ``~a.b`` -> ``a.b``."""
    return arg.split("=", 1)[0].lstrip("~+")


def resume_arguments(args: Sequence[str]) -> list[str]:
    """The command line ``args`` with the resumed run's own overrides put in front of its
    ``resume=<run dir>``: those read from ``<run dir>/.hydra/overrides.yaml``, less any key
    that ``args`` sets again (so ``python -m neffer resume=<dir>`` composes the run's config,
    and a key given anew is compared with the checkpoint's, which refuses a change). Without
    ``resume=`` or that file, ``args`` as given."""
    args = list(args)
    at = next((i for i, a in enumerate(args) if a.startswith("resume=")), None)
    if at is None:
        return args
    saved = Path(args[at][len("resume="):]) / RUN_OVERRIDES
    if not args[at][len("resume="):] or not saved.is_file():
        return args
    given = {_override_key(a) for a in args if "=" in a or a.startswith("~")}
    original = [str(a) for a in OmegaConf.load(saved)]
    return (_saved_config_dir(saved.parent.parent, args) + args[:at]
            + [a for a in original if _override_key(a) not in given] + args[at:])


def _saved_config_dir(run_dir: Path, args: Sequence[str]) -> list[str]:
    """``["--config-dir", <dir>]`` where the run in ``run_dir`` was started with one (its
    arena, say, lives there; Hydra keeps it in the run's search path, not in its overrides)
    and ``args`` give none; else ``[]``."""
    if config_dirs_of(args):
        return []
    path = run_dir / RUN_HYDRA
    if not path.is_file():
        return []
    sources = OmegaConf.select(OmegaConf.load(path), "hydra.runtime.config_sources") or []
    dirs = [s.path for s in sources if s.provider == "command-line" and s.schema == "file"]
    return ["--config-dir", str(dirs[0])] if dirs else []


ARENA_FILE_HELP = ("arena takes the name of an arena config, not a file: put the file in "
                   "DIR/arena/NAME.yaml and run python -m neffer --config-dir DIR arena=NAME")


def _arena_file_refusal(args: Sequence[str]) -> str | None:
    """What is wrong where ``args`` give ``arena=`` a file path (``arena=my/room.yaml``),
    which Hydra would look up as an option named so; None where they do not. Where the file
    lies in a folder ``arena/``, the message gives the exact command."""
    for a in args:
        key, _, value = a.partition("=")
        if key.lstrip("+") != "arena" or not value:
            continue
        path = Path(value)
        if path.suffix not in (".yaml", ".yml"):
            continue  # an option's name (arena=sub/name is an option in a subfolder)
        if not path.is_file():
            return f"{a}: no such file; {ARENA_FILE_HELP}"
        if path.parent.name == "arena":
            return (f"{a}: arena takes the name of an arena config, not a file; run with "
                    f"--config-dir {shlex.quote(str(path.parent.parent))} arena={path.stem}")
        return f"{a}: {ARENA_FILE_HELP}"
    return None


_MULTIRUN = ("--multirun", "-m")


def _values(override: str) -> list[str] | None:
    """The values an override sets, as Hydra's own override parser reads them (a sweep's
    several, ``a,b``, ``choice(a,b)``, ``range(0,3)``; a list ``[1,2]`` is one value); None
    where the parser refuses it (Hydra then says why)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        (parsed,) = OverridesParser.create().parse_overrides([override])
    except Exception:
        return None
    if parsed.is_sweep_override():
        return [str(v) for v in parsed.sweep_string_iterator()]
    return [str(parsed.get_value_element_as_str())]


def _did_you_mean(word: str, known: Sequence[str]) -> str:
    import difflib

    close = difflib.get_close_matches(word, list(known), n=3, cutoff=0.6)
    return f"; did you mean {' or '.join(close)}?" if close else ""


def config_refusal(args: Sequence[str]) -> str | None:
    """What is wrong with the overrides of ``args`` that Hydra would refuse with a traceback,
    its advice or its search path (an option a group does not have, a key the config does not
    have, a value of the wrong type): one line with a "did you mean" from the known options
    and keys; None where the config composes."""
    from neffer.cli import group_files

    if any(a in _SHOW_ONLY for a in args):
        return None
    dirs = config_dirs_of(args)
    rest = [a for a in args if "=" in a and not a.startswith("-")]
    multirun = any(a in _MULTIRUN for a in args)
    groups = group_files(dirs)
    compose_with = []
    for a in rest:
        key, value = a.split("=", 1)
        bare = key.lstrip("+~")
        if bare.replace("/", ".").split(".")[0] == "hydra":
            continue  # Hydra's own node and groups (launchers, sweepers): Hydra checks them
        values = _values(a)
        if values is None:
            continue  # Hydra's parser refuses it, and says why
        if bare in groups and not key.startswith("~"):
            for option in values:
                if option not in groups[bare] and option != "null":
                    return (f"{a}: the group {bare} has no option {option!r}"
                            f"{_did_you_mean(option, groups[bare])} (options: "
                            f"{', '.join(groups[bare])})")
        # a sweep's first value stands for its key: the composition checks keys and types
        compose_with.append(f"{key}={values[0]}" if multirun or len(values) == 1 else a)
    from neffer.config import compose_config

    try:
        compose_config(*compose_with, config_dirs=dirs)
    except Exception as exc:  # Hydra's composition errors: the key or value named below
        return _composition_refusal(exc, compose_with, groups)
    return None


def _composition_refusal(exc: Exception, overrides: Sequence[str],
                         groups: dict[str, list[str]]) -> str:
    """One line for a composition error: the override it names, the key's known siblings."""
    from neffer.config import compose_config

    cause = exc.__cause__ or exc  # Hydra wraps OmegaConf's error, which says what is wrong
    text = str(cause).strip().splitlines()[0] if str(cause).strip() else type(exc).__name__
    base = compose_config(*[o for o in overrides if o.split("=", 1)[0].lstrip("+~") in groups])
    for o in overrides:
        key = o.split("=", 1)[0]
        if key.startswith(("+", "~")) or key.lstrip("+~") in groups:
            continue
        node, parts = base, key.split(".")
        for i, part in enumerate(parts):
            if not isinstance(node, DictConfig) or part not in node:
                known = list(node.keys()) if isinstance(node, DictConfig) else []
                if i == 0:
                    known += list(groups)
                where = ".".join(parts[:i]) or "the config"
                return (f"{o}: {where} has no key {part!r}{_did_you_mean(part, known)} "
                        "(a new key takes a leading +)")
            node = node[part]
    return f"{', '.join(overrides) or 'the config'}: {text}"


def main() -> Any:
    """The Hydra app behind ``neffer.cli.main`` (which answers ``--version`` and ``--help``):
    ``resume=<run dir>`` brings back the overrides (and the ``--config-dir``) that run was
    started with, and a command line that would not compose (an ``arena=<a file>``, a
    missing run directory, an unknown key or option, a value of the wrong type) is refused
    in one line, exit status 2, before anything is written."""
    args = sys.argv[1:]
    refusal = _arena_file_refusal(args) or resume_refusal(args)
    args = resume_arguments(args)
    refusal = refusal or config_refusal(args)
    if refusal:
        print(f"neffer: config error: {refusal}", file=sys.stderr)
        sys.exit(EXIT_CONFIG)
    sys.argv[1:] = args
    return _hydra_main()


def strip_timing(summary: Any) -> Any:
    """A summary without its wall-clock fields (what differs between identical runs)."""
    if isinstance(summary, dict):
        return {k: strip_timing(v) for k, v in summary.items()
                if not k.endswith(_TIMING_SUFFIX)}
    if isinstance(summary, list):
        return [strip_timing(v) for v in summary]
    return summary


if __name__ == "__main__":
    main()
