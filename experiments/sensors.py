"""The paper's future work on sensors (§4): pruning by the learned RF weights, a stop
criterion for the RF learning, where the sensors go (``make sensors`` -> ``docs/sensors.md``).

    .venv/bin/python experiments/sensors.py [--seeds 10] [--first-seed 1000] [--jobs 2]
        [--studies prune,stop,place] [--suite light] [--out outputs/sensors]
        [--doc docs/sensors.md] [--doc-only] [extra overrides...]

1. **Pruning** (``prune``): the default navigator, frozen, with k = 1..5 CSs pruned after
   phase 1 (a) by the lowest ``|RF weight|`` (``protocol.prune_lowest``, the paper's
   proposal), (b) at random (``protocol.prune_random``, :data:`DRAWS` draws per seed) and
   (c) by the highest weight (``protocol.prune_highest``), against k = 0, on the suite. If
   (a) keeps the navigator's targets and collisions better than (b) and (c),
   the learned weights are a sensor-selection test, as the paper proposes.
2. **Stop criterion** (``stop``): first the defaults of ``protocol.phase1_stop=stable`` from
   a grid of windows and tolerances on phase 1 alone, on seeds ``--tune-first-seed`` .. (0..:
   not the seeds of the evaluation), against the weights after :data:`LONG_UPDATES` updates;
   then the whole protocol with ``phase1_stop=stable`` against the fixed count (the k = 0 run
   of the pruning study) on the evaluation seeds: iterations saved, the claims, the navigator.
3. **Placement** (``place``): the paper's layout against the front corners aimed ahead and
   against two extra front sensors (:data:`PLACEMENTS`, ``world/sensors``): the claims (is
   k_F the largest obstacle weight then?), which weight is the largest, the contacts felt,
   the navigator.

Every configuration is one ``python -m neffer`` run of all the seeds in lockstep, in
``<out>/<study>/<name>/`` (its log in ``run.log``); a finished run is skipped (an interrupted
study resumes). ``--jobs`` runs go at once. The pruning runs train only their learner and are
evaluated on the ``--suite`` suite (the control and designed robot join there, the same robots
in every run), with the primary endpoint (lowest minus random at k = :data:`PRIMARY_K`), Holm
and TOST; the stop and placement studies still read the protocol's per-arena evaluations and
say so. Each study writes its own section of the doc, between ``<!-- section:NAME -->`` marks;
a section whose runs are not in ``--out`` is kept as it was. Extra arguments are Hydra
overrides for every run (the tests use them for a tiny run). The hand-written discussion below
the ``<!-- discussion -->`` marker of an existing doc is kept.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _runs import finished, run_logged
from _stats import cell, ms, paired, write_doc_keeping_discussion
from _suite import Family, merge, per_seed_of, score_cell

from neffer.evaluation.statistics import paired_t, tost_paired, wilson
from neffer.protocol import CLAIMS, RF_KEYS, claims_hold
from neffer.protocol.summary import RunRecord, Summary
from neffer.sensing import CS_NAMES, TARGET_WEIGHTS

ARENAS = ("training", "heldout_easy", "heldout_hard")
MEASURES = ("targets_per_1000", "collisions_per_1000")
KS = (1, 2, 3)
"""CSs pruned: up to a third of the nine (the primary endpoint's k is the largest), the rows
that run with the headline's 20 seeds."""
RULES = ("lowest", "random", "highest")
DRAWS = 2
"""Random draws per seed and k (each draw prunes a different random set per seed)."""
LONG_UPDATES = 400
"""RF updates of the reference phase 1 that the stop criterion is judged against."""
WINDOWS = (5, 10, 20, 40)
TOLS = (0.02, 0.05, 0.1)
PLACEMENTS = {"corners_ahead": ("world/sensors=corners_ahead",),
              "front_pair": ("world/sensors=front_pair",),
              "front_fan": ("world/sensors=front_fan",)}
"""The placement study's layouts beside the paper's (``conf/world/sensors``): name -> world
overrides. ``front_pair`` and ``front_fan`` carry two extra front sensors (nine in all)."""
LEARNER_ONLY = ("protocol.control=false", "protocol.designed=false")
PRUNED = (*LEARNER_ONLY, "protocol.eval_iterations=0")
"""A pruned navigator's run: only its learner trains (the suite adds the control and the
designed robot, which read nothing a run learns), and only the suite evaluates it."""
SUITE_STUDIES = ("prune",)
"""The studies whose runs are evaluated on the suite (``--suite``); the others read the
protocol's per-arena evaluations (``eval=none``)."""
PRIMARY_K = 3
"""The primary endpoint's k: lowest minus random with a third of the nine CSs pruned."""
TOST_MARGIN = 0.10
"""Equivalence margin of "pruning k by the lowest weight keeps what the navigator had": ±0.10
of the normalised score."""
PHASE1_ONLY = ("protocol.phase2_iterations=0", "protocol.eval_iterations=0",
               "protocol.eval_arenas=[]", "protocol.phase1_max_iterations=40000",
               *LEARNER_ONLY)


# ---------------------------------------------------------------------------- the runs
def plan(studies: list[str], ks: tuple[int, ...] = KS, draws: int = DRAWS,
         windows: tuple[int, ...] = WINDOWS, tols: tuple[float, ...] = TOLS
         ) -> dict[str, tuple[str, ...]]:
    """Run name (``<study>/<name>``) -> its overrides (seeds are added per study)."""
    runs: dict[str, tuple[str, ...]] = {}
    if {"prune", "stop", "place"} & set(studies):
        # k = 0: also the stop study's fixed count and the placement study's paper layout
        runs["prune/k0"] = ("protocol.designed=false",)
    if "prune" in studies:  # rule by rule, draw by draw: a study cut short has whole rows
        for k in ks:
            runs[f"prune/lowest_k{k}"] = (f"protocol.prune_lowest={k}", *PRUNED)
        for k in ks:
            runs[f"prune/highest_k{k}"] = (f"protocol.prune_highest={k}", *PRUNED)
        for d in range(draws):
            for k in ks:
                runs[f"prune/random_k{k}_d{d}"] = (f"protocol.prune_random={k}",
                                                   f"protocol.prune_draw={d}", *PRUNED)
    if "stop" in studies:
        runs["stop_tune/long"] = (f"protocol.phase1_rf_updates={LONG_UPDATES}", *PHASE1_ONLY)
        runs["stop_tune/fixed"] = PHASE1_ONLY  # the paper's fixed count, judged the same way
        for w in windows:
            for tol in tols:
                runs[f"stop_tune/w{w}_tol{tol:g}"] = (
                    "protocol.phase1_stop=stable", f"protocol.phase1_stable_window={w}",
                    f"protocol.phase1_stable_tol={tol}", *PHASE1_ONLY)
        runs["stop/stable"] = ("protocol.phase1_stop=stable", "protocol.designed=false")
    if "place" in studies:
        for name, overrides in PLACEMENTS.items():
            runs[f"place/{name}"] = (*overrides, "protocol.designed=false")
    return runs


def on_suite(name: str) -> bool:
    return name.split("/", 1)[0] in SUITE_STUDIES


def run_one(name: str, overrides: tuple[str, ...], seeds: str, out: Path,
            extra: list[str], suite: str = "light") -> float:
    """One ``python -m neffer`` run into ``out/name``; its wall time (0 if it was done: its
    ``summary.json``, and on a suite its ``evaluation.json``, written last, are there)."""
    run_dir = out / name
    suite = suite if on_suite(name) else "none"
    if finished(run_dir, suite != "none"):
        return 0.0
    return run_logged(run_dir, [sys.executable, "-m", "neffer", seeds, f"eval={suite}",
                                *overrides, "figures=false", f"hydra.run.dir={run_dir}", *extra],
                      name)


def load(out: Path, name: str) -> list[RunRecord] | None:
    path = out / name / "summary.json"
    return Summary.read(path).runs if path.exists() else None


# ---------------------------------------------------------------------------- pruning
def _prune_names(out: Path) -> dict[tuple[str, int], list[str]]:
    """(rule, k) -> the pruning runs on the suite that are done (random: one per draw)."""
    found: dict[tuple[str, int], list[str]] = {}
    for k in KS:
        for rule in RULES:
            names = ([f"prune/random_k{k}_d{d}" for d in range(DRAWS)] if rule == "random"
                     else [f"prune/{rule}_k{k}"])
            done = [n for n in names if (out / n / "evaluation.json").exists()]
            if done:
                found[(rule, k)] = done
    return found


def prune_suite(out: Path) -> dict[str, Any] | None:
    """Every pruning run's learner and the k = 0 navigator on their suite, one evaluation with
    the references of all of them (``_suite.merge``); None before the k = 0 run is done."""
    if not (out / "prune/k0" / "evaluation.json").exists():
        return None
    names = ["prune/k0", *(n for ns in _prune_names(out).values() for n in ns)]
    sources = {}
    for name in names:
        seeds = [r.seed for r in load(out, name)]
        sources[name.split("/", 1)[1]] = [(s, out / name) for s in seeds]
    return merge(sources)


def _rule_scores(rep: dict, names: list[str], levels, key: str = "targets_score"
                 ) -> dict[int, float]:
    """Seed -> the mean over a rule's draws of its per-seed score."""
    per = [per_seed_of(rep, n.split("/", 1)[1], levels, key) for n in names]
    seeds = sorted(set.intersection(*(set(p) for p in per))) if per else []
    return {s: float(np.mean([p[s] for p in per])) for s in seeds}


def _pair(x: dict[int, float], y: dict[int, float]) -> tuple[list[float], list[float]]:
    seeds = sorted(set(x) & set(y))
    return [x[s] for s in seeds], [y[s] for s in seeds]


def prune_primary(rep: dict, found: dict) -> dict[str, Any] | None:
    """The primary endpoint: lowest minus random at k = :data:`PRIMARY_K`, the navigator's
    normalised targets score on the procedural layouts, paired over seeds."""
    if ("lowest", PRIMARY_K) not in found or ("random", PRIMARY_K) not in found:
        return None
    proc = rep["procedural_levels"]
    a, b = _pair(_rule_scores(rep, found[("lowest", PRIMARY_K)], proc),
                 _rule_scores(rep, found[("random", PRIMARY_K)], proc))
    if len(a) < 2:
        return None
    wins = sum(x > y for x, y in zip(a, b, strict=True))
    return {**paired_t(a, b), "wins": wins}


def prune_tables(out: Path) -> list[str]:
    rep = prune_suite(out)
    base = load(out, "prune/k0")
    if rep is None or base is None:
        return ["(the pruning study has not run on the suite)"]
    found = _prune_names(out)
    proc = rep["procedural_levels"]
    named = [lv for lv in rep["levels"] if lv not in proc]
    suite = rep["suite"]
    n = len(base)
    lines = [f"Every run frozen on the `eval={suite['name']}` suite ({len(rep['episodes'])} "
             f"episodes of {suite['iterations']} iterations: the arenas "
             f"{', '.join(suite['arenas'])} and {suite['layouts']} procedural layouts per "
             f"level, each from {suite['starts']} start poses; docs/evaluation.md), {n} seeds "
             f"({base[0].seed}..{base[-1].seed}), all scored with the same per-layout gaps "
             "(0 = the reflexes alone, 1 = the hand-designed controller; a seed's control and "
             f"designed robot are the same in every run: records that differ: "
             f"{rep['mismatches']}).", ""]
    pe = prune_primary(rep, found)
    if pe is not None:
        lo, hi = wilson(pe["wins"], pe["n"])
        lines += [f"**Primary endpoint** (declared before any table): pruning the k = "
                  f"{PRIMARY_K} CSs of lowest |RF weight| minus pruning {PRIMARY_K} at random "
                  f"(per seed the mean of its {len(found[('random', PRIMARY_K)])} draws), the "
                  f"navigator's mean normalised "
                  f"targets score on the procedural layouts, paired over {pe['n']} seeds: "
                  f"**{pe['diff']:+.3f} [{pe['lo']:+.3f}, {pe['hi']:+.3f}]** (95% t; paired t "
                  f"p = {pe['p']:.2g}, Wilcoxon p = {pe['wilcoxon_p']:.2g}); lowest above random "
                  f"in {pe['wins']}/{pe['n']} seeds [95% Wilson {lo:.2f}, {hi:.2f}]. Every other "
                  "test of this section is secondary, Holm-corrected together.", ""]
    lines += ["| pruned | rule | seeds | procedural layouts: score [95% t] | " + " | ".join(
        f"{lv} [95% t]" for lv in [*proc, *named]) + " | collisions / control's, procedural |",
        "|---:|---|---:|---:|" + "---:|" * (len(proc) + len(named)) + "---:|"]

    def row(label: str, names: list[str]) -> str:
        per = _rule_scores(rep, names, proc)
        cells = [str(len(per)), score_cell(list(per.values()))]
        cells += [score_cell(list(_rule_scores(rep, names, [lv]).values()))
                  for lv in [*proc, *named]]
        ratio = _rule_scores(rep, names, proc, "collision_ratio")
        cells.append(f"{np.mean(list(ratio.values())):.2f}" if ratio else "")
        return f"| {label} | " + " | ".join(cells) + " |"

    lines.append(row("0 | none", ["prune/k0"]))
    for k in KS:
        for rule in RULES:
            if (rule, k) in found:
                lines.append(row(f"{k} | {rule}", found[(rule, k)]))
    lines += ["", "Targets / collisions per 1000 on the procedural layouts (mean ± sd over "
              "seeds; the control's and the designed robot's for reference: "
              f"{ms(list(per_seed_of(rep, 'control', proc, 'targets_per_1000').values()))} / "
              f"{ms(list(per_seed_of(rep, 'control', proc, 'collisions_per_1000').values()))} and "
              f"{ms(list(per_seed_of(rep, 'designed', proc, 'targets_per_1000').values()))} / "
              f"{ms(list(per_seed_of(rep, 'designed', proc, 'collisions_per_1000').values()))}):",
              "", "| pruned | " + " | ".join(RULES) + " |", "|---:|" + "---:|" * len(RULES)]
    k0 = {m: ms(list(per_seed_of(rep, "k0", proc, m).values()))
          for m in ("targets_per_1000", "collisions_per_1000")}
    lines.append(f"| 0 | {k0['targets_per_1000']} / {k0['collisions_per_1000']} (all nine "
                 "CSs) | | |")
    for k in KS:
        cells = []
        for rule in RULES:
            names = found.get((rule, k), [])
            t = list(_rule_scores(rep, names, proc, "targets_per_1000").values()) if names else []
            c = list(_rule_scores(rep, names, proc, "collisions_per_1000").values()) \
                if names else []
            cells.append(f"{ms(t)} / {ms(c)}" if t else "")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")

    # secondary tests, Holm-corrected together
    family = Family()
    tests = []
    for k in KS:
        for rule, other in (("lowest", "random"), ("lowest", "highest")):
            if k == PRIMARY_K and other == "random":
                continue  # the primary endpoint
            if (rule, k) in found and (other, k) in found:
                a, b = _pair(_rule_scores(rep, found[(rule, k)], proc),
                             _rule_scores(rep, found[(other, k)], proc))
                if len(a) >= 2:
                    c = paired_t(a, b)
                    tests.append((f"k = {k}: lowest − {other}", c,
                                  family.add(f"k{k} lowest-{other}", c["p"])))
        for rule in RULES:
            if (rule, k) in found:
                a, b = _pair(_rule_scores(rep, found[(rule, k)], proc),
                             per_seed_of(rep, "k0", proc))
                if len(a) >= 2:
                    c = paired_t(a, b)
                    tests.append((f"k = {k}: {rule} − none", c,
                                  family.add(f"k{k} {rule}-none", c["p"])))
    equivalent = []
    for k in KS:
        if ("lowest", k) in found:
            a, b = _pair(_rule_scores(rep, found[("lowest", k)], proc),
                         per_seed_of(rep, "k0", proc))
            if len(a) >= 2:
                t = tost_paired(a, b, TOST_MARGIN)
                equivalent.append((k, t, family.add(f"TOST k{k} lowest vs none", t["p"])))
    adjusted = family.adjusted()
    lines += ["", f"Secondary tests on the procedural score, paired over seeds (random: per seed "
              f"the mean of its draws), Holm over the {len(adjusted)} tests of this section:", "",
              "| comparison | difference [95% t] | seeds | paired t p | Holm p |",
              "|---|---:|---:|---:|---:|"]
    for label, c, name in tests:
        adj = adjusted[name]
        lines.append(f"| {label} | {c['diff']:+.3f} [{c['lo']:+.3f}, {c['hi']:+.3f}] | "
                     f"{c['n']} | {c['p']:.2g} | {adj.p:.2g}{' (rejected)' if adj.reject else ''}"
                     " |")
    lines += ["", f"Does pruning by the lowest weight keep what the navigator had? TOST of the "
              f"procedural score against k = 0, margin ±{TOST_MARGIN:.2f}:", "",
              "| pruned (lowest) | difference [90% t] | TOST p | Holm p | equivalent after Holm |",
              "|---:|---:|---:|---:|---|"]
    for k, t, name in equivalent:
        adj = adjusted[name]
        lines.append(f"| {k} | {t['diff']:+.3f} [{t['lo']:+.3f}, {t['hi']:+.3f}] | "
                     f"{t['p']:.2g} | {adj.p:.2g} | {'yes' if adj.reject else 'no'} |")

    ks = [k for k in KS if load(out, f"prune/lowest_k{k}") is not None]
    lines += ["", "Which CSs the lowest weights pruned (seeds out of "
              f"{n}), and the learned weights after phase 1 (mean ± sd):", "",
              "| CS | weight after phase 1 | " + " | ".join(f"pruned at k = {k}" for k in ks)
              + " |", "|---|---:|" + "---:|" * len(ks)]
    for cs, key in zip(CS_NAMES, RF_KEYS, strict=True):
        line = f"| {cs} | {ms([r.phase1_rf_weights[key] for r in base])} |"
        for k in ks:
            runs = load(out, f"prune/lowest_k{k}")
            line += f" {sum(cs in r.pruned for r in runs)} |"
        lines.append(line)
    return lines


def _save(fig, path: Path, title: str) -> None:
    import matplotlib.pyplot as plt

    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def prune_figure(out: Path, path: Path) -> bool:
    rep = prune_suite(out)
    if rep is None:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    found = _prune_names(out)
    proc = rep["procedural_levels"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, title in ((axes[0], "targets_score", "normalised targets score"),
                           (axes[1], "collision_ratio", "collisions / control's")):
        for rule, style in zip(RULES, ("o-", "s--", "^:"), strict=True):
            xs, ys, es = [], [], []
            for k in (0, *KS):
                names = ["prune/k0"] if k == 0 else found.get((rule, k))
                if names:
                    v = np.array(list(_rule_scores(rep, names, proc, key).values()))
                    xs.append(k)
                    ys.append(v.mean())
                    es.append(v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0)
            ax.errorbar(xs, ys, yerr=es, fmt=style, capsize=3, label=rule)
        ax.axhline(0.0 if key == "targets_score" else 1.0, color="grey", lw=1,
                   label="reflex-only control")
        ax.set(title=f"procedural layouts: {title}", xlabel="CSs pruned after phase 1")
    axes[0].legend(fontsize=8)
    _save(fig, path, "The navigator with k CSs pruned by the lowest weight, at random, by "
                     "the highest (mean ± s.e. over seeds)")
    return True


# ---------------------------------------------------------------------------- stop
def _frozen(runs: list[RunRecord], arena: str, m: str) -> np.ndarray:
    """The protocol's per-arena evaluation of each seed (the runs with ``eval=none``)."""
    return np.array([getattr(r.segment(f"eval_{arena}"), m) for r in runs], float)


def _signs(w: dict[str, float], tol: float) -> tuple[int, ...]:
    top = max(abs(v) for v in w.values())
    return tuple(0 if abs(w[k]) <= tol * top else int(np.sign(w[k])) for k in RF_KEYS)


def _ranks(w: dict[str, float]) -> list[str]:
    return sorted(RF_KEYS, key=lambda k: -w[k])


def stop_tune_table(out: Path) -> list[str]:
    long = load(out, "stop_tune/long")
    if long is None:
        return ["(the stop study has not run)"]
    ref = {r.seed: r.phase1_rf_weights for r in long}
    n = len(long)
    lines = [f"Phase 1 alone, seeds {min(ref)}..{max(ref)}. The reference is each seed's weights "
             f"after {LONG_UPDATES} RF updates (median iteration "
             f"{int(np.median([r.phase_switch_iteration for r in long]))}). Per window W "
             "(updates) and tolerance: the median iteration and RF update at which phase 1 "
             "ended, the seeds whose signs at the stop (at the tolerance 0.05) are the "
             "reference's, the seeds whose order of the four largest weights is the "
             "reference's, and the seeds where each claim of Fig. 4 agrees with the "
             "reference's verdict (all five agreeing).", "",
             "| W | tol | stop iteration | RF updates | signs as the reference | top-4 order as "
             "the reference | claims as the reference | reached (not capped) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    ref_claims = {s: claims_hold(w) for s, w in ref.items()}
    rows = [("fixed count", "", load(out, "stop_tune/fixed"))]
    grid = [p.name for p in (out / "stop_tune").glob("w*_tol*")]
    for name in sorted(grid, key=lambda g: (int(g[1:g.index("_")]),
                                            float(g[g.index("tol") + 3:]))):
        w, tol = name[1:name.index("_")], name[name.index("tol") + 3:]
        rows.append((w, tol, load(out, f"stop_tune/{name}")))
    rows = [row for row in rows if row[2] is not None]
    scores = []
    for w, tol, runs in rows:
        signs = sum(_signs(r.phase1_rf_weights, 0.05) == _signs(ref[r.seed], 0.05)
                    for r in runs)
        top = sum(_ranks(r.phase1_rf_weights)[:4] == _ranks(ref[r.seed])[:4]
                  for r in runs)
        claims = sum(claims_hold(r.phase1_rf_weights) == ref_claims[r.seed]
                     for r in runs)
        reached = sum(r.phase1_reached_rf_updates for r in runs)
        stop = int(np.median([r.phase_switch_iteration for r in runs]))
        scores.append((w, tol, stop, signs, claims))
        lines.append(f"| {w} | {tol} | {stop} | "
                     f"{int(np.median([r.phase1_rf_update_count for r in runs]))} | "
                     f"{signs}/{n} | {top}/{n} | {claims}/{n} | {reached}/{n} |")
    if scores and scores[0][0] == "fixed count":
        _, _, _, f_signs, f_claims = scores[0]
        ok = sorted((stop, w, tol) for w, tol, stop, signs, claims in scores[1:]
                    if signs >= f_signs and claims >= f_claims)
        lines += ["", "The rule for the defaults: the grid point with the fewest phase-1 "
                  "iterations whose stop agrees with the reference at least as often as the "
                  f"fixed count's, on the signs ({f_signs}/{n}) and on the claims "
                  f"({f_claims}/{n}): "
                  + (f"W = {ok[0][1]}, tol = {ok[0][2]} (median {ok[0][0]} iterations)."
                     if ok else "none of the grid.")]
    return lines


def stop_eval_tables(out: Path) -> list[str]:
    fixed, stable = load(out, "prune/k0"), load(out, "stop/stable")
    if fixed is None or stable is None:
        return ["(the stop criterion's evaluation has not run)"]
    n = len(fixed)
    it_f = [r.phase_switch_iteration for r in fixed]
    it_s = [r.phase_switch_iteration for r in stable]
    up_f = [r.phase1_rf_update_count for r in fixed]
    up_s = [r.phase1_rf_update_count for r in stable]
    c = paired(it_s, it_f)
    lines = [f"The whole protocol on the evaluation seeds ({n}), phase 1 ended by the fixed "
             "count (the paper's, the default) or by `phase1_stop=stable` with its defaults:",
             "", "| | fixed count | stable | stable − fixed [95% CI] | t p |",
             "|---|---:|---:|---:|---:|",
             f"| phase-1 iterations | {ms(it_f)} | {ms(it_s)} | {c['diff']:+.3g} "
             f"[{c['lo']:+.3g}, {c['hi']:+.3g}] | {c['t_p']:.2g} |",
             f"| phase-1 RF updates | {ms(up_f)} | {ms(up_s)} | | |"]
    for when, claims in (("end of phase 1", _claims1), ("end of phase 2", _claims2)):
        for key, text in CLAIMS.items():
            lines.append(f"| claim: {cell(text)} ({when}) | "
                         f"{sum(claims(r)[key] for r in fixed)}/{n} | "
                         f"{sum(claims(r)[key] for r in stable)}/{n} | | |")
    for a in ARENAS:
        for m in MEASURES:
            x, y = _frozen(stable, a, m), _frozen(fixed, a, m)
            c = paired(x, y)
            lines.append(f"| {a}: {m.split('_per')[0]} / 1000 | {ms(y)} | {ms(x)} | "
                         f"{c['diff']:+.3g} [{c['lo']:+.3g}, {c['hi']:+.3g}] | "
                         f"{c['t_p']:.2g} |")
    return lines


def stop_figure(out: Path, path: Path) -> bool:
    """The weights of the long phase 1 (:data:`LONG_UPDATES` updates) against the iteration:
    the median over seeds of each, and each seed's rank of k_F among the obstacle weights,
    with the median switch of the fixed count and of the stable stop's defaults."""
    metrics = out / "stop_tune" / "long" / "metrics.csv"
    if not metrics.exists():
        return False
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with metrics.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["robot"] == "learner"]
    seeds = sorted({int(r["seed"]) for r in rows})
    keys = [c[2:] for c in rows[0] if c.startswith("m_")]
    by_seed = {s: [r for r in rows if int(r["seed"]) == s] for s in seeds}
    n = min(len(v) for v in by_seed.values())
    it = np.array([int(r["iteration"]) for r in by_seed[seeds[0]][:n]])
    w = np.array([[[float(r[f"m_{k}"]) for k in keys] for r in by_seed[s][:n]] for s in seeds])
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for j, k in enumerate(keys):
        ax.plot(it, np.median(w[:, :, j], axis=0), label=k, lw=1.2)
    obstacle = [j for j, k in enumerate(keys) if k not in TARGET_WEIGHTS]
    f = keys.index("F")
    rank = 1 + (w[:, :, obstacle] > w[:, :, [f]]).sum(axis=2)
    for i in range(len(seeds)):  # one line per seed, offset a little to tell them apart
        bx.plot(it, rank[i] + 0.04 * (i - len(seeds) / 2), lw=0.8, alpha=0.7)
    for name, style, what in (("stop_tune/fixed", "--", "fixed count (100 updates)"),
                              ("stop_tune/w20_tol0.05", ":", "stable, W = 20, tol = 0.05")):
        runs = load(out, name)
        if runs:
            t = np.median([r.phase_switch_iteration for r in runs])
            ax.axvline(t, color="k", ls=style, lw=1)
            bx.axvline(t, color="k", ls=style, lw=1, label=f"phase 1 ends (median): {what}")
    bx.legend(fontsize=7, loc="lower right")
    ax.set_ylabel("RF weight (median over seeds)")
    ax.legend(fontsize=7, ncol=3)
    bx.set_ylabel("rank of k_F among the obstacle weights")
    bx.set_xlabel("phase-1 iteration")
    bx.invert_yaxis()
    _save(fig, path, f"Phase 1 for {LONG_UPDATES} RF updates (seeds {seeds[0]}..{seeds[-1]}):"
                     " the weights keep growing and k_F's rank keeps changing")
    return True


def _claims1(r: RunRecord) -> dict[str, bool]:
    return claims_hold(r.phase1_rf_weights)


def _claims2(r: RunRecord) -> dict[str, bool]:
    return r.claims


# ---------------------------------------------------------------------------- placement
def _obstacle(w: dict[str, float]) -> dict[str, float]:
    return {k: v for k, v in w.items() if k not in TARGET_WEIGHTS}


def _k_ratio(w: dict[str, float]) -> float:
    others = [v for k, v in _obstacle(w).items() if k != "F"]
    return w["F"] / max(others) if max(others) > 0 else float("nan")


def _largest(runs: list[RunRecord]) -> str:
    """Which obstacle weight is the largest at the end of phase 2, over the seeds."""
    top = [max(_obstacle(r.rf_weights).items(), key=lambda kv: kv[1])[0] for r in runs]
    counts = sorted({k: top.count(k) for k in top}.items(), key=lambda kv: -kv[1])
    return ", ".join(f"{k} {c}" for k, c in counts)


def place_tables(out: Path) -> list[str]:
    base = load(out, "prune/k0")
    layouts = {name: load(out, f"place/{name}") for name in PLACEMENTS}
    layouts = {k: v for k, v in layouts.items() if v is not None}
    if base is None or not layouts:
        return ["(the placement study has not run)"]
    n = len(base)
    rows = {"paper (corners at ±45)": base, **layouts}
    lines = [f"{n} seeds, the whole protocol; the claims at the end of phase 2 (seeds where "
             "each holds; with extra sensors \"k_F the largest\" and \"all k_i > 0\" are over "
             "all obstacle weights), the largest obstacle weight (seeds), the median k_F / "
             "max(other k_i), the median weight of each front sensor, and the contacts each "
             "front sensor felt in phase 1 (all seeds):",
             "", "| layout | " + " | ".join(cell(t) for t in CLAIMS.values())
             + " | largest k | k_F / max other k | median front k | phase-1 contacts |",
             "|---|" + "---:|" * (len(CLAIMS) + 1) + "---|---|---|"]
    for name, runs in rows.items():
        claims = " | ".join(f"{sum(r.claims[c] for r in runs)}/{n}" for c in CLAIMS)
        ratio = np.median([_k_ratio(r.rf_weights) for r in runs])
        sensors = [s for s in runs[0].segment("phase_1").contacts_per_sensor
                   if s not in ("L", "R", "BL", "BR")]
        felt = ", ".join(f"{s} {sum(r.segment('phase_1').contacts_per_sensor[s] for r in runs)}"
                         for s in sensors)
        front = ", ".join(f"{s} {np.median([r.rf_weights[s] for r in runs]):.0f}"
                          for s in sensors)
        lines.append(f"| {name} | {claims} | {_largest(runs)} | {ratio:.2f} | {front} | "
                     f"{felt} |")
    lines += ["", "The frozen navigator per 1000 iterations:", "",
              "| layout | " + " | ".join(f"{a}: {m.split('_per')[0]}" for a in ARENAS
                                         for m in MEASURES) + " |",
              "|---|" + "---:|" * (2 * len(ARENAS))]
    for name, runs in rows.items():
        nav = " | ".join(ms(_frozen(runs, a, m)) for a in ARENAS for m in MEASURES)
        lines.append(f"| {name} | {nav} |")
    lines += ["", "Paired against the paper's layout (layout − paper [95% CI], t p):", "",
              "| layout | " + " | ".join(f"{a}: {m.split('_per')[0]}" for a in ARENAS
                                         for m in MEASURES) + " |",
              "|---|" + "---:|" * (2 * len(ARENAS))]
    for name, runs in layouts.items():
        cells = []
        for a in ARENAS:
            for m in MEASURES:
                c = paired(_frozen(runs, a, m), _frozen(base, a, m))
                cells.append(f"{c['diff']:+.3g} [{c['lo']:+.3g}, {c['hi']:+.3g}], "
                             f"{c['t_p']:.2g}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def place_figure(out: Path, path: Path) -> bool:
    """Per layout, the median weight of each obstacle sensor at the end of phase 2 and the
    contacts each felt in phase 1 (all seeds)."""
    rows = {"paper": load(out, "prune/k0"),
            **{name: load(out, f"place/{name}") for name in PLACEMENTS}}
    rows = {k: v for k, v in rows.items() if v is not None}
    if "paper" not in rows or len(rows) < 2:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names: list[str] = []
    for runs in rows.values():
        names += [k for k in _obstacle(runs[0].rf_weights) if k not in names]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(rows)
    x = np.arange(len(names))
    for i, (layout, runs) in enumerate(rows.items()):
        med = [np.median([r.rf_weights[k] for r in runs]) if k in runs[0].rf_weights
               else np.nan for k in names]
        felt = [sum(r.segment("phase_1").contacts_per_sensor.get(k, 0) for r in runs)
                if k in runs[0].rf_weights else np.nan for k in names]
        ax.bar(x + i * width, med, width, label=layout)
        bx.bar(x + i * width, felt, width, label=layout)
    for a, title in ((ax, "median RF weight at the end of phase 2"),
                     (bx, "contacts felt in phase 1 (all seeds)")):
        a.set_xticks(x + 0.4 - width / 2, names)
        a.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    _save(fig, path, "Where the sensors go: the front sensors weigh alike, whatever they touch")
    return True


# ---------------------------------------------------------------------------- the doc
PER_ARENA = ("**Instrument.** This section reads the protocol's one episode per arena from its "
             "file's start (`protocol.eval_arenas`; its runs are not on the evaluation suite of "
             "docs/evaluation.md), so its intervals are as thin as that instrument, and its "
             "p-values are not corrected for multiple tests: read each as one test alone, and "
             "none as a verdict of the document.")
"""What a section still on the protocol's per-arena evaluation says first."""
SECTIONS = ("prune", "stop", "place")


def _section_marks(name: str) -> tuple[str, str]:
    return f"<!-- section:{name} -->", f"<!-- /section:{name} -->"


def old_sections(doc: Path) -> dict[str, str]:
    """The sections of an existing doc, between their marks."""
    text = doc.read_text() if doc.exists() else ""
    found = {}
    for name in SECTIONS:
        begin, end = _section_marks(name)
        if begin in text and end in text.split(begin, 1)[1]:
            found[name] = text.split(begin, 1)[1].split(end, 1)[0].strip("\n")
    return found


def _study_runs(out: Path, study: str) -> list[str]:
    """The finished runs of a study (``prune``: those on the suite)."""
    prefixes = {"prune": ("prune/",), "stop": ("stop_tune/", "stop/"), "place": ("place/",)}
    done = []
    for path in sorted(out.glob("*/*/summary.json")):
        name = f"{path.parent.parent.name}/{path.parent.name}"
        if name.startswith(prefixes[study]) and (
                not on_suite(name) or (path.parent / "evaluation.json").exists()):
            done.append(name)
    return done


def _prune_section(out: Path, fig: Path) -> list[str]:
    lines = ["## Pruning: do the learned weights pick the sensors that matter?", "",
             "`protocol.prune_lowest=k` prunes, after phase 1, the k CSs with the smallest "
             "|RF weight|: for phase 2 and the evaluation their sensors read none, their CNN "
             "cells stay 0 and their weights stay 0 (`sensing.pruned` does the same from the "
             "start). `prune_random` and `prune_highest` are the references.",
             "", *prune_tables(out), ""]
    if prune_figure(out, fig):
        lines += [f"![pruning](figures/{fig.name})", ""]
    return lines


def _stop_section(out: Path, fig: Path) -> list[str]:
    lines = ["## A stop criterion for the RF learning", "", PER_ARENA, "",
             "`protocol.phase1_stop=stable` ends phase 1 once the signs and the rank order "
             "of the RF weights (weights below `phase1_stable_tol` x the largest count as "
             "0) have not changed for `phase1_stable_window` RF updates in a row.", "",
             "### Choosing the window and the tolerance", "", *stop_tune_table(out), "",
             "### Against the fixed count", "", *stop_eval_tables(out), ""]
    if stop_figure(out, fig):
        lines += [f"![the weights of a long phase 1](figures/{fig.name})", ""]
    return lines


def _place_section(out: Path, fig: Path) -> list[str]:
    lines = ["## Where the sensors go", "", PER_ARENA, "",
             "`world.sensors` sets each obstacle sensor's place, aim and afferent cell, and "
             "adds sensors of its own (docs/world.md); `world/sensors=<layout>` picks one of "
             "`conf/world/sensors`. The reproduction found k_F never the largest obstacle "
             "weight (docs/reproduction.md): the front corners, aimed at ±45 degrees, meet "
             "walls first. Aimed ahead (`corners_ahead`), do they leave the front to F? And "
             "with two extra front sensors halfway between F and the corners (`front_pair` "
             "aimed ahead, `front_fan` at ±22.5 degrees; nine obstacle sensors, 16 contact "
             "sectors, each extra one escaping as the corner beside it), does the front's "
             "weight grow, and what does the navigator gain?", "",
             *place_tables(out), ""]
    if place_figure(out, fig):
        lines += [f"![weights and contacts per layout](figures/{fig.name})", ""]
    return lines


def write_doc(doc: Path, out: Path, command: str) -> None:
    """Write ``doc``: each section from its study's runs in ``out``; a section whose runs are
    not there is kept from the doc as it was (and the discussion below the marker)."""
    figs = doc.parent / "figures"
    build = {"prune": lambda: _prune_section(out, figs / "sensors_pruning.png"),
             "stop": lambda: _stop_section(out, figs / "sensors_stop.png"),
             "place": lambda: _place_section(out, figs / "sensors_placement.png")}
    kept = old_sections(doc)
    body, made, left = [], [], []
    for name in SECTIONS:
        runs = _study_runs(out, name)
        # the pruning section needs its k = 0 run; the others their runs
        ready = "prune/k0" in runs if name == "prune" else bool(runs)
        if ready:
            wall = sum(Summary.read(out / n).wall_time_s for n in runs)
            made.append(f"{name}: {len(runs)} runs, {wall / 60:.1f} min of run time")
            section = build[name]()
        elif name in kept:
            left.append(name)
            section = [kept[name], ""]
        else:
            section = [f"(the {name} study has not run)", ""]
        begin, end = _section_marks(name)
        body += [begin, *section, end, ""]
    generated = "; ".join(made) if made else "no runs"
    kept_note = (f" The sections {', '.join(left)} are kept from the doc's previous generation: "
                 "their runs are not in this `outputs/sensors/`." if left else "")
    lines = ["# Sensors: which ones matter, when the RF has learned, where they go", "",
             f"Generated by `{command}` from the runs in `outputs/sensors/` ({generated}; "
             "several runs at once on this machine's two cores)." + kept_note
             + " The paper's §4 proposes \"a pruning of the low-weighted high level sensors\", "
             "\"a more precise stop criterium for the RF learning algorithm\", and more "
             "sensors and their places; this page measures these on the default navigator "
             "(`docs/learners.md`).", "", *body]
    write_doc_keeping_discussion(doc, lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="evaluation seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--tune-first-seed", type=int, default=0,
                    help="the stop criterion's defaults are chosen on these seeds")
    ap.add_argument("--studies", default="prune,stop,place")
    ap.add_argument("--ks", default=",".join(map(str, KS)), help="CSs pruned, comma list")
    ap.add_argument("--draws", type=int, default=DRAWS, help="random draws per k")
    ap.add_argument("--windows", default=",".join(map(str, WINDOWS)),
                    help="stop criterion windows of the grid, comma list")
    ap.add_argument("--tols", default=",".join(f"{t:g}" for t in TOLS),
                    help="stop criterion tolerances of the grid, comma list")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--suite", default="light",
                    help="the eval suite (conf/eval) of the pruning runs")
    ap.add_argument("--out", default="outputs/sensors")
    ap.add_argument("--doc", default="docs/sensors.md")
    ap.add_argument("--runs", default="*",
                    help="run only the planned runs whose names match one of these globs "
                         "(comma list, e.g. 'prune/lowest_*,stop_tune/*'); the doc reads all")
    ap.add_argument("--doc-only", action="store_true",
                    help="write the doc from the runs already in --out, without running")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()

    def seed_list(first: int) -> str:
        return "seed=[" + ",".join(str(s) for s in range(first, first + args.seeds)) + "]"

    runs = plan(args.studies.split(","), tuple(int(k) for k in args.ks.split(",")),
                args.draws, tuple(int(w) for w in args.windows.split(",")),
                tuple(float(t) for t in args.tols.split(",")))
    if not args.doc_only:
        globs = args.runs.split(",")
        jobs = [(name, ov, seed_list(args.tune_first_seed if name.startswith("stop_tune/")
                                     else args.first_seed)) for name, ov in runs.items()
                if any(fnmatch.fnmatch(name, g) for g in globs)]
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            list(pool.map(lambda j: run_one(*j, out, args.overrides, args.suite), jobs))
    command = "make sensors" if argv is None and len(sys.argv) == 1 else \
        "python experiments/sensors.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.doc_only:
        command = "make sensors"
    write_doc(Path(args.doc), out, command)


if __name__ == "__main__":
    main()
