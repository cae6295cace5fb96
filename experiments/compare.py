"""Is the gradient worth it? Hand-set, gradient-tuned and black-box-searched templates on the same
seeds and budget (``make compare`` -> ``docs/comparison.md``).

    .venv/bin/python experiments/compare.py [--seeds 10] [--jobs 2] [--out outputs/compare]
        [--doc docs/comparison.md] [--launcher joblib] [--doc-only] [extra overrides...]

1. **Runs**: one Hydra multirun, ``python -m neffer --multirun seed=1000..1000+N-1
   cnn=handset,tuned,tuned_readout,blackbox cnn.feature=tanh hydra/launcher=joblib``: four
   arms x N seeds, one job each, ``--jobs`` in parallel. All arms read the same feature of the
   settled state (``cnn.feature=tanh``), so only the templates differ: the hand-set Turing templates
   (paper), the same tuned by gradient during phase 2 (``neffer.tuning.Tuner``; the default
   policy objective, and the readout objective as ``tuned_readout``), and the best of an
   Optuna search over the Turing scalars during phase 2 (``neffer.tuning.BlackBoxTuner``);
   every arm has the same phases, iterations and seeds.
2. **Aggregation**: targets and collisions per 1000 iterations in the frozen evaluations
   (training arena and both held-out arenas), mean ± sd, bootstrap 95% intervals, and the
   paired difference of each tuned arm from the hand-set one with a paired t-test and a
   Wilcoxon signed-rank test (scipy); final RF weights; pattern vocabulary, settle time,
   growing modes and Turing scalars of the final templates; wall time. Figures: learning
   curves with bands over seeds (phase-2 collisions and targets, the gradient arm's loss) and
   per-seed points of the evaluation.

Extra arguments are Hydra overrides applied to every job (the tests use them for a tiny run).
The hand-written discussion below the ``<!-- discussion -->`` marker of an existing doc is kept.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from _stats import (
    detectable_effect,
    mean_ci,
    ms,
    ms_iqm,
    paired,
    with_instrument_note,
    write_doc_keeping_discussion,
)

from neffer.app import summary_runs
from neffer.evaluation.statistics import iqm_interval
from neffer.protocol import RF_KEYS

ROOT = Path(__file__).resolve().parent.parent
ARMS = ("handset", "tuned", "tuned_readout", "blackbox")
"""The arms: options of the ``cnn`` config group (``conf/cnn/``)."""
TUNED_ARMS = ARMS[1:]
ARENAS = ("training", "heldout_easy", "heldout_hard")
MEASURES = ("targets_per_1000", "collisions_per_1000")


# ---------------------------------------------------------------------------- the runs
def run_sweep(out: Path, seeds: int, jobs: int, launcher: str, overrides: list[str],
              first_seed: int = 1000) -> None:
    """The multirun over seeds x arms; each job writes ``out/runs/<job number>/`` (its arm
    and seed are in its ``.hydra/overrides.yaml``)."""
    seed_list = ",".join(str(s) for s in range(first_seed, first_seed + seeds))
    shutil.rmtree(out / "runs", ignore_errors=True)  # no job of an older sweep in the tables
    cmd = [sys.executable, "-m", "neffer", "--multirun", f"seed={seed_list}",
           f"cnn={','.join(ARMS)}", "cnn.feature=tanh",
           "eval=none",  # this doc still reads the protocol's per-arena evaluations
           f"hydra/launcher={launcher}",
           f"hydra.sweep.dir={out / 'runs'}",
           *overrides]
    if launcher == "joblib":
        cmd.append(f"hydra.launcher.n_jobs={jobs}")
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True)


def load_runs(out: Path) -> dict[str, list[dict]]:
    """Arm -> summaries (sorted by seed), each with its run directory under ``"_dir"``."""
    arms: dict[str, list[dict]] = {a: [] for a in ARMS}
    for path in sorted((out / "runs").glob("*/summary.json")):
        s = summary_runs(json.loads(path.read_text()))[0]
        s["_dir"] = path.parent
        overrides = yaml.safe_load((path.parent / ".hydra" / "overrides.yaml").read_text())
        arm = next(o.split("=", 1)[1] for o in overrides if o.startswith("cnn="))
        arms[arm].append(s)
    for runs in arms.values():
        runs.sort(key=lambda r: r["seed"])
    seeds = {a: [r["seed"] for r in runs] for a, runs in arms.items()}
    if len({tuple(v) for v in seeds.values()}) != 1 or not seeds["handset"]:
        raise SystemExit(f"compare: the arms must have the same seeds, got {seeds}")
    return arms


# ---------------------------------------------------------------------------- tables
def _eval_table(arms: dict[str, list[dict]]) -> list[str]:
    lines = ["| arena | per 1000 iterations | " + " | ".join(
        f"{a}: mean ± sd [95% CI]" for a in ARMS) + " | " + " | ".join(
        f"{a} − handset [95% CI], t p, Wilcoxon p" for a in TUNED_ARMS) + " |",
        "|---|---|" + "---:|" * (len(ARMS) + len(TUNED_ARMS))]
    for arena in ARENAS:
        key = f"eval_{arena}"
        if key not in arms["handset"][0]:
            continue
        for m in MEASURES:
            vals = {a: [r[key][m] for r in arms[a]] for a in ARMS}
            cells = []
            for a in ARMS:
                lo, hi = mean_ci(vals[a])
                cells.append(f"{ms(vals[a])} [{lo:.3g}, {hi:.3g}]")
            for a in TUNED_ARMS:
                c = paired(vals[a], vals["handset"])
                cells.append(f"{c['diff']:+.3g} [{c['lo']:+.3g}, {c['hi']:+.3g}], "
                             f"{c['t_p']:.2g}, {c['w_p']:.2g}")
            lines.append(f"| {arena} | {m.split('_per')[0]} | " + " | ".join(cells) + " |")
    return lines


def _power_lines(arms: dict[str, list[dict]]) -> list[str]:
    """What this many seeds can detect: per arena and measure, the smallest mean difference
    from the hand-set arm that the paired t-test finds with 80% power at the 5% level, given
    the sd of the paired differences each tuned arm showed."""
    n = len(arms["handset"])
    d = detectable_effect(n)
    lines = [f"With {n} paired seeds a two-sided paired t-test at the 5% level has 80% power "
             f"for an effect of {d:.2f} sd of the paired differences (noncentral t). In the "
             "units of the table, from the differences each tuned arm showed (and as a "
             "fraction of the hand-set mean):", "",
             "| arena | per 1000 iterations | hand-set mean | " + " | ".join(
                 f"{a}: detectable difference" for a in TUNED_ARMS) + " |",
             "|---|---|---:|" + "---:|" * len(TUNED_ARMS)]
    for arena in ARENAS:
        key = f"eval_{arena}"
        if key not in arms["handset"][0]:
            continue
        for m in MEASURES:
            base = np.array([r[key][m] for r in arms["handset"]])
            cells = []
            for a in TUNED_ARMS:
                diff = np.array([r[key][m] for r in arms[a]]) - base
                mde = d * diff.std(ddof=1) if n > 1 else float("nan")
                rel = f" ({mde / base.mean():.0%})" if base.mean() > 0 else ""
                cells.append(f"{mde:.3g}{rel}")
            lines.append(f"| {arena} | {m.split('_per')[0]} | {base.mean():.3g} | "
                         + " | ".join(cells) + " |")
    return lines


def _weights_table(arms: dict[str, list[dict]]) -> list[str]:
    lines = ["| RF weight | " + " | ".join(ARMS) + " |", "|---|" + "---:|" * len(ARMS)]
    for k in RF_KEYS:
        lines.append(f"| {k} | " + " | ".join(ms([r["rf_weights"][k] for r in arms[a]])
                                             for a in ARMS) + " |")
    return lines


def _motor_map(r: dict) -> dict[str, float]:
    """The learner's motor map at the end of the run (its last checkpoint): the forward step
    over all units, and the action of the unit that wins on the zero input (a robot that
    senses nothing)."""
    if "_mm" not in r:
        import torch

        state = torch.load(r["_dir"] / "checkpoint.pt", weights_only=False)["learners"]
        w_in, w_out = state["motor_map"]["w_in"][0], state["motor_map"]["w_out"][0]
        empty = int((w_in ** 2).sum(-1).argmin())
        r["_mm"] = {"forward": float(w_out[:, 1].mean()), "empty_forward": float(w_out[empty, 1]),
                    "empty_turn": float(w_out[empty, 0])}
    return r["_mm"]


def _perception_table(arms: dict[str, list[dict]]) -> list[str]:
    rows = {
        "distinct patterns, phase 2": lambda r: r["phase_2"]["distinct_patterns"],
        "distinct patterns, evaluation (training arena)":
            lambda r: r["eval_training"]["distinct_patterns"],
        "settle time, phase 2 (CNN time units)": lambda r: r["phase_2"]["settle_time_mean"],
        "settle time, evaluation (training arena)":
            lambda r: r["eval_training"]["settle_time_mean"],
        "growing modes of the final templates": lambda r: r["templates"]["unstable_modes"],
        "Turing conditions hold at the end (fraction)":
            lambda r: (r["templates"]["turing"] or {}).get("conditions_ok", float("nan")),
        **{f"final {k}": (lambda r, k=k: (r["templates"]["turing"] or {}).get(k, float("nan")))
           for k in ("mu", "eps", "s", "d1", "d2")},
        "phase-2 collisions / 1000": lambda r: r["phase_2"]["collisions_per_1000"],
        "phase-2 targets / 1000": lambda r: r["phase_2"]["targets_per_1000"],
        "motor map: forward step, mean over the units (px)":
            lambda r: _motor_map(r)["forward"],
        "motor map: zero-input winner's forward step (px)":
            lambda r: _motor_map(r)["empty_forward"],
        "wall time of the run (s)": lambda r: r["wall_time_s"],
    }
    lines = ["| measure | " + " | ".join(ARMS) + " |", "|---|" + "---:|" * len(ARMS)]
    for name, get in rows.items():
        lines.append(f"| {name} | " + " | ".join(ms([get(r) for r in arms[a]]) for a in ARMS)
                     + " |")
    return lines


def _tuning_lines(arms: dict[str, list[dict]]) -> list[str]:
    black = [r["tuning"] for r in arms["blackbox"]]
    out = []
    for arm in ("tuned", "tuned_readout"):
        tuned = [r["tuning"] for r in arms[arm]]
        if not tuned:
            continue
        first = [t["first_loss"] for t in tuned if t["first_loss"] is not None]
        last = [t["last_loss"] for t in tuned if t["last_loss"] is not None]
        out.append(f"- `{arm}`: {ms([t['steps'] for t in tuned])} steps per run "
                   f"({tuned[0]['parametrisation']} parametrisation, {tuned[0]['objective']} "
                   f"objective, grad={tuned[0]['grad']}), "
                   f"{ms([t['undone'] for t in tuned])} undone by the settle guard; loss "
                   f"{ms(first)} at the first step, {ms(last)} at the last; samples left out "
                   f"per run: {ms([t['unsettled'] for t in tuned])} unsettled, "
                   f"{ms([t['unstable'] for t in tuned])} on an unstable equilibrium, of "
                   f"{ms([t['samples'] for t in tuned])} drawn.")
    if black:
        best = ms([t["best_score"] for t in black])
        out.append(f"- `blackbox`: {ms([t['trials'] for t in black])} trials per run "
                   f"(Optuna TPE), {ms([t['rejected'] for t in black])} proposals outside the "
                   f"Turing regime rejected; best trial's mean RF {best}.")
    return out


# ---------------------------------------------------------------------------- figures
def _curve(run_dir: Path, column: str, bins: np.ndarray, phase: str | None = "phase_2"
           ) -> np.ndarray:
    """Per-bin sum of ``column`` over the learner's training rows of ``metrics.csv``, per 1000
    iterations: those of ``phase`` (counted from its first row), or of the whole training
    (``phase=None``, counted from the start)."""
    its, vals = [], []
    with open(run_dir / "metrics.csv") as fh:
        for row in csv.DictReader(fh):
            if row["robot"] == "learner" and row["stage"] == "train" and (
                    phase is None or row["phase"] == phase):
                its.append(int(row["iteration"]))
                vals.append(float(row[column]))
    if not its:
        return np.full(len(bins) - 1, np.nan)
    its_a = np.asarray(its) - (its[0] if phase is not None else 0)
    sums, _ = np.histogram(its_a, bins=bins, weights=np.asarray(vals))
    return sums * 1000.0 / np.diff(bins)


def figures(arms: dict[str, list[dict]], fig_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    colours = {"handset": "tab:blue", "tuned": "tab:red", "tuned_readout": "tab:orange",
               "blackbox": "tab:green"}
    n2 = arms["handset"][0]["phase_2"]["iterations"]
    bins = np.linspace(0, n2, min(21, max(n2 // 10, 2)) + 1)
    mid = (bins[1:] + bins[:-1]) / 2
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, column, title in ((axes[0], "collisions", "phase-2 collisions / 1000"),
                              (axes[1], "targets", "phase-2 targets / 1000")):
        for a in ARMS:
            curves = np.array([_curve(r["_dir"], column, bins) for r in arms[a]])
            m, sd = np.nanmean(curves, 0), np.nanstd(curves, 0)
            ax.plot(mid, m, color=colours[a], label=a)
            ax.fill_between(mid, m - sd, m + sd, color=colours[a], alpha=0.2)
        ax.set(title=title + " (mean ± sd over seeds)", xlabel="phase-2 iteration")
        ax.legend()
    ax = axes[2]
    for arm in ("tuned", "tuned_readout"):
        losses = []
        for r in arms[arm]:
            path = r["_dir"] / "tuning.csv"
            if path.exists():
                with open(path) as fh:
                    losses.append([float(x["loss"]) for x in csv.DictReader(fh)])
        if losses:
            k = min(len(x) for x in losses)
            arr = np.array([x[:k] for x in losses])
            m, sd = np.nanmean(arr, 0), np.nanstd(arr, 0)
            ax.plot(np.arange(k), m, color=colours[arm], label=arm)
            ax.fill_between(np.arange(k), m - sd, m + sd, color=colours[arm], alpha=0.2)
    ax.set(title="gradient arms: tuning loss (mean ± sd)", xlabel="tuning step")
    ax.legend()
    fig.tight_layout()
    fig.savefig(fig_dir / "comparison_curves.png", dpi=90)
    plt.close(fig)

    arenas = [a for a in ARENAS if f"eval_{a}" in arms["handset"][0]]
    fig, axes = plt.subplots(len(MEASURES), len(arenas), figsize=(4 * len(arenas), 6),
                             squeeze=False)
    for j, arena in enumerate(arenas):
        for i, m in enumerate(MEASURES):
            ax = axes[i][j]
            for x, a in enumerate(ARMS):
                v = [r[f"eval_{arena}"][m] for r in arms[a]]
                jitter = np.linspace(-0.15, 0.15, len(v))
                ax.scatter(x + jitter, v, color=colours[a], s=14)
                ax.hlines(np.mean(v), x - 0.3, x + 0.3, color="k")
            ax.set_xticks(range(len(ARMS)), ARMS)
            ax.set_title(f"eval {arena}: {m.replace('_', ' ')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(fig_dir / "comparison_points.png", dpi=90)
    plt.close(fig)
    return ["![learning curves](figures/comparison_curves.png)", "",
            "![per-seed evaluation](figures/comparison_points.png)"]


# ---------------------------------------------------------------------------- standard RL
RL_NAMES = {"ppo": "PPO", "dqn": "DQN", "random": "random policy"}


def load_rl(rl_out: Path) -> dict[str, list[dict]]:
    """``experiments/rl_baseline.py``'s runs: arm name -> summaries (sorted by seed), in the
    order of its plan; empty where that script has not been run."""
    arms: dict[str, list[dict]] = {}
    for path in sorted((rl_out / "runs").glob("*/summary.json")):
        s = json.loads(path.read_text())
        if "arm" in s:
            arms.setdefault(s["arm"], []).append(s)
    for runs in arms.values():
        runs.sort(key=lambda r: r["seed"])
    return dict(sorted(arms.items(), key=lambda kv: (kv[1][0]["budget"],
                                                     kv[1][0]["layouts"] != "fixed",
                                                     kv[1][0]["obs"], kv[0])))


def rl_label(run: dict) -> str:
    """A row name: algorithm, observation, budget and training layouts of an RL arm."""
    if run["algo"] == "random":
        return "random policy"
    where = "random layouts" if run["layouts"] == "random" else "training arena"
    return (f"{RL_NAMES[run['algo']]}, {run['obs']} obs, {run['budget']}x budget, "
            f"trained on {where}")


def _rl_rows(arms: dict[str, list[dict]], rl: dict[str, list[dict]]
             ) -> dict[str, list[dict[str, Any]]]:
    """Row name -> per-seed evaluation dicts (``eval_<arena>`` -> measures) of every agent:
    the paper's learners (each template arm), the reflex-only control and the hand-designed
    controller (of the hand-set arm's runs), and the RL arms."""
    def evals(r: dict, prefix: str = "") -> dict[str, Any]:
        return {k[len(prefix):]: r[k] for k in r if k.startswith(prefix + "eval_")}

    rows: dict[str, list[dict[str, Any]]] = {
        f"learner, {a} templates": [evals(r) for r in arms[a]] for a in ARMS}
    rows["reflex-only control"] = [evals(r, "control_") for r in arms["handset"]]
    if "designed_eval_training" in arms["handset"][0]:
        rows["hand-designed controller"] = [evals(r, "designed_") for r in arms["handset"]]
    for runs in rl.values():
        rows[rl_label(runs[0])] = [evals(r) for r in runs]
        if all("sampled" in r for r in runs):
            rows[rl_label(runs[0]) + ", sampled actions"] = [r["sampled"] for r in runs]
    return rows


def _rl_summary(rl: dict[str, list[dict]]) -> list[str]:
    """Seeds, training steps, robots in lockstep and time per run of each RL arm."""
    return [f"- `{name}`: {len(runs)} seeds x {runs[0]['train_steps']} training steps "
            f"({runs[0].get('n_envs', 1)} robots in lockstep), "
            f"{np.mean([r['wall_time_s'] for r in runs]):.0f} s per run"
            for name, runs in rl.items()]


def _rl_table(arms: dict[str, list[dict]], rl: dict[str, list[dict]]) -> list[str]:
    """Per agent and arena: mean ± sd and IQM [95% stratified-bootstrap CI] over seeds."""
    rows = _rl_rows(arms, rl)
    arenas = [a for a in ARENAS if f"eval_{a}" in arms["handset"][0]]
    lines = ["| agent | seeds | " + " | ".join(
        f"{a}: {m.split('_per')[0]} / 1000" for a in arenas for m in MEASURES) + " |",
        "|---|---:|" + "---:|" * (len(arenas) * len(MEASURES))]
    for name, ev in rows.items():
        cells = []
        for a in arenas:
            for m in MEASURES:
                cells.append(ms_iqm([e[f"eval_{a}"][m] for e in ev]))
        lines.append(f"| {name} | {len(ev)} | " + " | ".join(cells) + " |")
    return lines


def _rl_aggregate(arms: dict[str, list[dict]], rl: dict[str, list[dict]]) -> list[str]:
    """Targets / 1000 aggregated over the held-out arenas (the arenas no agent trained on):
    IQM with the stratified bootstrap over the two arenas, and the mean."""
    rows = _rl_rows(arms, rl)
    held = [a for a in ARENAS[1:] if f"eval_{a}" in arms["handset"][0]]
    if not held:
        return []
    lines = ["| agent | training arena: targets IQM [95% CI] | held-out arenas: targets IQM "
             "[95% CI] | held-out arenas: collisions IQM [95% CI] |", "|---|---:|---:|---:|"]
    for name, ev in rows.items():
        cells = []
        for m, where in (("targets_per_1000", ["training"]), ("targets_per_1000", held),
                         ("collisions_per_1000", held)):
            scores = np.array([[e[f"eval_{a}"][m] for a in where] for e in ev])
            q, lo, hi = iqm_interval(scores)
            cells.append(f"{q:.3g} [{lo:.3g}, {hi:.3g}]")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def rl_figure(arms: dict[str, list[dict]], rl: dict[str, list[dict]], fig_dir: Path
              ) -> list[str]:
    """Training curves (targets and collisions per 1000, mean and 95% bootstrap band over
    seeds) of the RL arms, one column per budget, with the learner's own training curve on
    the paper's budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    budgets = sorted({runs[0]["budget"] for runs in rl.values() if runs[0]["train_steps"]})
    if not budgets:
        return []
    fig_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, len(budgets), figsize=(6.5 * len(budgets), 7.5), squeeze=False)

    def band(ax, x, arr, label, **kw):
        arr = arr[~np.isnan(arr).all(axis=1)]
        if not len(arr):
            return
        m = np.nanmean(arr, 0)
        rng = np.random.default_rng(0)
        boot = arr[rng.integers(0, len(arr), (2000, len(arr)))].mean(axis=1)
        lo, hi = np.nanpercentile(boot, [2.5, 97.5], axis=0)
        ax.plot(x, m, label=f"{label} (n={len(arr)})", **kw)
        ax.fill_between(x, lo, hi, alpha=0.15, **kw)

    for j, budget in enumerate(budgets):
        steps = max(r["train_steps"] for runs in rl.values() for r in runs
                    if r["budget"] == budget)
        bins = np.linspace(0, steps, 23)
        mid = (bins[1:] + bins[:-1]) / 2
        for i, (col, k) in enumerate((("targets", 1), ("collisions", 2))):
            ax = axes[i][j]
            if budget == 1:
                band(ax, mid, np.array([_curve(r["_dir"], col, bins, phase=None)
                                        for r in arms["handset"]]),
                     "learner, handset", color="k")
            for name, runs in rl.items():
                if runs[0]["budget"] != budget or not runs[0]["train_steps"]:
                    continue
                curves = []
                for r in runs:
                    c = np.asarray(r["curve"], float)
                    curves.append(np.interp(mid, c[:, 0], c[:, k]) if len(c) else
                                  np.full(len(mid), np.nan))
                band(ax, mid, np.array(curves), name)
            ax.set(title=f"{budget}x budget, training: {col} / 1000 (mean, 95% CI)",
                   xlabel="robot iteration (all robots of a run)")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(fig_dir / "comparison_rl_curves.png", dpi=90)
    plt.close(fig)
    return ["![training curves of the RL baselines](figures/comparison_rl_curves.png)"]


# ---------------------------------------------------------------------------- the doc
def write_doc(doc: Path, out: Path, command: str, wall: float,
              rl_out: Path | None = None) -> None:
    """Write ``doc`` from the runs in ``out`` and, where ``rl_out`` holds them, the RL
    baseline's runs (keeping the discussion below the marker)."""
    arms = load_runs(out)
    rl = load_rl(rl_out) if rl_out is not None else {}
    n = len(arms["handset"])
    first = arms["handset"][0]
    text = [
        "# Hand-set, gradient-tuned and black-box templates", "",
        f"Generated by `{command}` ({n} seeds x {len(ARMS)} arms, {wall / 60:.1f} min on this "
        "machine); every number below comes from that run. All arms: the default config with "
        "`cnn.feature=tanh` (the motor map reads tanh of both layers' settled state), phase 1 "
        f"until {first['phase_1']['rf_updates']} RF updates, phase 2 "
        f"{first['phase_2']['iterations']} iterations (where the two tuned arms tune), frozen "
        f"evaluations of {first['eval_training']['iterations']} iterations per arena. Arms: "
        "`handset` (`cnn=handset`, the paper's templates), `tuned` (`cnn=tuned`, gradient "
        "tuning, `neffer.tuning.Tuner`), `blackbox` (`cnn=blackbox`, Optuna over the five "
        "Turing scalars, `neffer.tuning.BlackBoxTuner`), and `tuned_readout` "
        "(`cnn=tuned_readout`: gradient tuning with the alternative objective, a readout "
        "that predicts DRF).", "",
        "## Frozen evaluation", "", *_eval_table(arms), "",
        "## What the seeds can detect", "", *_power_lines(arms), "",
        "## Final RF weights (mean ± sd)", "", *_weights_table(arms), "",
        "## What tuning did to the perception (and what the motor map learned)", "",
        *_perception_table(arms), "",
        *_tuning_lines(arms), "",
        "## Figures", "", *figures(arms, doc.parent / "figures"), "",
    ]
    if rl:
        text += [
            "## Standard RL on the same task", "",
            "`experiments/rl_baseline.py` (run by `make compare`): "
            "stable-baselines3 PPO (continuous actions) and DQN (discrete turns) on "
            "`neffer/Navigation-v0`, the same world, sensors and reflexes as the learner "
            "(docs/envs.md), rewarded by the task reward (+1 per target found, -1 per "
            "iteration with a contact), observing the CS vector (`cs`) or the settled pattern "
            "(`pattern`), for the paper's budget of robot iterations (1x: the protocol's "
            "phase 1 + phase 2) or ten times it, on the training arena from its start pose "
            "or on a new random layout and start pose every episode (the arm trained for "
            "generalisation); then the learner's frozen evaluation (2000 iterations from "
            "each arena's start, reflexes on). The learner, control and hand-designed rows "
            "are the sweep's runs above. Runs:", "", *_rl_summary(rl), "",
            "Each cell: mean ± sd over seeds; IQM: the interquartile mean with its 95% "
            "stratified-bootstrap interval (the RL field's aggregate, as `rliable` computes "
            "it).", "",
            *_rl_table(arms, rl), "",
            "Aggregated over arenas (IQM of all runs x arenas, the stratified bootstrap "
            "resampling the runs of each arena on its own):", "",
            *_rl_aggregate(arms, rl), "",
            *rl_figure(arms, rl, doc.parent / "figures"), ""]
    write_doc_keeping_discussion(doc, with_instrument_note(text))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="the first seed (1000..: seeds no study that chose a default ran on)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib launcher)")
    ap.add_argument("--launcher", default="joblib", help="hydra/launcher of the sweep")
    ap.add_argument("--out", default="outputs/compare")
    ap.add_argument("--doc", default="docs/comparison.md")
    ap.add_argument("--rl-out", default="outputs/rl",
                    help="experiments/rl_baseline.py's output folder (its runs join the doc)")
    ap.add_argument("--doc-only", action="store_true",
                    help="write the doc from the runs already in --out, without running")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every job")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    t0 = time.perf_counter()
    command = "make compare" if argv is None and len(sys.argv) == 1 else \
        "python experiments/compare.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.doc_only:  # the sweep's own record, where it left one
        record = out / "sweep.json"
        if record.exists():
            sweep = json.loads(record.read_text())
            command, wall = sweep["command"], sweep["wall_s"]
        else:
            wall = sum(r["wall_time_s"] for runs in load_runs(out).values() for r in runs)
    else:
        run_sweep(out, args.seeds, args.jobs, args.launcher, args.overrides, args.first_seed)
        wall = time.perf_counter() - t0
        (out / "sweep.json").write_text(json.dumps({"command": command, "wall_s": wall}))
    write_doc(Path(args.doc), out, command, wall, Path(args.rl_out).resolve())


if __name__ == "__main__":
    main()
