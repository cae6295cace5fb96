"""Is the gradient worth it? Hand-set, gradient-tuned and black-box-searched templates on the same
seeds, budget and evaluation suite, beside the RL baselines (``make compare`` ->
``docs/comparison.md``).

    .venv/bin/python experiments/compare.py [--seeds 20] [--secondary-seeds 10] [--jobs 2]
        [--suite full] [--out outputs/compare] [--doc docs/comparison.md]
        [--rl-out outputs/rl] [--doc-only | --print-runs] [extra overrides...]

1. **Runs** (:func:`plan`): ``python -m neffer ... cnn.feature=tanh eval=<suite>`` per arm, so
   only the templates differ (:data:`ARMS`, :data:`ARM_TEXT`), one run per arm with its
   seeds in lockstep: ``handset`` (the paper's templates), ``evolved`` (one CMA-ES search,
   ``neffer.evolution``, then its seeds with the templates it selected), and the arms whose
   seeds each tune or draw templates of their own, side by side in one batch: the gradient
   arms (a ``neffer.tuning.Tuner`` per seed), ``blackbox`` (a ``BlackBoxTuner`` per seed,
   both in a ``neffer.tuning.TunerBank``) and ``random_turing`` (a ``TemplateBank`` of each
   seed's draw); every seed runs as it would alone. The arms of :data:`FULL_ARMS` run
   ``--seeds`` seeds, the others ``--secondary-seeds``. Each run lives in
   ``<out>/runs/<arm>/<run>/``; one with its ``evaluation.json`` is skipped, so an
   interrupted sweep resumes (an evolved run resumes its search where it stopped).
2. **Aggregation** (``_suite.merge``): every arm's learner, and every RL arm of
   ``experiments/rl_baseline.py`` found in ``--rl-out``, on the same suite, scored with the
   same per-layout gaps. The primary endpoint (declared first): tuned minus hand-set in the
   normalised targets score on the procedural layouts, paired over seeds, with its t interval.
   Secondary tests Holm-corrected within the document; equivalence only by TOST (margin
   :data:`TOST_MARGIN`); IQM and probability of improvement from rliable; what the seeds can
   detect; final RF weights, the Turing scalars and what tuning did; learning curves.

Extra arguments are Hydra overrides applied to every run (the tests use them for a tiny run).
The hand-written discussion below the ``<!-- discussion -->`` marker of an existing doc is kept.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import shlex
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _runs import finished, run_logged
from _stability import readings, winner_changes
from _stats import detectable_effect, ms, write_doc_keeping_discussion
from _suite import (
    ROLES,
    Family,
    layout_matrix,
    merge,
    paired_of,
    per_seed_of,
    score_cell,
)

from neffer.evaluation.statistics import iqm_interval
from neffer.protocol import RF_KEYS
from neffer.protocol.summary import RunRecord, Summary

ARMS = ("handset", "tuned", "tuned_region", "tuned_probe", "tuned_readout", "blackbox",
        "evolved", "random_turing")
"""The arms: options of the ``cnn`` config group (``conf/cnn/``)."""
TUNED_ARMS = ARMS[1:]
GRADIENT_ARMS = ("tuned", "tuned_region", "tuned_probe", "tuned_readout")
"""The arms tuned by gradient (``neffer.tuning.Tuner``)."""
ARM_TEXT = {
    "handset": "`handset` (`cnn=handset`, the paper's templates)",
    "tuned": "`tuned` (`cnn=tuned`, gradient tuning, `neffer.tuning.Tuner`: the policy "
             "objective, the five Turing scalars kept in the regime by a penalty)",
    "tuned_region": "`tuned_region` (`cnn=tuned_region`: the policy objective, the scalars "
                    "through the map of the Turing region, Turing templates by construction)",
    "tuned_probe": "`tuned_probe` (`cnn=tuned_probe`: the arena-invariant probe objective, "
                   "what the navigator needs kept in the pattern and under 2% noise, through "
                   "the region's map)",
    "tuned_readout": "`tuned_readout` (`cnn=tuned_readout`: the readout objective, a readout "
                     "that predicts DRF)",
    "blackbox": "`blackbox` (`cnn=blackbox`, Optuna over the five Turing scalars, "
                "`neffer.tuning.BlackBoxTuner`)",
    "evolved": "`evolved` (`cnn=evolved`, CMA-ES over the Turing region scored by whole "
               "protocol runs on training layouts apart from the suite, `neffer.evolution`; "
               "one search, then its seeds with the templates it selected)",
    "random_turing": "`random_turing` (`cnn=random_turing`, the null arm: Turing templates "
                     "drawn from the seed in the region's box, not tuned)",
}
"""How the doc names each arm."""


# ---------------------------------------------------------------------------- the runs
LEARNER_ONLY = ("protocol.control=false", "protocol.designed=false")
"""The overrides of every arm but the hand-set one: a seed's reflex-only control and designed
robot meet the same episodes with the same noise in every arm, so the hand-set run's (it runs
every seed) stand for all of them (``_suite.merge`` takes each once), and the other runs train
and evaluate their learner alone."""
HEADLINE_ARMS = ("handset", "tuned")
"""The arms of the primary endpoint."""
FULL_ARMS = (*HEADLINE_ARMS, "tuned_probe", "blackbox", "evolved", "random_turing")
"""The arms that run ``--seeds`` seeds: the primary endpoint's, the new objective's, the
searches' and the null arm; the others (the policy objective in the region, the readout
objective) get ``--secondary-seeds``."""


def seeds_of(arm: str, seeds: int, secondary_seeds: int, first_seed: int) -> list[int]:
    """The seeds an arm runs: the first ``seeds`` (:data:`FULL_ARMS`) or
    ``secondary_seeds``."""
    n = seeds if arm in FULL_ARMS else min(secondary_seeds, seeds)
    return list(range(first_seed, first_seed + n))


def plan(seeds: int, secondary_seeds: int, first_seed: int,
         arms: Sequence[str] = TUNED_ARMS) -> list[tuple[str, str, list[str]]]:
    """The runs of the sweep, one per arm, its seeds in lockstep (``seed=[...]``): (arm, run
    name, overrides), longest first. The hand-set arm's seeds run beside their controls and
    designed robots; every other arm's learners alone (:data:`LEARNER_ONLY`), each with
    templates of its own where the arm tunes or draws them (``neffer.tuning.TunerBank``, a
    ``TemplateBank`` of random templates), the evolved arm's after its search. ``arms``: the
    arms other than the hand-set one to run."""
    def lockstep(arm: str, *extra: str) -> tuple[str, str, list[str]]:
        run = seeds_of(arm, seeds, secondary_seeds, first_seed)
        return arm, "lockstep", [f"seed=[{','.join(map(str, run))}]", f"cnn={arm}", *extra]

    return [lockstep(arm) if arm == "handset" else lockstep(arm, *LEARNER_ONLY)
            for arm in SWEEP_ORDER if arm == "handset" or arm in arms]


SWEEP_ORDER = ("evolved", "handset", "blackbox", "tuned_probe", "tuned", "random_turing",
               "tuned_readout", "tuned_region")
"""The arms' runs, longest first (so that ``--jobs`` workers finish together): the evolved
arm's search alone takes about 20 minutes; then the hand-set arm (its controls and designed
robots too), the black-box arm, and the others by their cost per seed times their seeds
(docs/comparison.md, "What it costs")."""


def commands(out: Path, seeds: int, secondary_seeds: int, suite: str, overrides: list[str],
             first_seed: int = 1000, arms: Sequence[str] = TUNED_ARMS
             ) -> list[tuple[Path, list[str]]]:
    """(run directory, command) of every run of :func:`plan`."""
    out_cmds = []
    for arm, name, arm_overrides in plan(seeds, secondary_seeds, first_seed, arms):
        run_dir = out / "runs" / arm / name
        cmd = [sys.executable, "-m", "neffer", *arm_overrides, "cnn.feature=tanh",
               f"eval={suite}", "protocol.eval_iterations=0",  # the suite replaces it
               "figures=false", f"hydra.run.dir={run_dir}", *overrides]
        out_cmds.append((run_dir, cmd))
    return out_cmds


def run_sweep(out: Path, seeds: int, secondary_seeds: int, jobs: int, suite: str,
              overrides: list[str], first_seed: int = 1000,
              arms: Sequence[str] = TUNED_ARMS) -> None:
    """Every run of :func:`plan` as ``python -m neffer`` in ``out/runs/<arm>/<run>/`` (its log
    in ``run.log``), ``jobs`` at once; a run with its ``evaluation.json`` (written last) is
    skipped, so an interrupted sweep resumes where it stopped. Every run reads
    ``cnn.feature=tanh`` and is evaluated on the ``eval=<suite>`` suite."""
    todo = [(run_dir, cmd) for run_dir, cmd in commands(out, seeds, secondary_seeds, suite,
                                                         overrides, first_seed, arms)
            if not finished(run_dir)]
    print(f"compare: {len(todo)} runs to do in {out / 'runs'}", flush=True)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda item: run_logged(item[0], item[1],
                                              f"{item[0].parent.name}/{item[0].name}"), todo))


def load_runs(out: Path) -> dict[str, list[RunRecord]]:
    """Arm -> per-seed run records (sorted by seed; ``r.job.run_dir`` is the run's folder); a
    lockstep run gives one entry per seed. A run still on its suite (no ``evaluation.json``
    yet) is left out."""
    arms: dict[str, list[RunRecord]] = {a: [] for a in ARMS}
    for path in sorted((out / "runs").glob("*/*/summary.json")):
        arm = path.parent.parent.name
        if arm not in arms or not (path.parent / "evaluation.json").exists():
            continue
        arms[arm] += Summary.read(path).runs
    for runs in arms.values():
        runs.sort(key=lambda r: r.seed)
    if not arms["handset"]:
        raise SystemExit(f"compare: no hand-set runs in {out / 'runs'}")
    hand = {r.seed for r in arms["handset"]}
    extra = {a: sorted({r.seed for r in runs} - hand) for a, runs in arms.items()}
    if any(extra.values()):
        raise SystemExit(f"compare: every seed of an arm must have its hand-set run, "
                         f"missing for {extra}")
    return arms


# ---------------------------------------------------------------------------- the suite
TOST_MARGIN = 0.10
"""Equivalence margin of an arm's primary endpoint against the hand-set arm's: ±0.10 of the
normalised score (a tenth of the designed controller's gain over the reflexes)."""


def template_sources(arms: dict[str, list[RunRecord]]) -> dict[str, list[tuple[int, Path]]]:
    return {a: [(r.seed, r.job.run_dir) for r in runs] for a, runs in arms.items() if runs}


def rl_sources(rl: dict[str, list[dict]]) -> dict[str, list[tuple[int, Path]]]:
    return {name: [(r["seed"], r["_dir"]) for r in runs if (r["_dir"] / "evaluation.json").exists()]
            for name, runs in rl.items()}


def primary(rep: dict) -> dict[str, Any]:
    """The primary endpoint: the paired t interval over seeds of tuned minus hand-set in the
    learner's mean normalised targets score on the procedural layouts."""
    from neffer.evaluation.statistics import paired_t

    a, b = paired_of(rep, "tuned", "handset", rep["procedural_levels"])
    if len(a) < 2:
        return {"n": len(a), "levels": rep["procedural_levels"]}
    return {**paired_t(a, b), "levels": rep["procedural_levels"]}


def score_table(rep: dict, agents: list[str]) -> list[str]:
    """Per agent: seeds, the normalised targets score per level [95% t over seeds], its IQM
    over seeds x procedural layouts [95% stratified bootstrap], the probability of improvement
    over the hand-set learner on a layout, and the collision ratio on the procedural layouts."""
    from neffer.evaluation.statistics import probability_of_improvement

    proc = rep["procedural_levels"]
    named = [lv for lv in rep["levels"] if lv not in proc]
    hand = layout_matrix(rep, "handset", "targets_score")
    lines = ["| agent | seeds | procedural layouts: score [95% t] | " + " | ".join(
        f"{lv} [95% t]" for lv in [*proc, *named]) + " | IQM, procedural [95% bootstrap] | "
        "P(score > hand-set's on a layout) [95%] | collisions / control's, procedural |",
        "|---|---:|---:|" + "---:|" * (len(proc) + len(named)) + "---:|---:|---:|"]
    for agent in agents:
        per = per_seed_of(rep, agent, proc)
        if not per:
            continue
        cells = [str(len(per)), score_cell(list(per.values()))]
        cells += [score_cell(list(per_seed_of(rep, agent, [lv]).values()))
                  for lv in [*proc, *named]]
        sc = layout_matrix(rep, agent, "targets_score")
        q, lo, hi = iqm_interval(sc)
        cells.append(f"{q:+.3f} [{lo:+.3f}, {hi:+.3f}]")
        if agent != "handset" and hand is not None and sc.shape[1] == hand.shape[1]:
            p, plo, phi = probability_of_improvement(sc, hand, reps=200)
            cells.append(f"{p:.2f} [{plo:.2f}, {phi:.2f}]")
        else:
            cells.append("")
        ratio = per_seed_of(rep, agent, proc, "collision_ratio")
        cells.append(f"{np.mean(list(ratio.values())):.2f}" if ratio else "")
        lines.append(f"| {agent} | " + " | ".join(cells) + " |")
    return lines


def raw_table(rep: dict, agents: list[str]) -> list[str]:
    """Per level and agent: targets / collisions per 1000 and cells visited (mean ± sd over
    the per-seed means)."""
    lines = ["| level | episodes per seed | " + " | ".join(agents) + " |",
             "|---|---:|" + "---:|" * len(agents)]
    for level in rep["levels"]:
        n_ep = sum(e["level"] == level for e in rep["episodes"])
        cells = []
        for a in agents:
            t = list(per_seed_of(rep, a, [level], "targets_per_1000").values())
            c = list(per_seed_of(rep, a, [level], "collisions_per_1000").values())
            v = [r["cells_visited"] for r in rep["records"]
                 if r["agent"] == a and r["level"] == level]
            cells.append(f"{ms(t)} / {ms(c)} / {np.mean(v):.0f}" if t else "")
        lines.append(f"| {level} | {n_ep} | " + " | ".join(cells) + " |")
    return lines


def secondary(rep: dict, others: list[str], family: Family) -> list[dict]:
    """Each arm against the hand-set arm, paired over their common seeds: the normalised
    targets score per level and on all procedural layouts (except tuned's there: the primary
    endpoint), and the collisions per 1000 on the procedural layouts; added to ``family``."""
    from neffer.evaluation.statistics import paired_t

    proc = rep["procedural_levels"]
    groups = [("procedural", proc), *((lv, [lv]) for lv in rep["levels"])]
    rows = []
    for arm in others:
        for where, levels in groups:
            for key in ("targets_score", "collisions_per_1000"):
                if key == "collisions_per_1000" and where != "procedural":
                    continue
                if arm == "tuned" and where == "procedural" and key == "targets_score":
                    continue  # the primary endpoint
                a, b = paired_of(rep, arm, "handset", levels, key)
                if len(a) < 2:
                    continue
                c = paired_t(a, b)
                name = family.add(f"{arm} − handset, {where}: {key}", c["p"])
                rows.append({"name": name, "arm": arm, "where": where, "key": key, **c})
    return rows


def secondary_table(rows: list[dict], adjusted: dict) -> list[str]:
    lines = ["| arm − handset | where | measure | difference [95% t] | seeds | paired t p | "
             "Holm p |", "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        adj = adjusted[r["name"]]
        what = "normalised targets score" if r["key"] == "targets_score" else "collisions / 1000"
        lines.append(f"| {r['arm']} | {r['where']} | {what} | {r['diff']:+.3f} "
                     f"[{r['lo']:+.3f}, {r['hi']:+.3f}] | {r['n']} | {r['p']:.2g} | "
                     f"{adj.p:.2g}{' (rejected)' if adj.reject else ''} |")
    return lines


def equivalence(rep: dict, others: list[str], family: Family) -> list[tuple]:
    """TOST per arm: its procedural score within ±:data:`TOST_MARGIN` of the hand-set arm's,
    paired over the common seeds; added to ``family``."""
    from neffer.evaluation.statistics import tost_paired

    rows = []
    for arm in others:
        a, b = paired_of(rep, arm, "handset", rep["procedural_levels"])
        if len(a) < 2:
            continue
        t = tost_paired(a, b, TOST_MARGIN)
        rows.append((arm, t, family.add(f"TOST {arm} vs handset: procedural score", t["p"])))
    return rows


def equivalence_table(rows: list[tuple], adjusted: dict) -> list[str]:
    lines = ["| arm | arm − handset, procedural score [90% t] | margin | TOST p | Holm p | "
             "equivalent after Holm |", "|---|---:|---:|---:|---:|---|"]
    for arm, t, name in rows:
        adj = adjusted[name]
        lines.append(f"| {arm} | {t['diff']:+.3f} [{t['lo']:+.3f}, {t['hi']:+.3f}] | "
                     f"±{TOST_MARGIN:.2f} | {t['p']:.2g} | {adj.p:.2g} | "
                     f"{'yes' if adj.reject else 'no'} |")
    return lines


GOAL_GAIN = 0.10
"""The goal on the primary endpoint's scale: an arm whose procedural score beats the hand-set
arm's by at least this much, its interval excluding 0 ..."""
GOAL_TURING = 0.9
"""... with the Turing conditions holding at the end in at least this fraction of its seeds."""


def goal_table(rep: dict, arms: dict[str, list[RunRecord]], rows: list[dict],
               adjusted: dict, pe: dict | None) -> list[str]:
    """Per arm: its procedural score minus the hand-set arm's [95% t] (the primary endpoint for
    ``tuned``, the Holm-corrected secondary test for the others), the seeds whose final
    templates meet all five Turing conditions (Wilson interval), and whether the arm meets the
    goal (:data:`GOAL_GAIN`, :data:`GOAL_TURING`)."""
    from neffer.evaluation.statistics import wilson

    lines = [f"| arm | arm − handset, procedural score [95% t] | p (Holm for the secondary "
             f"arms) | Turing conditions at the end [95% Wilson] | gain >= +{GOAL_GAIN:.2f}, "
             f"interval above 0 | Turing in >= {GOAL_TURING:.0%} of seeds |",
             "|---|---:|---:|---:|---|---|"]
    for arm in (a for a in TUNED_ARMS if arms[a]):
        if arm == "tuned" and pe is not None and "diff" in pe:
            c, p = pe, f"{pe['p']:.2g} (primary)"
        else:
            found = [r for r in rows if r["arm"] == arm and r["where"] == "procedural"
                     and r["key"] == "targets_score"]
            if not found:
                continue
            c, p = found[0], f"{adjusted[found[0]['name']].p:.2g}"
        ok = [(r.final_templates["turing"] or {}).get("conditions_ok") == 1.0 for r in arms[arm]]
        lo, hi = wilson(sum(ok), len(ok))
        gain = c["diff"] >= GOAL_GAIN and c["lo"] > 0
        lines.append(f"| {arm} | {c['diff']:+.3f} [{c['lo']:+.3f}, {c['hi']:+.3f}] | {p} | "
                     f"{sum(ok)} of {len(ok)} [{lo:.2f}, {hi:.2f}] | {'yes' if gain else 'no'} "
                     f"| {'yes' if sum(ok) >= GOAL_TURING * len(ok) else 'no'} |")
    return lines


def power_lines(rep: dict, others: list[str]) -> list[str]:
    """What the seeds can detect on the primary endpoint's scale: per arm, the smallest mean
    difference from the hand-set arm that a paired t-test finds with 80% power at the 5% level,
    given the sd of the paired differences the arm showed."""
    lines = ["| arm | seeds | sd of the paired differences | detectable difference (80% "
             "power, 5% level) |", "|---|---:|---:|---:|"]
    for arm in others:
        a, b = paired_of(rep, arm, "handset", rep["procedural_levels"])
        if len(a) < 2:
            continue
        sd = float(np.std(np.subtract(a, b), ddof=1))
        d = detectable_effect(len(a))
        lines.append(f"| {arm} | {len(a)} | {sd:.3f} | {d * sd:.3f} ({d:.2f} sd) |")
    return lines


def _weights_table(arms: dict[str, list[RunRecord]]) -> list[str]:
    present = [a for a in ARMS if arms[a]]
    lines = ["| RF weight | " + " | ".join(present) + " |", "|---|" + "---:|" * len(present)]
    for k in RF_KEYS:
        lines.append(f"| {k} | " + " | ".join(ms([r.rf_weights[k] for r in arms[a]])
                                             for a in present) + " |")
    return lines


def _motor_map(r: RunRecord) -> dict[str, float]:
    """The learner's motor map at the end of the run (its last checkpoint): the forward step
    over all units, and the action of the unit that wins on the zero input (a robot that
    senses nothing)."""
    return _motor_map_of(r.job.run_dir, r.job.seeds.index(r.seed))


@functools.cache
def _motor_map_of(run_dir: Path, robot: int) -> dict[str, float]:
    from neffer.protocol.checkpoint import read_checkpoint

    state = read_checkpoint(run_dir / "checkpoint.pt")["learners"]
    w_in, w_out = state["motor_map"]["w_in"][robot], state["motor_map"]["w_out"][robot]
    empty = int((w_in ** 2).sum(-1).argmin())
    return {"forward": float(w_out[:, 1].mean()), "empty_forward": float(w_out[empty, 1]),
            "empty_turn": float(w_out[empty, 0])}


def _perception_table(arms: dict[str, list[RunRecord]]) -> list[str]:
    rows = {
        "distinct patterns, phase 2": lambda r: r.segment("phase_2").distinct_patterns,
        "settle time, phase 2 (CNN time units)": lambda r: r.segment("phase_2").settle_time_mean,
        "growing modes of the final templates": lambda r: r.final_templates["unstable_modes"],
        "Turing conditions hold at the end (fraction)":
            lambda r: (r.final_templates["turing"] or {}).get("conditions_ok", float("nan")),
        **{f"final {k}": (lambda r, k=k: (r.final_templates["turing"] or {}).get(k, float("nan")))
           for k in ("mu", "eps", "s", "d1", "d2")},
        "phase-2 collisions / 1000": lambda r: r.segment("phase_2").collisions_per_1000,
        "phase-2 targets / 1000": lambda r: r.segment("phase_2").targets_per_1000,
        "motor map: forward step, mean over the units (px)":
            lambda r: _motor_map(r)["forward"],
        "motor map: zero-input winner's forward step (px)":
            lambda r: _motor_map(r)["empty_forward"],
        "training wall time per seed (s; a lockstep run's over its seeds)":
            lambda r: r.job.wall_time_s / len(r.job.seeds),
    }
    present = [a for a in ARMS if arms[a]]
    lines = ["| measure | " + " | ".join(present) + " |", "|---|" + "---:|" * len(present)]
    for name, get in rows.items():
        lines.append(f"| {name} | " + " | ".join(ms([get(r) for r in arms[a]])
                                                  for a in present) + " |")
    return lines


def stability_lines(arms: dict[str, list[RunRecord]]) -> list[str]:
    """Per arm: the fraction of readings whose motor-map winner changes under 2% CS noise,
    with each seed's trained map and the templates it ended with (``_stability``; the same
    measure as docs/ablations.md's), mean ± sd over seeds; descriptive."""
    cs, orientation = readings(0)
    lines = ["| arm | seeds | winner changes under 2% noise |", "|---|---:|---:|"]
    for arm in (a for a in ARMS if arms[a]):
        fractions: list[float] = []
        for run_dir in sorted({r.job.run_dir for r in arms[arm]}):
            fractions += winner_changes(run_dir, cs, orientation).values()
        if fractions:
            lines.append(f"| {arm} | {len(fractions)} | {ms(fractions)} |")
    return [f"The fraction of {len(cs)} readings (a reflex-only robot on the training arena "
            "from its start, seed 0) whose motor-map winner changes when the CSs get 2% noise "
            "(`neffer.perception.winner_change_fraction`), with each seed's trained map and "
            "its run's final templates (mean ± sd over seeds; descriptive, outside the tests "
            "above):", "", *lines]


def _tuning_lines(arms: dict[str, list[RunRecord]]) -> list[str]:
    black = [r.tuning_totals for r in arms["blackbox"]]
    out = []
    for arm in GRADIENT_ARMS:
        tuned = [r.tuning_totals for r in arms[arm]]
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
    evolved = {r.job.run_dir: r.job.tuning for r in arms["evolved"]}
    for run_dir, t in evolved.items():
        sel = t["selected"]
        cands = json.loads((run_dir / "evolution.json").read_text())["candidates"]
        fit, val = ([c[k] for c in cands] for k in ("fitness", "validation"))
        start = next((c for c in cands if c["index"] == "handset"), None)
        where = ("the hand-set start" if sel["index"] == "handset" else
                 f"candidate {sel['index']} of generation {sel['generation']}")
        out.append(f"- `evolved`: one search of {t['generations']} generations, "
                   f"{t['candidates']} candidates (CMA-ES, `cmaes`), "
                   f"{t['robot_iterations']:,} robot iterations in "
                   f"{t['wall_time_s'] / 60:.0f} min; best training-layout fitness per "
                   f"generation " + ", ".join(f"{v:+.3f}" for v in
                                             t["best_fitness_per_generation"])
                   + f"; selected on the validation layouts: {where} (fitness "
                   f"{sel['fitness']:+.3f}, validation {sel['validation']:+.3f}; mu "
                   f"{sel['mu']:.4f}, eps {sel['eps']:.4f}, s {sel['s']:.4f}, D1 "
                   f"{sel['d1']:.4f}, D2 {sel['d2']:.4f})"
                   + (f"; the hand-set start scored fitness {start['fitness']:+.3f}, "
                      f"validation {start['validation']:+.3f}" if start else "")
                   + (f"; over the {len(cands)} candidates fitness and validation score "
                      f"correlate r = {np.corrcoef(fit, val)[0, 1]:.2f}" if len(cands) > 2
                      else "")
                   + ". Its seeds share these templates: the intervals over seeds hold the "
                   "learning's noise, not the search's.")
    if black:
        best = ms([t["best_score"] for t in black])
        out.append(f"- `blackbox`: {ms([t['trials'] for t in black])} trials per run "
                   f"(Optuna TPE), {ms([t['rejected'] for t in black])} proposals outside the "
                   f"Turing regime rejected; best trial's mean RF {best}.")
    return out


# ---------------------------------------------------------------------------- figures
def _curve(r: RunRecord, column: str, bins: np.ndarray, phase: str | None = "phase_2"
           ) -> np.ndarray:
    """Per-bin sum of ``column`` over seed ``r``'s learner's training rows of its run's
    ``metrics.csv``, per 1000 iterations: those of ``phase`` (counted from its first row),
    or of the whole training (``phase=None``, counted from the start)."""
    its, vals = [], []
    with open(r.job.run_dir / "metrics.csv") as fh:
        for row in csv.DictReader(fh):
            if row["robot"] == "learner" and row["stage"] == "train" and \
                    int(row["seed"]) == r.seed and (phase is None or row["phase"] == phase):
                its.append(int(row["iteration"]))
                vals.append(float(row[column]))
    if not its:
        return np.full(len(bins) - 1, np.nan)
    its_a = np.asarray(its) - (its[0] if phase is not None else 0)
    sums, _ = np.histogram(its_a, bins=bins, weights=np.asarray(vals))
    return sums * 1000.0 / np.diff(bins)


def figures(arms: dict[str, list[RunRecord]], rep: dict, fig_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    colours = {"handset": "tab:blue", "tuned": "tab:red", "tuned_region": "tab:purple",
               "tuned_probe": "tab:brown", "tuned_readout": "tab:orange",
               "blackbox": "tab:green", "evolved": "tab:olive", "random_turing": "tab:gray"}
    n2 = arms["handset"][0].segment("phase_2").iterations
    bins = np.linspace(0, n2, min(21, max(n2 // 10, 2)) + 1)
    mid = (bins[1:] + bins[:-1]) / 2
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, column, title in ((axes[0], "collisions", "phase-2 collisions / 1000"),
                              (axes[1], "targets", "phase-2 targets / 1000")):
        for a in (a for a in ARMS if arms[a]):
            curves = np.array([_curve(r, column, bins) for r in arms[a]])
            m, sd = np.nanmean(curves, 0), np.nanstd(curves, 0)
            ax.plot(mid, m, color=colours[a], label=a)
            ax.fill_between(mid, m - sd, m + sd, color=colours[a], alpha=0.2)
        ax.set(title=title + " (mean ± sd over seeds)", xlabel="phase-2 iteration")
        ax.legend()
    ax = axes[2]
    for arm in GRADIENT_ARMS:
        losses = []
        for r in arms[arm]:
            path = r.job.run_dir / "tuning.csv"
            if path.exists():  # a lockstep run's rows name their seed
                with open(path) as fh:
                    losses.append([float(x["loss"]) for x in csv.DictReader(fh)
                                   if int(x.get("seed", r.seed)) == r.seed])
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

    levels = [*rep["procedural_levels"], *(lv for lv in rep["levels"]
                                            if lv not in rep["procedural_levels"])]
    fig, axes = plt.subplots(1, len(levels), figsize=(3.6 * len(levels), 3.6), squeeze=False)
    for j, level in enumerate(levels):
        ax = axes[0][j]
        present = [a for a in ARMS if arms[a]]
        for x, a in enumerate(present):
            v = list(per_seed_of(rep, a, [level]).values())
            jitter = np.linspace(-0.15, 0.15, len(v))
            ax.scatter(x + jitter, v, color=colours[a], s=14)
            if v:
                ax.hlines(np.mean(v), x - 0.3, x + 0.3, color="k")
        ax.axhline(0, color="grey", lw=0.8, ls=":")
        ax.set_xticks(range(len(present)), present, rotation=30, fontsize=8)
        ax.set_title(f"{level}: normalised targets score", fontsize=9)
    fig.tight_layout()
    fig.savefig(fig_dir / "comparison_points.png", dpi=90)
    plt.close(fig)
    return ["![learning curves](figures/comparison_curves.png)", "",
            "![per-seed normalised scores on the suite](figures/comparison_points.png)"]


# ---------------------------------------------------------------------------- standard RL
RL_NAMES = {"ppo": "PPO", "dqn": "DQN", "random": "random policy"}


def load_rl(rl_out: Path) -> dict[str, list[dict]]:
    """``experiments/rl_baseline.py``'s runs: arm name -> summaries (sorted by seed), in the
    order of its plan; empty where that script has not been run."""
    arms: dict[str, list[dict]] = {}
    for path in sorted((rl_out / "runs").glob("*/summary.json")):
        s = json.loads(path.read_text())
        if "arm" in s:
            s["_dir"] = path.parent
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


def _rl_summary(rl: dict[str, list[dict]]) -> list[str]:
    """Seeds, training steps, robots in lockstep and time per run of each RL arm."""
    return [f"- `{name}` ({rl_label(runs[0])}): {len(runs)} seeds x {runs[0]['train_steps']} "
            f"training steps ({runs[0].get('n_envs', 1)} robots in lockstep), "
            f"{np.mean([r['wall_time_s'] for r in runs]):.0f} s per run"
            for name, runs in rl.items()]


def memorisation_lines(rep: dict, rl: dict[str, list[dict]]) -> list[str]:
    """Each RL arm trained on random layouts beside its twin trained on the training arena
    (same algorithm, observation and budget): targets per 1000 on the training arena and on
    the procedural layouts, and the normalised procedural score. An arm that memorised its
    arena scores on it and not on new layouts; one that learned the task scores on both."""
    lines = ["| arm | seeds | training arena: targets / 1000 | procedural layouts: targets / "
             "1000 | procedural layouts: normalised score [95% t] |", "|---|---:|---:|---:|---:|"]
    proc = rep["procedural_levels"]
    for name in rl:
        if name not in rep["agents"]:
            continue
        per = per_seed_of(rep, name, proc)
        if not per:
            continue
        train = list(per_seed_of(rep, name, ["training"], "targets_per_1000").values())
        held = list(per_seed_of(rep, name, proc, "targets_per_1000").values())
        lines.append(f"| {name} | {len(per)} | {ms(train) if train else ''} | {ms(held)} | "
                     f"{score_cell(list(per.values()))} |")
    return lines


def rl_figure(arms: dict[str, list[RunRecord]], rl: dict[str, list[dict]], fig_dir: Path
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
                band(ax, mid, np.array([_curve(r, col, bins, phase=None)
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
def run_minutes(arms: dict[str, list[RunRecord]]) -> dict[str, float]:
    """Arm -> the minutes its runs took (training and suite, each run once: the hand-set
    arm's seeds share one), from their summaries."""
    out = {}
    for arm, runs in arms.items():
        jobs = {r.job.run_dir: r.job for r in runs}.values()
        if jobs:  # the evolved arm's search ran before its training
            out[arm] = sum(j.wall_time_s + (j.evaluation or {}).get("wall_time_s", 0.0)
                           + ((j.tuning or {}).get("wall_time_s", 0.0)
                              if (j.tuning or {}).get("method") == "evolved" else 0.0)
                           for j in jobs) / 60
    return out


def write_doc(doc: Path, out: Path, command: str, wall: float,
              rl_out: Path | None = None) -> None:
    """Write ``doc`` from the runs in ``out`` and, where ``rl_out`` holds them, the RL
    baseline's runs (keeping the discussion below the marker)."""
    arms = load_runs(out)
    rl = load_rl(rl_out) if rl_out is not None else {}
    rl = {k: v for k, v in rl.items() if all((r["_dir"] / "evaluation.json").exists()
                                             for r in v)}
    rep = merge({**template_sources(arms), **rl_sources(rl)})
    present = [a for a in ARMS if arms[a]]
    others = [a for a in present if a != "handset"]
    first = arms["handset"][0]
    suite = rep["suite"]
    n_layouts = len({e["layout"] for e in rep["episodes"]})
    family = Family()
    rows = secondary(rep, others, family)
    eq_rows = equivalence(rep, others, family)
    adjusted = family.adjusted()
    pe = primary(rep) if "tuned" in others else None
    seeds = ", ".join(f"{a} {len(arms[a])}" for a in present)
    compute = run_minutes(arms)
    text = [
        "# Hand-set, gradient-tuned and black-box templates", "",
        f"Generated by `{command}` ({wall / 60:.1f} min on this machine for the runs it had "
        f"left; the runs themselves took {sum(compute.values()):.0f} min of one core in all: "
        + ", ".join(f"{a} {m:.0f}" for a, m in compute.items())
        + f"; seeds per arm: {seeds}, from 1000); every number below comes from those runs. "
        "All arms: the default "
        "config with `cnn.feature=tanh` (the motor map reads tanh of both layers' settled "
        f"state), phase 1 until {first.segment('phase_1').rf_updates} RF updates, phase 2 "
        f"{first.segment('phase_2').iterations} iterations (where the tuned arms tune), then every "
        f"robot frozen on the `eval={suite['name']}` suite: {len(rep['episodes'])} episodes of "
        f"{suite['iterations']} iterations on {n_layouts} layouts (the arenas "
        f"{', '.join(suite['arenas'])} and {suite['layouts']} procedural layouts per level "
        f"{', '.join(rep['procedural_levels'])}, each from {suite['starts']} start poses; "
        "docs/evaluation.md). Arms: " + ", ".join(ARM_TEXT[a] for a in ARMS if arms[a])
        + ". Each arm is one run, its seeds in lockstep; where an arm tunes or draws "
        "templates, each seed its own, with a tuner of its own (a seed runs as it would "
        "alone, bit for bit: `benchmarks/bench_lockstep.py`). A seed's reflex-only "
        "control and hand-designed robot are the same in every arm (they meet the same "
        f"episodes and noise; records that differ between arms: {rep['mismatches']}), and "
        "every score is normalised by the same per-layout gaps, over all the runs in this "
        "document.", ""]
    if pe is not None and "diff" not in pe:
        text += [f"**Primary endpoint**: tuned minus hand-set in the learner's mean normalised "
                 f"targets score on the procedural layouts, paired over seeds; not computable "
                 f"here: {pe['n']} seeds with a score on both arms (a layout has no score "
                 f"where the designed controller finds no more than the reflexes).", ""]
    elif pe is not None:
        text += [
            f"**Primary endpoint** (declared before any table): tuned minus hand-set in the "
            f"learner's mean normalised targets score on the procedural held-out layouts "
            f"(levels {', '.join(pe['levels'])}; 0 = the reflexes alone, 1 = the hand-designed "
            f"controller), paired over {pe['n']} seeds, with its t interval: "
            f"**{pe['diff']:+.3f} [{pe['lo']:+.3f}, {pe['hi']:+.3f}]** (paired t p = "
            f"{pe['p']:.2g}, Wilcoxon p = {pe['wilcoxon_p']:.2g}). Every other test below is "
            f"secondary, Holm-corrected within this document ({len(adjusted)} tests).", ""]
    text += [
        "## Scores on the suite", "",
        "Per agent: the normalised targets score (per seed the mean over the layouts of a "
        "level, then the mean over seeds with its t interval), its IQM over seeds x procedural "
        "layouts with rliable's stratified-bootstrap interval, the probability that the arm "
        "scores above the hand-set arm on a procedural layout (rliable), and the collisions "
        "relative to the control's.", "",
        *score_table(rep, present), "",
        "Targets / collisions per 1000 iterations / cells visited per episode (mean ± sd over "
        "seeds):", "",
        *raw_table(rep, [*present, *ROLES]), "",
        "## Each arm against the hand-set one", "",
        *secondary_table(rows, adjusted), "",
        f"Equivalence (TOST, margin ±{TOST_MARGIN:.2f} of the normalised score: a tenth of "
        "the designed controller's gain over the reflexes):", "",
        *equivalence_table(eq_rows, adjusted), "",
        "## The goal: a gain that keeps the Turing regime", "",
        f"An arm meets it where its procedural score beats the hand-set arm's by at least "
        f"+{GOAL_GAIN:.2f} with its interval above 0, and its final templates meet the Turing "
        f"conditions in at least {GOAL_TURING:.0%} of its seeds:", "",
        *goal_table(rep, arms, rows, adjusted, pe), "",
        "## What the seeds can detect", "",
        "On the primary endpoint's scale (the paired difference of the procedural score), "
        "from the sd of the differences each arm showed (noncentral t):", "",
        *power_lines(rep, others), "",
        "## Final RF weights (mean ± sd)", "", *_weights_table(arms), "",
        "## What tuning did to the perception (and what the motor map learned)", "",
        *_perception_table(arms), "",
        *_tuning_lines(arms), "",
        "## How stable each arm's code is", "", *stability_lines(arms), "",
        "## Figures", "", *figures(arms, rep, doc.parent / "figures"), "",
    ]
    if rl:
        text += [
            "## Standard RL on the same task", "",
            "`experiments/rl_baseline.py` (run by `make rl`): "
            "stable-baselines3 PPO (continuous actions) and DQN (discrete turns) on "
            "`neffer/Navigation-v0`, the same world, sensors and reflexes as the learner "
            "(docs/envs.md), rewarded by the task reward (+1 per target found, -1 per "
            "iteration with a contact), observing the CS vector (`cs`) or the settled pattern "
            "(`pattern`), for the paper's budget of robot iterations (1x: the protocol's "
            "phase 1 + phase 2) or ten times it, on the training arena from its start pose "
            "or on a new random layout and start pose every episode (the arm trained for "
            "generalisation; its layouts are drawn from `neffer.world.TRAINING_LAYOUT_SEEDS`, "
            "none of the suite's). Each trained policy is frozen (deterministic actions) and "
            "evaluated on the same suite as the learners, beside its own seed's control and "
            "designed robot, through `neffer.envs.ModelPolicy`; scored with the same gaps. "
            "Runs:", "", *_rl_summary(rl), "",
            *score_table(rep, [*present[:1], *rl]), "",
            "Targets / collisions per 1000 / cells visited:", "",
            *raw_table(rep, list(rl)), "",
            "Memorised or learned: each arm's targets on the arena it trained on against "
            "the procedural layouts that no arm trained on:", "",
            *memorisation_lines(rep, rl), "",
            *rl_figure(arms, rl, doc.parent / "figures"), ""]
    write_doc_keeping_discussion(doc, text)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20,
                    help="seeds of the arms of FULL_ARMS (handset, tuned, tuned_probe, "
                         "blackbox, evolved, random_turing)")
    ap.add_argument("--arms", default=",".join(ARMS),
                    help="the arms to run, comma-separated (handset and tuned always run: the "
                         "primary endpoint's)")
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="the first seed (1000..: seeds no study that chose a default ran on)")
    ap.add_argument("--secondary-seeds", type=int, default=10,
                    help="seeds of the other arms (tuned_region, tuned_readout)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once")
    ap.add_argument("--suite", default="full", help="the eval suite of every run (conf/eval)")
    ap.add_argument("--out", default="outputs/compare")
    ap.add_argument("--doc", default="docs/comparison.md")
    ap.add_argument("--rl-out", default="outputs/rl",
                    help="experiments/rl_baseline.py's output folder (its runs join the doc)")
    ap.add_argument("--doc-only", action="store_true",
                    help="write the doc from the runs already in --out, without running")
    ap.add_argument("--print-runs", action="store_true",
                    help="print the command of every run, one per line, and exit (a scheduler "
                         "runs them as its jobs; then --doc-only)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every job")
    args = ap.parse_args(argv)
    arms = args.arms.split(",")
    unknown = sorted(set(arms) - set(ARMS))
    if unknown:
        ap.error(f"--arms: unknown {unknown}; the arms are {', '.join(ARMS)}")
    args.arms = tuple(a for a in TUNED_ARMS if a in arms or a in HEADLINE_ARMS)
    out = Path(args.out).resolve()
    t0 = time.perf_counter()
    command = "make compare" if argv is None and len(sys.argv) == 1 else \
        "python experiments/compare.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.print_runs:
        for _, cmd in commands(out, args.seeds, args.secondary_seeds, args.suite,
                               args.overrides, args.first_seed, args.arms):
            print(shlex.join(cmd))
        return
    if args.doc_only:  # the sweep's own record, where it left one
        record = out / "sweep.json"
        if record.exists():
            sweep = json.loads(record.read_text())
            command, wall = sweep["command"], sweep["wall_s"]
        else:
            wall = sum(j.wall_time_s for j in {r.job.run_dir: r.job for runs in
                                                load_runs(out).values() for r in runs}.values())
    else:
        run_sweep(out, args.seeds, args.secondary_seeds, args.jobs, args.suite,
                  args.overrides, args.first_seed, args.arms)
        wall = time.perf_counter() - t0
        (out / "sweep.json").write_text(json.dumps({"command": command, "wall_s": wall}))
    write_doc(Path(args.doc), out, command, wall, Path(args.rl_out).resolve())


if __name__ == "__main__":
    main()
