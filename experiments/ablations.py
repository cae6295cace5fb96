"""What each part of the learner is worth: the perception, the learning and the navigator's prior,
each arm one override away from the default, on the same seeds and evaluation suite
(``make ablations`` -> ``docs/ablations.md``).

    .venv/bin/python experiments/ablations.py [--seeds 20] [--first-seed 1000] [--jobs 2]
        [--suite full] [--arms all] [--out outputs/ablations] [--doc docs/ablations.md]
        [--doc-only] [extra overrides...]

1. **Runs** (:data:`ARMS`): per arm one ``python -m neffer`` run of all the seeds in lockstep,
   only the learner trained (``protocol.control=false protocol.designed=false``: the suite
   adds each seed's control and designed robot, which read nothing a run learns), evaluated
   on ``eval=<suite>``; in ``<out>/<arm>/`` (its log in ``run.log``); a run with its
   ``evaluation.json`` is skipped, so an interrupted study resumes.

   - perception (``encoder=``): ``turing`` (the default, the paper's settled pattern),
     ``afferent`` (x0 itself), ``cs`` (the CS vector), ``random`` (a seeded random projection
     of the CSs), ``no_diffusion`` (the RD-CNN with D1 = D2 = 0);
   - learning: ``untrained`` (``motor_map.frozen=true``: the random initial association),
     ``scripted`` (``navigation.policy=scripted``: the navigator's prior alone, no map),
     ``classic`` (``motor_map.rule=classic``: ``w_in`` a self-organising map),
     ``baseline_gate`` (``motor_map.gate=baseline``).

2. **The decomposition** (``_suite.merge``: every arm scored with the same per-layout gaps):
   the primary endpoint (declared first) is the default learner's normalised targets score on
   the procedural layouts; the decomposition rows are paired differences of that endpoint over
   seeds with their t intervals, Holm-corrected together: the prior (scripted against the
   control, whose score is 0), the learning (default against untrained and against scripted),
   the perception (default against each other code) and the rule (classic, the baseline gate
   against the default). The Turing perception is said to help only where it beats both
   ``afferent`` and ``cs`` by at least :data:`HELPS` of the default's score with Holm p < 0.05.
3. **Stability of each code**: the fraction of readings whose motor-map winner changes when
   the CSs get 2% noise (``neffer.perception.winner_change_fraction``), on the readings of a
   reflex-only robot on the training arena, with each seed's trained map.

Extra arguments are Hydra overrides for every run (the tests use them for a tiny study). The
hand-written discussion below the ``<!-- discussion -->`` marker of an existing doc is kept.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _runs import finished, run_logged
from _stability import readings, winner_changes
from _stats import detectable_effect, ms, write_doc_keeping_discussion
from _suite import ROLES, Family, layout_matrix, merge, paired_of, per_seed_of, score_cell

from neffer.evaluation.statistics import iqm_interval, one_sample_t, one_sided_t, paired_t
from neffer.navigation import NEAR_RANGE
from neffer.protocol.summary import Summary

DEFAULT = "turing"
ARMS: dict[str, tuple[str, ...]] = {
    "turing": (),
    "afferent": ("encoder=afferent",),
    "cs": ("encoder=cs",),
    "scripted": ("navigation.policy=scripted",),
    "untrained": ("motor_map.frozen=true",),
    "avoid": ("navigation=avoid",),
    "random": ("encoder=random",),
    "classic": ("motor_map.rule=classic",),
    "baseline_gate": ("motor_map.gate=baseline",),
    "no_diffusion": ("encoder=no_diffusion",),
}
"""Arm -> its overrides of the default learner (``turing``), in the order they run: the
decomposition's first rows first, ``no_diffusion`` last (without diffusion no settle meets its
certificate, so every settle runs to ``t_max``: the slowest arm)."""
PERCEPTION = ("afferent", "cs", "random", "no_diffusion")
LEARNER_ONLY = ("protocol.control=false", "protocol.designed=false",
                "protocol.eval_iterations=0")
HELPS = 0.15
"""The Turing perception helps where it beats ``afferent`` and ``cs`` by at least this
fraction of the default learner's procedural score (with Holm p < 0.05)."""
SELECT: dict[str, tuple[str, ...]] = {
    "target": (),
    "near": ("navigation.map_acts=target_near",),
    "near_classic": ("navigation.map_acts=target_near", "motor_map.rule=classic"),
    "two_sided": ("motor_map.two_sided=true",),
    "near_two_sided": ("navigation=avoid",),
    "near_classic_two_sided": ("navigation=avoid", "motor_map.rule=classic"),
    "near20_two_sided": ("navigation=avoid", "navigation.near_range=20"),
    "near45_two_sided": ("navigation=avoid", "navigation.near_range=45"),
    "front_two_sided": ("navigation=avoid", "navigation.map_acts=target_front"),
    "near_two_sided_step": ("navigation=avoid", "navigation.turn_only=false"),
    "near_two_sided_penalty20": ("navigation=avoid", "motor_map.collision_penalty=20"),
    "near_two_sided_penalty100": ("navigation=avoid", "motor_map.collision_penalty=100"),
}
"""The candidate navigators whose map also acts near obstacles (and the default, ``target``),
run on the tuning seeds (``--tune-seeds``, none of the evaluation seeds) on the ``light``
suite; the one :func:`select` picks is the ``avoid`` arm (``navigation=avoid``) if it is
``near_two_sided``, which the doc checks."""
AVOID_RATIO = 0.5
"""Bar of the avoiding navigator: at most this fraction of its control's collisions."""
NONINFERIORITY = 0.10
"""Non-inferiority margin of the avoiding navigator's procedural score against the default
learner's (the same ±0.10 of the normalised score as the docs' equivalence margins)."""
# ---------------------------------------------------------------------------- the runs
def _command(overrides: Sequence[str], seeds: list[int], run_dir: Path, suite: str,
             extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "neffer", f"seed=[{','.join(map(str, seeds))}]",
            *overrides, *LEARNER_ONLY, f"eval={suite}", "figures=false",
            f"hydra.run.dir={run_dir}", *extra]


def command(arm: str, seeds: list[int], out: Path, suite: str, extra: list[str]) -> list[str]:
    return _command(ARMS[arm], seeds, out / arm, suite, extra)


def _run(run_dir: Path, cmd: list[str], label: str) -> float:
    return 0.0 if finished(run_dir) else run_logged(run_dir, cmd, label)


def run_one(arm: str, seeds: list[int], out: Path, suite: str, extra: list[str]) -> float:
    """One arm's run into ``out/arm``; its wall time (0 where it was done)."""
    return _run(out / arm, command(arm, seeds, out, suite, extra), arm)


def select_one(name: str, seeds: list[int], out: Path, suite: str, extra: list[str]) -> float:
    """One candidate navigator's run on the tuning seeds into ``out/select/name``."""
    run_dir = out / "select" / name
    return _run(run_dir, _command(SELECT[name], seeds, run_dir, suite, extra), f"select/{name}")


def done_arms(out: Path) -> list[str]:
    return [a for a in ARMS if (out / a / "evaluation.json").exists()]


def _merged(run_dirs: dict[str, Path]) -> dict[str, Any]:
    """The runs ``name -> run directory`` on their suite, one evaluation (``_suite.merge``)."""
    sources = {}
    for name, run_dir in run_dirs.items():
        sources[name] = [(r.seed, run_dir) for r in Summary.read(run_dir).runs]
    return merge(sources)


def load_report(out: Path, templates: dict[str, list[tuple[int, Path]]] | None = None
                ) -> dict[str, Any]:
    """Every finished arm on its suite, one evaluation; with ``templates`` (:func:`template_
    sources`), the comparison's template arms in the same one where they ran on the same
    suite (else without them)."""
    sources = {a: [(r.seed, out / a) for r in Summary.read(out / a).runs]
               for a in done_arms(out)}
    if templates:
        try:
            return merge({**sources, **templates})
        except SystemExit:  # evaluated on another suite: not comparable here
            pass
    return merge(sources)


def template_sources(compare_out: Path | None) -> dict[str, list[tuple[int, Path]]]:
    """The template arms of ``experiments/compare.py`` (docs/comparison.md) finished in
    ``compare_out`` (``runs/<arm>/<run>/``), as agents ``cnn=<arm>``: the rows that join this
    document's perception arms."""
    sources: dict[str, list[tuple[int, Path]]] = {}
    if compare_out is None:
        return sources
    for path in sorted(compare_out.glob("runs/*/*/evaluation.json")):
        runs = Summary.read(path.parent).runs
        sources.setdefault(f"cnn={path.parent.parent.name}", []).extend(
            (r.seed, path.parent) for r in runs)
    return {k: sorted(v) for k, v in sources.items()}


def select_report(out: Path) -> dict[str, Any] | None:
    """The finished candidates on their suite, one evaluation (None: none has run)."""
    dirs = {n: out / "select" / n for n in SELECT
            if (out / "select" / n / "evaluation.json").exists()}
    return _merged(dirs) if dirs else None


def select(rep: dict) -> str | None:
    """The rule, declared before the runs: among the candidates whose mean procedural
    collision ratio (to the control) is at most :data:`AVOID_RATIO`, the one with the highest
    mean procedural score; None where none is under the bar."""
    proc = rep["procedural_levels"]
    best, best_score = None, -np.inf
    for name in SELECT:
        if name not in rep["agents"]:
            continue
        ratio = per_seed_of(rep, name, proc, "collision_ratio")
        score = per_seed_of(rep, name, proc)
        if ratio and np.mean(list(ratio.values())) <= AVOID_RATIO \
                and np.mean(list(score.values())) > best_score:
            best, best_score = name, float(np.mean(list(score.values())))
    return best


# ---------------------------------------------------------------------------- the doc
def _diff(rep: dict, a: str, b: str | None) -> dict[str, Any] | None:
    """Paired t of a minus b (None: against 0, the control) on the procedural score."""
    proc = rep["procedural_levels"]
    if b is None:
        x = list(per_seed_of(rep, a, proc).values())
        if len(x) < 2:
            return None
        est = one_sample_t(x)
        return {"diff": est["mean"], "lo": est["lo"], "hi": est["hi"], "p": est["p"],
                "n": est["n"]}
    x, y = paired_of(rep, a, b, proc)
    return paired_t(x, y) if len(x) >= 2 else None


DECOMPOSITION = (
    ("prior", "scripted", None, "the navigator's prior alone (scripted) against the control"),
    ("learning", DEFAULT, "untrained", "the learned map against its untrained start"),
    ("learning", DEFAULT, "scripted", "the learned map against the prior alone"),
    *(("perception", DEFAULT, p, f"the settled pattern against `{p}`") for p in PERCEPTION),
    ("rule", "classic", DEFAULT, "the classic rule against the paper's"),
    ("rule", "baseline_gate", DEFAULT, "the baseline gate against the positive one"),
)
"""(part, a, b, what): the rows of the decomposition, each a minus b (b None: the control)."""


def avoid_tests(rep: dict, family: Family, arm: str = "avoid") -> dict[str, Any] | None:
    """The bars of the avoiding navigator on the evaluation seeds (procedural layouts), each
    test added to the document's Holm family: its collisions at most :data:`AVOID_RATIO` of
    its control's (one-sided t of the per-seed mean collision ratio), its score non-inferior
    to the default learner's (one-sided t of the paired difference against
    ``-NONINFERIORITY``), and how much of the gap to the designed controller it closes."""
    if arm not in rep["agents"] or DEFAULT not in rep["agents"]:
        return None
    proc = rep["procedural_levels"]
    ratio = list(per_seed_of(rep, arm, proc, "collision_ratio").values())
    x, y = paired_of(rep, arm, DEFAULT, proc)
    if len(ratio) < 2 or len(x) < 2:
        return None
    col = one_sided_t(ratio, AVOID_RATIO, "less")
    d = np.asarray(x) - np.asarray(y)
    tgt = one_sided_t(d, -NONINFERIORITY, "greater")

    def rate(agent: str, key: str) -> float:
        return float(np.mean(list(per_seed_of(rep, agent, proc, key).values())))
    c = {a: rate(a, "collisions_per_1000") for a in (arm, DEFAULT, "control", "designed")}
    t = {a: rate(a, "targets_per_1000") for a in (arm, DEFAULT, "control", "designed")}
    s_arm, s_def = float(np.mean(x)), float(np.mean(y))
    return {"collisions": {**col, "name": family.add(f"{arm}: collisions < "
                                                     f"{AVOID_RATIO:g} x control", col["p"])},
            "targets": {**tgt, "name": family.add(f"{arm} − {DEFAULT}: non-inferior by "
                                                  f"{NONINFERIORITY:g}", tgt["p"])},
            "score": (s_arm, s_def), "collision_rate": c, "target_rate": t,
            "gap_targets": (s_arm - s_def) / (1.0 - s_def) if s_def != 1.0 else float("nan"),
            "gap_collisions": ((c[DEFAULT] - c[arm]) / (c[DEFAULT] - c["designed"])
                               if c[DEFAULT] != c["designed"] else float("nan"))}


def decomposition(rep: dict) -> tuple[list[dict], dict, dict[str, Any] | None]:
    family = Family()
    avoid = avoid_tests(rep, family)
    rows = []
    for part, a, b, what in DECOMPOSITION:
        if a not in rep["agents"] or (b is not None and b not in rep["agents"]):
            continue
        c = _diff(rep, a, b)
        if c is None:
            continue
        name = family.add(f"{a} − {b or 'control'}", c["p"])
        rows.append({"part": part, "a": a, "b": b or "control", "what": what, "name": name,
                     **c})
    return rows, family.adjusted(), avoid


def verdict(rep: dict, rows: list[dict], adjusted: dict) -> str:
    """Whether the Turing perception helps: it beats afferent and cs by >= HELPS of the
    default's score, Holm p < 0.05, both."""
    base = list(per_seed_of(rep, DEFAULT, rep["procedural_levels"]).values())
    if not base:
        return "(no default arm yet)"
    score = float(np.mean(base))
    need = HELPS * abs(score)
    parts = []
    ok = True
    for code in ("afferent", "cs"):
        row = next((r for r in rows if r["a"] == DEFAULT and r["b"] == code), None)
        if row is None:
            return f"(the `{code}` arm has not run: no verdict on the perception)"
        adj = adjusted[row["name"]]
        hit = row["diff"] >= need and adj.reject
        ok &= hit
        parts.append(f"against `{code}` {row['diff']:+.3f} [{row['lo']:+.3f}, {row['hi']:+.3f}]"
                     f" (Holm p {adj.p:.2g})")
    head = ("**The Turing perception helps**" if ok else
            "**The Turing perception does not help here**")
    return (f"{head}: the bar is a gain of at least {HELPS:.0%} of the default's procedural "
            f"score ({score:+.3f}, so {need:.3f}) over both `afferent` and `cs` with Holm "
            f"p < 0.05; measured: " + "; ".join(parts) + ".")


def where_lines(rep: dict, agents: list[str]) -> list[str]:
    """Where each agent spends its procedural iterations, and where the ones that park are:
    an episode parks where the robot finds no target and visits fewer than half the cells
    its control visits on the same episode (a robot that goes from target to target also
    visits few cells, but finds them)."""
    proc = rep["procedural_levels"]
    ctrl = {(r["seed"], r["layout"], r["start"]): r["cells_visited"] for r in rep["records"]
            if r["agent"] == "control" and r["level"] in proc}
    lines = ["| agent | cells visited | a target in sight, per 1000 | an obstacle ahead within "
             f"{NEAR_RANGE:g} px, per 1000 | parked episodes (no target, under half the "
             "control's cells) | where the parked ones are: a target in sight / an obstacle "
             "near, per 1000 |",
             "|---|---:|---:|---:|---:|---|"]
    for a in [*agents, "control", "designed"]:
        recs = [r for r in rep["records"] if r["agent"] == a and r["level"] in proc]
        if not recs or "target_sensed_per_1000" not in recs[0]:
            continue
        parked = [r for r in recs if r["targets"] == 0 and r["cells_visited"]
                  < 0.5 * ctrl.get((r["seed"], r["layout"], r["start"]), 0)]
        where = (f"{np.mean([r['target_sensed_per_1000'] for r in parked]):.0f} / "
                 f"{np.mean([r['near_obstacle_per_1000'] for r in parked]):.0f}"
                 if parked else "")
        lines.append(f"| {a} | {np.mean([r['cells_visited'] for r in recs]):.0f} | "
                     f"{np.mean([r['target_sensed_per_1000'] for r in recs]):.0f} | "
                     f"{np.mean([r['near_obstacle_per_1000'] for r in recs]):.0f} | "
                     f"{len(parked)}/{len(recs)} | {where} |")
    return lines


def avoid_section(out: Path, rep: dict, avoid: dict[str, Any] | None,
                  adjusted: dict) -> list[str]:
    """The candidates on the tuning seeds, the rule that picked one, and its bars on the
    evaluation seeds."""
    lines = ["## A learner that avoids obstacles", ""]
    sel = select_report(out)
    if sel is not None:
        proc = sel["procedural_levels"]
        seeds = sorted({r["seed"] for r in sel["records"] if r["agent"] in SELECT})
        chosen = select(sel)
        lines += [f"**Selection** (tuning seeds {seeds[0]}..{seeds[-1]}, none of the "
                  f"evaluation seeds; `eval={sel['suite']['name']}`, "
                  f"{len(sel['episodes'])} episodes): the rule, fixed before the runs, picks "
                  f"among the candidates whose procedural collisions are at most "
                  f"{AVOID_RATIO:g} of the control's the one with the highest procedural "
                  "score. Mean over the seeds:", "",
                  "| candidate | overrides | procedural score | collisions / control's | "
                  "targets / 1000 | collisions / 1000 |", "|---|---|---:|---:|---:|---:|"]
        for name in SELECT:
            if name not in sel["agents"]:
                continue
            sc = per_seed_of(sel, name, proc)
            ratio = per_seed_of(sel, name, proc, "collision_ratio")
            tg = per_seed_of(sel, name, proc, "targets_per_1000")
            co = per_seed_of(sel, name, proc, "collisions_per_1000")
            mark = " (picked)" if name == chosen else ""
            lines.append(f"| {name}{mark} | `{' '.join(SELECT[name]) or '(default)'}` | "
                         f"{np.mean(list(sc.values())):+.3f} | "
                         f"{np.mean(list(ratio.values())):.2f} | "
                         f"{np.mean(list(tg.values())):.1f} | "
                         f"{np.mean(list(co.values())):.1f} |")
        for role in ROLES:
            tg = per_seed_of(sel, role, proc, "targets_per_1000")
            co = per_seed_of(sel, role, proc, "collisions_per_1000")
            lines.append(f"| {role} (reference) | | | | {np.mean(list(tg.values())):.1f} | "
                         f"{np.mean(list(co.values())):.1f} |")
        picked = ("it is `near_two_sided`, the `avoid` arm (`navigation=avoid`)"
                  if chosen == "near_two_sided" else
                  f"it is `{chosen}`, NOT the `avoid` arm's `near_two_sided`: the arm below "
                  "is not the rule's pick" if chosen else
                  "no candidate is under the collision bar")
        lines += ["", f"The rule's pick: {picked}.", "",
                  "Where the candidates spend their procedural iterations:", "",
                  *where_lines(sel, [n for n in SELECT if n in sel["agents"]]), ""]
    if avoid is None:
        return [*lines, "(the `avoid` arm has not run on the evaluation seeds)", ""]
    col, tgt = avoid["collisions"], avoid["targets"]
    ca, ta = adjusted[col["name"]], adjusted[tgt["name"]]
    c, t = avoid["collision_rate"], avoid["target_rate"]
    s_arm, s_def = avoid["score"]
    met_c = col["bound"] < AVOID_RATIO and ca.reject
    met_t = tgt["bound"] > -NONINFERIORITY and ta.reject
    lines += [f"**On the evaluation seeds** (the arms' {col['n']} seeds, procedural layouts "
              "of the suite above), the `avoid` arm against its bars:", "",
              "| bar | measured | one-sided 95% t bound | p | Holm p | met |",
              "|---|---:|---:|---:|---:|---|",
              f"| collisions at most {AVOID_RATIO:g} of the control's (per-seed mean "
              f"collision ratio) | {col['mean']:.3f} | upper {col['bound']:.3f} | "
              f"{col['p']:.2g} | {ca.p:.2g} | {'yes' if met_c else 'no'} |",
              f"| score non-inferior to the default's by {NONINFERIORITY:g} (avoid − "
              f"{DEFAULT}) | {tgt['mean']:+.3f} | lower {tgt['bound']:+.3f} | {tgt['p']:.2g} | "
              f"{ta.p:.2g} | {'yes' if met_t else 'no'} |", "",
              "| procedural, per 1000 | avoid | default (turing) | control | designed |",
              "|---|---:|---:|---:|---:|",
              f"| targets | {t['avoid']:.2f} | {t[DEFAULT]:.2f} | {t['control']:.2f} | "
              f"{t['designed']:.2f} |",
              f"| collisions | {c['avoid']:.2f} | {c[DEFAULT]:.2f} | {c['control']:.2f} | "
              f"{c['designed']:.2f} |",
              f"| normalised score | {s_arm:+.3f} | {s_def:+.3f} | 0 | 1 |", "",
              f"Of the gap from the default learner to the designed controller, the `avoid` "
              f"arm closes {avoid['gap_targets']:.0%} in the targets score and "
              f"{avoid['gap_collisions']:.0%} in collisions per 1000.", "",
              "Where the evaluation arms spend their procedural iterations (runs evaluated "
              "before the runner counted these have no row):", "",
              *where_lines(rep, [a for a in ARMS if a in rep["agents"]]), ""]
    return lines


def write_doc(doc: Path, out: Path, command_line: str, with_stability: bool = True,
              compare_out: Path | None = None) -> None:
    rep = load_report(out, template_sources(compare_out))
    arms = [a for a in ARMS if a in rep["agents"]]
    templates = [a for a in rep["agents"] if a.startswith("cnn=")]
    proc = rep["procedural_levels"]
    suite = rep["suite"]
    summaries = {a: Summary.read(out / a) for a in arms}
    n = len(summaries[arms[0]].runs) if arms else 0
    wall = sum(summaries[a].wall_time_s for a in arms)
    rows, adjusted, avoid = decomposition(rep)
    lines = ["# What each part is worth: perception, learning, the navigator's prior", "",
             f"Generated by `{command_line}` ({len(arms)} arms x {n} seeds in lockstep, "
             f"{wall / 60:.1f} min of run time); every number below comes from the runs in "
             f"`{out.name}/`. Every arm is the default learner (docs/learners.md) with one "
             "override, only the learner trained, then frozen on the "
             f"`eval={suite['name']}` suite ({len(rep['episodes'])} episodes of "
             f"{suite['iterations']} iterations: the arenas {', '.join(suite['arenas'])} and "
             f"{suite['layouts']} procedural layouts per level, {suite['starts']} start poses "
             "each; docs/evaluation.md) beside each seed's reflex-only control and "
             "hand-designed robot (the same robots for every arm: records that differ: "
             f"{rep['mismatches']}), all scored with the same per-layout gaps."
             + (f" Arms of the plan not run yet (`make ablations` resumes them): "
                f"{', '.join(f'`{a}`' for a in ARMS if a not in arms)}."
                if any(a not in arms for a in ARMS) else ""), ""]
    base = list(per_seed_of(rep, DEFAULT, proc).values())
    if len(base) >= 2:
        est = one_sample_t(base)
        lines += [f"**Primary endpoint** (declared before any table): the default learner's "
                  f"normalised targets score on the procedural layouts (levels "
                  f"{', '.join(proc)}; 0 = the reflexes alone, 1 = the hand-designed "
                  f"controller), with its t interval over {est['n']} seeds: "
                  f"**{est['mean']:+.3f} [{est['lo']:+.3f}, {est['hi']:+.3f}]**. Every other "
                  "test below is secondary, Holm-corrected within this document "
                  f"({len(adjusted)} tests).", ""]
    lines += ["## The decomposition", "",
              "Each row: a difference of the primary endpoint over the paired seeds (the "
              "prior: the scripted arm's own score, the control's being 0), with its 95% t "
              "interval, the paired t p and Holm's.", "",
              "| part | comparison | what | difference [95% t] | seeds | p | Holm p |",
              "|---|---|---|---:|---:|---:|---:|"]
    for r in rows:
        adj = adjusted[r["name"]]
        lines.append(f"| {r['part']} | {r['a']} − {r['b']} | {r['what']} | {r['diff']:+.3f} "
                     f"[{r['lo']:+.3f}, {r['hi']:+.3f}] | {r['n']} | {r['p']:.2g} | "
                     f"{adj.p:.2g}{' (rejected)' if adj.reject else ''} |")
    lines += ["", verdict(rep, rows, adjusted), ""]
    d = detectable_effect(n) if n else float("nan")
    lines += [f"With {n} paired seeds a paired t-test at the 5% level has 80% power for a "
              f"difference of {d:.2f} sd of the paired differences.", ""]

    lines += ["## Every arm on the suite", "",
              "| arm | overrides | seeds | procedural: score [95% t] | " + " | ".join(
                  f"{lv} [95% t]" for lv in rep["levels"]) + " | IQM, procedural [95% "
              "bootstrap] | collisions / control's, procedural | cells visited, procedural |",
              "|---|---|---:|---:|" + "---:|" * len(rep["levels"]) + "---:|---:|---:|"]
    for a in arms + templates:
        per = per_seed_of(rep, a, proc)
        overrides = ' '.join(ARMS[a]) or '(default)' if a in ARMS else f"{a} cnn.feature=tanh"
        cells = [f"`{overrides}`", str(len(per)), score_cell(list(per.values()))]
        cells += [score_cell(list(per_seed_of(rep, a, [lv]).values())) for lv in rep["levels"]]
        sc = layout_matrix(rep, a, "targets_score")
        if sc is not None:
            q, lo, hi = iqm_interval(sc)
            cells.append(f"{q:+.3f} [{lo:+.3f}, {hi:+.3f}]")
        else:
            cells.append("")
        ratio = per_seed_of(rep, a, proc, "collision_ratio")
        cells.append(f"{np.mean(list(ratio.values())):.2f}" if ratio else "")
        visited = [r["cells_visited"] for r in rep["records"]
                   if r["agent"] == a and r["level"] in proc]
        cells.append(f"{np.mean(visited):.0f}")
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    for role in ROLES:
        t = list(per_seed_of(rep, role, proc, "targets_per_1000").values())
        c = list(per_seed_of(rep, role, proc, "collisions_per_1000").values())
        lines.append(f"| {role} (reference) | | {len(t)} | targets {ms(t)}, collisions "
                     f"{ms(c)} per 1000 |" + " |" * (len(rep["levels"]) + 3))

    if templates:
        lines += ["", f"The rows `cnn=...` are the template arms of docs/comparison.md "
                  f"(`make compare`'s runs in `{compare_out.name}/`: hand-set, tuned, evolved "
                  "and random templates, the motor map reading `cnn.feature=tanh`), on the "
                  "same seeds and suite and scored with the same gaps: descriptive here, "
                  "outside this document's tests; their tests against the hand-set templates "
                  "are docs/comparison.md's."]
    lines += ["", *avoid_section(out, rep, avoid, adjusted)]

    if with_stability and arms:
        cs, orientation = readings(0)
        lines += ["", "## How stable each code is", "",
                  f"The fraction of {len(cs)} readings (a reflex-only robot on the training "
                  "arena from its start, seed 0) whose motor-map winner changes when the CSs "
                  "get 2% noise (additive Gaussian, sd 0.02 of the CS range, on each CS that "
                  "senses something; `neffer.perception.winner_change_fraction`), with each "
                  "seed's trained map (mean ± sd over seeds):", "",
                  "| arm | winner changes |", "|---|---:|"]
        for a in arms:
            f = list(winner_changes(out / a, cs, orientation).values())
            if f:
                lines.append(f"| {a} | {ms(f)} |")
    lines.append("")
    write_doc_keeping_discussion(doc, lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="seeds first-seed .. first-seed + seeds - 1 (1000..: no default "
                         "was chosen on them)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once")
    ap.add_argument("--suite", default="full", help="the eval suite of every run (conf/eval)")
    ap.add_argument("--arms", default="all", help=f"comma list of {list(ARMS)}, or 'all'")
    ap.add_argument("--tune-seeds", type=int, default=4,
                    help="seeds tune-first-seed .. of the candidate navigators (0: none run)")
    ap.add_argument("--tune-first-seed", type=int, default=0)
    ap.add_argument("--tune-suite", default="light", help="the candidates' eval suite")
    ap.add_argument("--candidates", default="all",
                    help=f"comma list of the candidate navigators {list(SELECT)}, or 'all'")
    ap.add_argument("--out", default="outputs/ablations")
    ap.add_argument("--doc", default="docs/ablations.md")
    ap.add_argument("--compare-out", default="outputs/compare",
                    help="experiments/compare.py's output folder: its template arms join the "
                         "table of every arm, where they ran on the same suite")
    ap.add_argument("--no-stability", action="store_true",
                    help="leave out the stability table (it loads every run's checkpoint)")
    ap.add_argument("--doc-only", action="store_true",
                    help="write the doc from the runs already in --out, without running")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = ap.parse_args(argv)
    arms = list(ARMS) if args.arms == "all" else [a.strip() for a in args.arms.split(",")]
    bad = [a for a in arms if a not in ARMS]
    if bad:
        ap.error(f"--arms: unknown {bad}, allowed {list(ARMS)} or 'all'")
    candidates = list(SELECT) if args.candidates == "all" else [
        c.strip() for c in args.candidates.split(",")]
    if [c for c in candidates if c not in SELECT]:
        ap.error(f"--candidates: unknown {[c for c in candidates if c not in SELECT]}, "
                 f"allowed {list(SELECT)} or 'all'")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    out = Path(args.out).resolve()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    tune = list(range(args.tune_first_seed, args.tune_first_seed + args.tune_seeds))
    if not args.doc_only:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            if tune:  # the candidates first: the avoid arm is the rule's pick among them
                list(pool.map(lambda n: select_one(n, tune, out, args.tune_suite,
                                                   args.overrides), candidates))
            list(pool.map(lambda a: run_one(a, seeds, out, args.suite, args.overrides), arms))
    command_line = "make ablations" if argv is None and len(sys.argv) == 1 else \
        "python experiments/ablations.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.doc_only and argv is None:  # the doc of make ablations's runs, written again
        command_line = "make ablations"
    if not done_arms(out):
        raise SystemExit(f"ablations: no finished arm in {out}")
    write_doc(Path(args.doc), out, command_line, not args.no_stability,
              Path(args.compare_out).resolve())


if __name__ == "__main__":
    main()
