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
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _runs import finished, run_logged
from _stats import detectable_effect, ms, write_doc_keeping_discussion
from _suite import ROLES, Family, layout_matrix, merge, paired_of, per_seed_of, score_cell

from neffer.app import summary_runs
from neffer.evaluation.statistics import iqm_interval, one_sample_t, paired_t

DEFAULT = "turing"
ARMS: dict[str, tuple[str, ...]] = {
    "turing": (),
    "afferent": ("encoder=afferent",),
    "cs": ("encoder=cs",),
    "scripted": ("navigation.policy=scripted",),
    "untrained": ("motor_map.frozen=true",),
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
STABILITY_READINGS = 1000
"""Iterations of the reflex-only robot whose readings the stability measure perturbs."""


# ---------------------------------------------------------------------------- the runs
def command(arm: str, seeds: list[int], out: Path, suite: str, extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "neffer", f"seed=[{','.join(map(str, seeds))}]",
            *ARMS[arm], *LEARNER_ONLY, f"eval={suite}", f"hydra.run.dir={out / arm}", *extra]


def run_one(arm: str, seeds: list[int], out: Path, suite: str, extra: list[str]) -> float:
    """One arm's run into ``out/arm``; its wall time (0 where it was done)."""
    run_dir = out / arm
    if finished(run_dir):
        return 0.0
    return run_logged(run_dir, command(arm, seeds, out, suite, extra), arm)


def done_arms(out: Path) -> list[str]:
    return [a for a in ARMS if (out / a / "evaluation.json").exists()]


def load_report(out: Path) -> dict[str, Any]:
    """Every finished arm on its suite, one evaluation (``_suite.merge``)."""
    sources = {}
    for arm in done_arms(out):
        summary = json.loads((out / arm / "summary.json").read_text())
        sources[arm] = [(r["seed"], out / arm) for r in summary_runs(summary)]
    return merge(sources)


# ---------------------------------------------------------------------------- stability
def readings(seed: int, iterations: int = STABILITY_READINGS) -> tuple[Any, Any]:
    """The CSs (n, C) and target orientations (n,) of a reflex-only robot on the training
    arena from its start, seeded: the readings every code is perturbed on."""
    import torch

    from neffer import RobotRNG
    from neffer.config import build, compose_config
    from neffer.loop import Agent, Loop
    from neffer.world import WorldBatch

    parts = build(compose_config())
    world = WorldBatch([parts.layout], config=parts.world)
    loop = Loop(world, Agent(reflexes=parts.reflexes), RobotRNG([seed]))
    cs, orientation = [], []
    for _ in range(iterations):
        it = loop.step()
        cs.append(it.reading.cs[0].clone())
        orientation.append(it.reading.target_orientation[0].clone())
    return torch.stack(cs), torch.stack(orientation)


def stability(out: Path, arm: str, cs: Any, orientation: Any) -> list[float]:
    """Per seed of the arm's run: the fraction of ``cs`` whose winner changes under 2% noise,
    with that seed's trained map (the arms with a motor map)."""
    import torch

    from neffer.evaluation.trained import load_run
    from neffer.perception import winner_change_fraction

    run = load_run(out / arm)
    agent = run.agent
    if agent.motor_map is None or run.parts.navigation.policy != "motor_map":
        return []
    side = agent.navigation.side(orientation)
    fractions = []
    for i, seed in enumerate(run.seeds):
        gen = torch.Generator().manual_seed(int(seed))
        fractions.append(winner_change_fraction(
            agent.encoder, agent.motor_map.w_in[i], cs, agent.net, feature=agent.feature,
            settle=agent.settle, side=side, cells=run.parts.world.afferent_cells,
            generator=gen))
    return fractions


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


def decomposition(rep: dict) -> tuple[list[dict], dict]:
    family = Family()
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
    return rows, family.adjusted()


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


def write_doc(doc: Path, out: Path, command_line: str, with_stability: bool = True) -> None:
    rep = load_report(out)
    arms = [a for a in ARMS if a in rep["agents"]]
    proc = rep["procedural_levels"]
    suite = rep["suite"]
    summaries = {a: summary_runs(json.loads((out / a / "summary.json").read_text()))
                 for a in arms}
    n = len(summaries[arms[0]]) if arms else 0
    wall = sum(json.loads((out / a / "summary.json").read_text())["wall_time_s"] for a in arms)
    rows, adjusted = decomposition(rep)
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
             f"{rep['mismatches']}), all scored with the same per-layout gaps.", ""]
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
    for a in arms:
        per = per_seed_of(rep, a, proc)
        cells = [f"`{' '.join(ARMS[a]) or '(default)'}`", str(len(per)),
                 score_cell(list(per.values()))]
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
            f = stability(out, a, cs, orientation)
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
    ap.add_argument("--out", default="outputs/ablations")
    ap.add_argument("--doc", default="docs/ablations.md")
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
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    out = Path(args.out).resolve()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    if not args.doc_only:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            list(pool.map(lambda a: run_one(a, seeds, out, args.suite, args.overrides), arms))
    command_line = "make ablations" if argv is None and len(sys.argv) == 1 else \
        "python experiments/ablations.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if not done_arms(out):
        raise SystemExit(f"ablations: no finished arm in {out}")
    write_doc(Path(args.doc), out, command_line, not args.no_stability)


if __name__ == "__main__":
    main()
