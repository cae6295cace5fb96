"""The docs' sections on a suite evaluation (``evaluation.json`` of ``python -m neffer`` or
``python -m neffer.evaluate``), with the statistics as the field reports them: the primary
endpoint declared first, secondary tests Holm-corrected within the document, equivalence only
by TOST with its margin, counts of seeds with Wilson intervals, IQM and probability of
improvement from rliable (:mod:`neffer.evaluation.statistics`)."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _stats import ms

from neffer.evaluation import statistics
from neffer.evaluation.scores import normalise, per_seed
from neffer.evaluation.statistics import (
    holm,
    iqm_interval,
    one_sample_t,
    paired_t,
    probability_of_improvement,
    tost_paired,
    wilson,
)

EQUIVALENCE_MARGIN = 0.10
"""TOST margin of "collides no more than the control": +-10% of the control's mean collision
rate on the level."""


def load(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


class Family:
    """The secondary tests of one document: their p-values, Holm-corrected together."""

    def __init__(self) -> None:
        self.p: dict[str, float] = {}

    def add(self, name: str, p: float) -> str:
        self.p[name] = p
        return name

    def adjusted(self) -> dict[str, Any]:
        return holm(self.p) if self.p else {}


def seed_means(rep: Mapping[str, Any], agent: str, levels: Sequence[str], key: str
               ) -> dict[int, float]:
    """Seed -> mean of ``key`` over the records of ``agent`` on ``levels``."""
    groups: dict[int, list[float]] = defaultdict(list)
    for r in rep["records"]:
        if r["agent"] == agent and r["level"] in levels:
            groups[r["seed"]].append(float(r[key]))
    return {s: float(np.mean(v)) for s, v in sorted(groups.items())}


def primary(rep: Mapping[str, Any]) -> dict[str, Any]:
    """The primary endpoint: the t interval over seeds of the learner's mean normalised
    targets score on the procedural levels."""
    levels = rep["procedural_levels"]
    seeds = per_seed(rep["scores"], "learner", levels)
    est = one_sample_t(list(seeds.values()))
    return {**est, "levels": levels, "per_seed": seeds}


def primary_lines(rep: Mapping[str, Any], what: str = "the learner") -> list[str]:
    pe = primary(rep)
    return [f"**Primary endpoint** (declared before any table): the mean over the seeds of "
            f"{what}'s normalised targets score on the procedural held-out layouts (levels "
            f"{', '.join(pe['levels'])}; 0 = the reflexes alone, 1 = the hand-designed "
            f"controller), with its paired t interval over the {pe['n']} seeds: "
            f"**{pe['mean']:+.3f} [{pe['lo']:+.3f}, {pe['hi']:+.3f}]** (t-test against 0: "
            f"p = {pe['p']:.2g}). Every other test below is secondary, Holm-corrected within "
            f"this document."]


def level_table(rep: Mapping[str, Any]) -> list[str]:
    """Per level and agent: targets, collisions, cells visited per 1000 (mean ± sd over
    seeds of their per-seed means), the learner's normalised score."""
    agents = rep["agents"]
    lines = ["| level | episodes per seed | " + " | ".join(
        f"{a}: targets / collisions / cells" for a in agents)
        + " | learner's normalised score [95% t] | learner's collisions / control's |",
        "|---|---:|" + "---:|" * (len(agents) + 2)]
    for level in rep["levels"]:
        n_ep = sum(e["level"] == level for e in rep["episodes"])
        cells = []
        for a in agents:
            t = seed_means(rep, a, [level], "targets_per_1000").values()
            c = seed_means(rep, a, [level], "collisions_per_1000").values()
            v = seed_means(rep, a, [level], "cells_visited").values()
            cells.append(f"{ms(list(t))} / {ms(list(c))} / {np.mean(list(v)):.0f}")
        sc = per_seed(rep["scores"], "learner", [level])
        if len(sc) >= 2:
            est = one_sample_t(list(sc.values()))
            score = f"{est['mean']:+.2f} [{est['lo']:+.2f}, {est['hi']:+.2f}]"
        else:
            score = "no score (designed ≈ control here)"
        ratio = per_seed(rep["scores"], "learner", [level], "collision_ratio")
        cells += [score, f"{np.mean(list(ratio.values())):.2f}" if ratio else ""]
        lines.append(f"| {level} | {n_ep} | " + " | ".join(cells) + " |")
    return lines


def secondary_tests(rep: Mapping[str, Any], family: Family, tag: str = "") -> list[dict]:
    """Learner against control per level: targets and collisions per 1000 (paired t over
    seeds), added to ``family``; returns the rows."""
    rows = []
    for level in rep["levels"]:
        for m, better in (("targets_per_1000", "more"), ("collisions_per_1000", "fewer")):
            a = seed_means(rep, "learner", [level], m)
            b = seed_means(rep, "control", [level], m)
            seeds = sorted(set(a) & set(b))
            if len(seeds) < 2:
                continue
            c = paired_t([a[s] for s in seeds], [b[s] for s in seeds])
            wins = sum((a[s] > b[s]) if better == "more" else (a[s] < b[s]) for s in seeds)
            name = family.add(f"{tag}{level}: {m}", c["p"])
            rows.append({"name": name, "level": level, "measure": m, **c, "wins": wins,
                         "n": len(seeds)})
    return rows


def secondary_table(rows: Sequence[Mapping[str, Any]], adjusted: Mapping[str, Any]
                    ) -> list[str]:
    lines = ["| level | measure (per 1000) | learner − control [95% t] | paired t p | Holm p | "
             "seeds learner better [95% Wilson] |", "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        lo, hi = wilson(r["wins"], r["n"])
        adj = adjusted[r["name"]]
        lines.append(f"| {r['level']} | {r['measure'].split('_per')[0]} | {r['diff']:+.2f} "
                     f"[{r['lo']:+.2f}, {r['hi']:+.2f}] | {r['p']:.2g} | {adj.p:.2g}"
                     f"{' (rejected)' if adj.reject else ''} | {r['wins']}/{r['n']} "
                     f"[{lo:.2f}, {hi:.2f}] |")
    return lines


def equivalence_tests(rep: Mapping[str, Any], family: Family) -> list[tuple]:
    """TOST per level: the learner's collisions per 1000 within ±10% of its control's (the
    margin: :data:`EQUIVALENCE_MARGIN` of the control's mean on the level), added to
    ``family``; returns the rows for :func:`equivalence_table`."""
    rows = []
    for level in rep["levels"]:
        a = seed_means(rep, "learner", [level], "collisions_per_1000")
        b = seed_means(rep, "control", [level], "collisions_per_1000")
        seeds = sorted(set(a) & set(b))
        base = float(np.mean([b[s] for s in seeds])) if seeds else 0.0
        if len(seeds) < 2 or base <= 0:
            continue
        margin = EQUIVALENCE_MARGIN * base
        t = tost_paired([a[s] for s in seeds], [b[s] for s in seeds], margin)
        rows.append((level, t, margin, family.add(f"TOST {level}: collisions", t["p"])))
    return rows


def equivalence_table(rows, adjusted) -> list[str]:
    lines = ["| level | learner − control collisions [90% t] | margin (±10% of the control's "
             "mean) | TOST p | Holm p | equivalent after Holm |",
             "|---|---:|---:|---:|---:|---|"]
    for level, t, margin, name in rows:
        adj = adjusted[name]
        lines.append(f"| {level} | {t['diff']:+.2f} [{t['lo']:+.2f}, {t['hi']:+.2f}] | "
                     f"±{margin:.2f} | {t['p']:.2g} | {adj.p:.2g} | "
                     f"{'yes' if adj.reject else 'no'} |")
    return lines


def rliable_lines(rep: Mapping[str, Any], reps: int | None = None) -> list[str]:
    """IQM of the normalised targets score per agent over seeds x procedural layouts (tasks =
    layouts) with its stratified-bootstrap interval, and the probability that the learner
    finds more targets than its control on a layout (rliable); ``reps`` replicates (None:
    ``neffer.evaluation.statistics.BOOTSTRAP_REPS``), a twentieth of them (at least 50) for
    the probability."""
    reps = statistics.BOOTSTRAP_REPS if reps is None else reps
    levels = rep["procedural_levels"]
    layouts = sorted({s["layout"] for s in rep["scores"] if s["level"] in levels})
    seeds = sorted({s["seed"] for s in rep["scores"]})

    def matrix(agent: str, key: str) -> np.ndarray | None:
        d = {(s["seed"], s["layout"]): s[key] for s in rep["scores"] if s["agent"] == agent}
        cols = [lay for lay in layouts if all(d.get((sd, lay)) is not None for sd in seeds)]
        if not cols:
            return None
        return np.array([[d[(sd, lay)] for lay in cols] for sd in seeds], dtype=float)

    lines = ["| agent | IQM of the normalised targets score [95% stratified bootstrap] | "
             "P(agent finds more targets than the control on a layout) [95%] |",
             "|---|---:|---:|"]
    control = matrix("control", "targets_per_1000")
    for agent in rep["agents"]:
        sc = matrix(agent, "targets_score")
        if sc is None:
            continue
        q, lo, hi = iqm_interval(sc, reps=reps)
        poi = ""
        if agent != "control" and control is not None:
            mine = matrix(agent, "targets_per_1000")
            p, plo, phi = probability_of_improvement(mine, control, reps=max(50, reps // 20))
            poi = f"{p:.2f} [{plo:.2f}, {phi:.2f}]"
        lines.append(f"| {agent} | {q:+.3f} [{lo:+.3f}, {hi:+.3f}] | {poi} |")
    lines.append("")
    lines.append(f"(runs = {len(seeds)} seeds, tasks = {len(layouts)} procedural layouts; "
                 f"a layout whose designed-minus-control gap is below 1 target per 1000 is "
                 f"scored on its level's gap: {len(rep.get('fallback_layouts', []))} of "
                 f"{len(rep['denominators'])} layouts)")
    return lines


def seed_count_lines(rep: Mapping[str, Any]) -> list[str]:
    pe = primary(rep)
    k = sum(v > 0 for v in pe["per_seed"].values())
    lo, hi = wilson(k, pe["n"])
    return [f"Seeds whose learner scores above its control on the procedural layouts: {k}/"
            f"{pe['n']} [95% Wilson {lo:.2f}, {hi:.2f}]."]


# ---------------------------------------------------------------------------- merged runs
ROLES = ("control", "designed")
"""The reference robots of every seed: the same in every arm (checked by :func:`merge`)."""


def merge(sources: dict[str, list[tuple[int, Path]]]) -> dict[str, Any]:
    """One evaluation over every arm: agent -> [(seed, run directory)] of the runs whose
    ``evaluation.json`` holds that agent (an experiment's ``"learner"`` records are renamed
    to the agent; an RL run's are already named after its arm), with each seed's control and
    designed robot taken once.

    Every run is evaluated on the same suite, and a seed's control and designed robot meet
    the same episodes and the same noise whatever the arm (their streams are seeded from the
    seed and the episode), so their records must agree across the runs that hold them:
    ``mismatches`` counts the records where they do not. The scores are normalised once over
    all of it (:func:`neffer.evaluation.scores.normalise`), so every agent is divided by the
    same per-layout gaps."""
    cache: dict[Path, dict] = {}
    records: list[dict] = []
    reference: dict[tuple, tuple] = {}
    mismatches, meta = 0, None
    for agent, runs in sources.items():
        for seed, run_dir in runs:
            rep = cache.get(run_dir)
            if rep is None:
                rep = cache[run_dir] = json.loads((run_dir / "evaluation.json").read_text())
            if meta is None:
                meta = rep
            elif [(e["layout"], e["start"]) for e in rep["episodes"]] != \
                    [(e["layout"], e["start"]) for e in meta["episodes"]]:
                raise SystemExit(f"merge: {run_dir} was evaluated on another suite "
                                 f"({rep['suite']['name']}) than {meta['suite']['name']}")
            for r in rep["records"]:
                if r["seed"] != seed:
                    continue
                if r["agent"] in ("learner", agent):  # a run's learner, or an RL run's model
                    records.append({**r, "agent": agent})
                elif r["agent"] in ROLES:
                    key = (r["agent"], seed, r["layout"], r["start"])
                    value = (r["targets"], r["collisions"], r["cells_visited"])
                    if key not in reference:
                        reference[key] = value
                        records.append(dict(r))
                    elif reference[key] != value:
                        mismatches += 1
    norm = normalise(records)
    return {"records": records, **norm, "episodes": meta["episodes"], "suite": meta["suite"],
            "levels": meta["levels"], "procedural_levels": meta["procedural_levels"],
            "agents": list(sources) + list(ROLES), "mismatches": mismatches}


def per_seed_of(rep: dict, agent: str, levels, key: str = "targets_score") -> dict[int, float]:
    """Seed -> the mean of ``key`` over the layouts of ``levels`` of ``agent``'s scores."""
    return per_seed(rep["scores"], agent, list(levels), key)


def paired_of(rep: dict, a: str, b: str, levels, key: str = "targets_score"
              ) -> tuple[list[float], list[float]]:
    """:func:`per_seed_of` of agents ``a`` and ``b`` on their common seeds, in seed order."""
    x, y = per_seed_of(rep, a, levels, key), per_seed_of(rep, b, levels, key)
    seeds = sorted(set(x) & set(y))
    return [x[s] for s in seeds], [y[s] for s in seeds]


def score_cell(values: list[float]) -> str:
    """``mean [95% t]`` of per-seed values (the value alone for one seed)."""
    if len(values) < 2:
        return f"{values[0]:+.3f}" if values else ""
    est = one_sample_t(values)
    return f"{est['mean']:+.3f} [{est['lo']:+.3f}, {est['hi']:+.3f}]"


def layout_matrix(rep: dict, agent: str, key: str) -> np.ndarray | None:
    """(seeds, procedural layouts) of ``key`` for ``agent``; None where it has no scores."""
    levels = rep["procedural_levels"]
    layouts = sorted({s["layout"] for s in rep["scores"] if s["level"] in levels})
    d = {(s["seed"], s["layout"]): s[key] for s in rep["scores"] if s["agent"] == agent}
    seeds = sorted({sd for sd, _ in d})
    cols = [lay for lay in layouts if all(d.get((sd, lay)) is not None for sd in seeds)]
    if not seeds or not cols:
        return None
    return np.array([[d[(sd, lay)] for lay in cols] for sd in seeds], dtype=float)
