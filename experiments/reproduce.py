"""Reproduction of Fig. 4 with the numbers, the study of what decides each claim, and the
sensor fault (``make reproduce`` -> ``docs/reproduction.md``).

    .venv/bin/python experiments/reproduce.py [--seeds 20] [--study-seeds 10]
        [--first-seed 1000] [--suite full] [--out outputs/reproduce]
        [--doc docs/reproduction.md] [--study all | none | name,name] [--jobs 2]
        [extra overrides...]

1. **Main run**: ``python -m neffer`` with the default config, ``seed=[S..S+N-1]``
   (``S = --first-seed``, 1000: seeds no study of the defaults ran on; one learner, its
   reflex-only control and the hand-designed controller per seed, in lockstep) and
   ``eval=full``: after training every robot is evaluated, frozen, on the full suite (the
   named arenas and 32 procedural layouts, each from 4 start poses; docs/evaluation.md). For
   each claim of Fig. 4 the fraction of seeds where it holds; the final RF weights; and
   whether learning pays: the primary endpoint (the t interval over seeds of the learner's
   normalised targets score on the procedural layouts), per level the means, IQM and
   probability of improvement (rliable), the secondary paired tests with Holm's correction,
   the equivalence of the collision rates by TOST, counts of seeds with Wilson intervals.
2. **Study**: a Hydra multirun, ``python -m neffer --multirun +study=<variants>`` (the
   variants are ``conf/study/*.yaml``: sensor cones, ranges, gamma, reflex rules, step
   sizes, the eq. (4) window, the arena), ``--study-seeds`` seeds, learners only, and for
   each variant the fraction of seeds where each claim holds. The navigator's variants
   (:data:`NAVIGATOR`: the paper-literal navigator and each of the default's departures
   undone alone, and two more options), with the default (``baseline``), run whole and are
   evaluated on the light suite, for the table of what each choice buys.
3. **Sensor fault**: the ``fault_F`` variant (front contact sensor broken) against the
   baseline: is k_F still learned?

A variant's seeds run as one lockstep job (``seed=[...]``), the variants one after the other;
with ``--jobs 2`` the main run and then the navigator sweep run on one core, the claims sweep
on the other.
Extra arguments are Hydra overrides applied to every run (the tests use them for a tiny run).
The hand-written discussion below the ``<!-- discussion -->`` marker of an existing doc is kept.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

import _suite
import numpy as np
import yaml
from _stats import cell, ms, write_doc_keeping_discussion

from neffer.evaluation.statistics import paired_t, wilson
from neffer.protocol import CLAIMS, RF_KEYS
from neffer.protocol.summary import RunRecord, Summary

ROOT = Path(__file__).resolve().parent.parent
STUDY_DIR = ROOT / "conf" / "study"
ARENAS = ("training", "heldout_easy", "heldout_hard")
NAVIGATOR = ("paper_literal", "nav_free", "nav_turn_and_step", "nav_symmetric",
             "nav_target_front", "two_sided")
"""Study variants of the navigator: run whole (control and evaluations), not learners only."""


def _neffer(*args: str, wait: bool = True) -> subprocess.Popen:
    """Run ``python -m neffer`` with ``args``; ``wait=False``: in the background (the caller
    waits, :func:`_done`)."""
    cmd = [sys.executable, "-m", "neffer", *args]
    print("$", " ".join(cmd), flush=True)
    proc = subprocess.Popen(cmd, cwd=ROOT)
    if wait:
        _done(proc)
    return proc


def _done(proc: subprocess.Popen) -> None:
    if proc.wait() != 0:
        raise subprocess.CalledProcessError(proc.returncode, proc.args)


def _runs(summary_path: Path) -> list[RunRecord]:
    return Summary.read(summary_path).runs


def _claims_table(runs: list[RunRecord], key: str = "claims") -> list[str]:
    lines = ["| claim (Fig. 4) | learner: seeds where it holds | reflex-only control's RF |",
             "|---|---:|---:|"]
    n = len(runs)
    for k, text in CLAIMS.items():
        lr = sum(r.claims[k] for r in runs)
        cr = (sum(r.control.claims[k] for r in runs) if runs[0].control is not None
              else None)
        lines.append(f"| {cell(text)} | {lr}/{n} | {'' if cr is None else f'{cr}/{n}'} |")
    return lines


def _weights_table(runs: list[RunRecord]) -> list[str]:
    lines = ["| weight | learner, mean ± sd | control, mean ± sd | largest obstacle weight in |",
             "|---|---:|---:|---:|"]
    largest = [max(RF_KEYS[:7], key=lambda k, r=r: r.rf_weights[k]) for r in runs]
    for k in RF_KEYS:
        lw = [r.rf_weights[k] for r in runs]
        cw = ([r.control.rf_weights[k] for r in runs] if runs[0].control is not None
              else [])
        big = f"{largest.count(k)}/{len(runs)}" if k in RF_KEYS[:7] else ""
        lines.append(f"| {k} | {ms(lw)} | {ms(cw) if cw else ''} | {big} |")
    return lines


def _navigator_table(nav: dict[str, Path], family: _suite.Family) -> list[tuple]:
    """Per navigator variant (its run's ``evaluation.json`` on the light suite): the learner's
    normalised targets score on the procedural layouts with its t interval over seeds (the
    primary endpoint's measure), its paired difference from the default's (``baseline``, the
    same seeds; the test is secondary, in the document's Holm family), its collisions
    relative to its control's, cells visited."""
    reps = {name: _suite.load(path) for name, path in nav.items()}
    base = _suite.primary(reps["baseline"]) if "baseline" in reps else None
    rows = []
    for name, rep in reps.items():
        pe = _suite.primary(rep)
        ratio = [s["collision_ratio"] for s in rep["scores"] if s["agent"] == "learner"
                 and s["level"] in pe["levels"] and s["collision_ratio"] is not None]
        cells = _suite.seed_means(rep, "learner", pe["levels"], "cells_visited")
        ctl = _suite.seed_means(rep, "control", pe["levels"], "cells_visited")
        vs = key = None
        if base is not None and name != "baseline":
            seeds = sorted(set(pe["per_seed"]) & set(base["per_seed"]))
            vs = paired_t([pe["per_seed"][k] for k in seeds],
                          [base["per_seed"][k] for k in seeds])
            key = family.add(f"navigator {name} vs baseline", vs["p"])
        rows.append((name, pe, vs, key, float(np.mean(ratio)) if ratio else float("nan"),
                     list(cells.values()), list(ctl.values())))
    return rows


def _navigator_lines(rows, adjusted) -> list[str]:
    lines = ["| variant | what changes | learner's normalised score, procedural [95% t] | "
             "− baseline [95% t] | paired t p | Holm p | learner's collisions / control's | "
             "cells visited: learner | control |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, pe, vs, key, ratio, cells, ctl in rows:
        diff = p_t = p_h = ""
        if vs is not None:
            adj = adjusted[key]
            diff = f"{vs['diff']:+.3f} [{vs['lo']:+.3f}, {vs['hi']:+.3f}]"
            p_t, p_h = f"{vs['p']:.2g}", f"{adj.p:.2g}{' (rejected)' if adj.reject else ''}"
        lines.append(f"| {name} | {_variant_doc(name)} | {pe['mean']:+.3f} [{pe['lo']:+.3f}, "
                     f"{pe['hi']:+.3f}] | {diff} | {p_t} | {p_h} | {ratio:.2f} | "
                     f"{ms(cells)} | {ms(ctl)} |")
    return lines


def _variant_doc(name: str) -> str:
    if name == "default":
        return "The default config (the main run above)."
    return cell((STUDY_DIR / f"{name}.yaml").read_text().splitlines()[1].lstrip("# ").strip())


def _phase_table(runs: list[RunRecord]) -> list[str]:
    lines = ["| segment | iterations | targets / 1000 | collisions / 1000 | distinct patterns | "
             "cells visited | settle time (CNN units) | wall time (s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for seg in ("phase_1", "phase_2", "control"):
        rows = [r.segment(seg) for r in runs]

        def col(key: str, rows: list = rows) -> str:
            return ms([getattr(x, key) for x in rows])
        lines.append(f"| {seg} | {col('iterations')} | {col('targets_per_1000')} | "
                     f"{col('collisions_per_1000')} | {col('distinct_patterns')} | "
                     f"{col('cells_visited')} | {col('settle_time_mean')} | "
                     f"{col('wall_time_s')} |")
    return lines


def _contacts_table(runs: list[RunRecord]) -> list[str]:
    names = list(runs[0].segment("phase_1").contacts_per_sensor)
    lines = ["| segment | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for seg in ("phase_1", "phase_2"):
        tot = {n: sum(r.segment(seg).contacts_per_sensor[n] for r in runs) for n in names}
        lines.append(f"| {seg} (all seeds) | " + " | ".join(str(tot[n]) for n in names) + " |")
    return lines


def _motor_map_lines(main_dir: Path, n: int) -> list[str]:
    """What the learners' motor maps hold at the end (from the run's last checkpoint): the
    forward step over all units and the action of the unit that wins on the empty pattern
    (nothing in sensor range: the zero input settles to the zero pattern)."""
    import torch

    state = torch.load(main_dir / "checkpoint.pt", weights_only=False)["learners"]["motor_map"]
    w_in, w_out = state["w_in"][:n], state["w_out"][:n]
    empty = (w_in ** 2).sum(-1).argmin(-1)
    act = w_out[torch.arange(n), empty]
    return ["| motor map after phase 2 | mean ± sd over seeds |", "|---|---:|",
            f"| forward step, mean over the units (px) | {ms(w_out[..., 1].mean(-1))} |",
            f"| empty-pattern winner: forward (px) | {ms(act[:, 1])} |",
            f"| empty-pattern winner: turn (degrees) | {ms(act[:, 0])} |",
            "| initial forward step | uniform over the action range (motor_map.action_low, "
            "action_high) |"]


def _study_rows(study_dir: Path) -> dict[str, list[RunRecord]]:
    out: dict[str, list[RunRecord]] = {}
    if not study_dir.exists():
        return out
    for job in sorted(study_dir.glob("*/summary.json"), key=lambda p: int(p.parent.name)):
        overrides = yaml.safe_load((job.parent / ".hydra" / "overrides.yaml").read_text())
        name = next(o.split("=", 1)[1] for o in overrides if o.startswith("+study="))
        out[name] = _runs(job)
    return out


def _study_table(study: dict[str, list[RunRecord]]) -> list[str]:
    head = "| variant | what changes | " + " | ".join(map(cell, CLAIMS.values())) + \
        " | k_F / max other k | abs(h) / abs(p) | phase-1 side+back contacts | " \
        "phase-1 cells visited | phase-1 targets / 1000 |"
    lines = [head, "|---|---|" + "---:|" * (len(CLAIMS) + 5)]
    for name, runs in study.items():
        doc = _variant_doc(name)
        n = len(runs)
        frac = [f"{sum(r.claims[k] for r in runs)}/{n}" for k in CLAIMS]
        ratio_k = [r.rf_weights["F"] / max(r.rf_weights[k] for k in RF_KEYS[1:7])
                   for r in runs]
        ratio_h = [abs(r.rf_weights["target_distance"])
                   / max(abs(r.rf_weights["target_orientation"]), 1e-12) for r in runs]
        side = sum(sum(r.segment("phase_1").contacts_per_sensor[k]
                       for k in ("L", "R", "BL", "BR")) for r in runs)
        cells = np.median([r.segment("phase_1").cells_visited for r in runs])
        found = np.mean([r.segment("phase_1").targets_per_1000 for r in runs])
        lines.append(f"| {name} | {doc} | " + " | ".join(frac)
                     + f" | {np.median(ratio_k):.2f} | {np.median(ratio_h):.2f} | {side} | "
                     f"{cells:.0f} | {found:.2f} |")
    return lines


APPETITIVE = ("proximity_literal_g03", "proximity_literal_g05", "proximity_literal_g10")
"""The study rows of the appetitive US on the proximity sensor (``reward.appetitive=proximity``)
with eq. (4)'s window taken literally, one per approach gain."""
APPETITIVE_REFERENCES = ("baseline", "window_with_us")
APPETITIVE_CLAIMS = ("h_negative", "p_negative", "abs_h_gt_abs_p")


def _appetitive_lines(study: dict[str, list[RunRecord]]) -> list[str]:
    """Per row, the fraction of seeds where h < 0, p < 0 and |h| > |p| hold, with Wilson 95%
    intervals, and where all three hold."""
    rows = [n for n in (*APPETITIVE_REFERENCES, *APPETITIVE) if n in study]
    if not any(n in study for n in APPETITIVE):
        return ["(the study did not include the proximity rows)"]
    lines = ["| variant | what changes | " + " | ".join(cell(CLAIMS[k]) for k in APPETITIVE_CLAIMS)
             + " | all three | median abs(h) / abs(p) |", "|---|---|" + "---:|" * 5]
    for name in rows:
        runs = study[name]
        n = len(runs)

        def frac(hits: int, n: int = n) -> str:
            lo, hi = wilson(hits, n)
            return f"{hits}/{n} [{lo:.2f}, {hi:.2f}]"
        held = [sum(r.claims[k] for r in runs) for k in APPETITIVE_CLAIMS]
        every = sum(all(r.claims[k] for k in APPETITIVE_CLAIMS) for r in runs)
        ratio = np.median([abs(r.rf_weights["target_distance"])
                           / max(abs(r.rf_weights["target_orientation"]), 1e-12)
                           for r in runs])
        lines.append(f"| {name} | {_variant_doc(name)} | " + " | ".join(map(frac, held))
                     + f" | {frac(every)} | {ratio:.2f} |")
    return lines


def _fault_lines(study: dict[str, list[RunRecord]]) -> list[str]:
    if "fault_F" not in study or "baseline" not in study:
        return ["(the study did not include both `baseline` and `fault_F`)"]
    lines = ["| | k_F mean ± sd | k_F > 0 | k_F rank among the k_i (median) | F contacts sensed |",
             "|---|---:|---:|---:|---:|"]
    for name in ("baseline", "fault_F"):
        runs = study[name]
        kf = [r.rf_weights["F"] for r in runs]
        rank = [1 + sorted((r.rf_weights[k] for k in RF_KEYS[:7]), reverse=True).index(
            r.rf_weights["F"]) for r in runs]
        hits = sum(r.segment(seg).contacts_per_sensor["F"] for r in runs
                   for seg in ("phase_1", "phase_2"))
        lines.append(f"| {name} | {ms(kf)} | {sum(k > 0 for k in kf)}/{len(kf)} | "
                     f"{np.median(rank):.0f} | {hits} |")
    return lines


def _study_evaluations(sweep: Path) -> dict[str, Path]:
    """Variant -> its job's ``evaluation.json`` in a sweep directory."""
    out: dict[str, Path] = {}
    if not sweep.exists():
        return out
    for job in sorted(sweep.glob("*/evaluation.json"), key=lambda p: int(p.parent.name)):
        overrides = yaml.safe_load((job.parent / ".hydra" / "overrides.yaml").read_text())
        out[next(o.split("=", 1)[1] for o in overrides if o.startswith("+study="))] = job
    return out


def write_doc(doc: Path, main_dir: Path, study_dir: Path | None, command: str,
              wall: float, nav_dir: Path | None = None, summed: bool = False) -> None:
    """Write ``doc`` from the runs' summaries and evaluations (keeping the discussion below
    the marker)."""
    runs = _runs(main_dir / "summary.json")
    rep = _suite.load(main_dir / "evaluation.json")
    nav = _study_evaluations(nav_dir) if nav_dir is not None else {}
    figures = doc.parent / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    for name in ("rf_weights.png", "trajectory.png", "evaluation_paths.png"):
        if (main_dir / name).exists():
            shutil.copy(main_dir / name, figures / f"reproduction_{name}")
    study = _study_rows(study_dir) if study_dir is not None and study_dir.exists() else {}
    if nav_dir is not None:  # the navigator variants' claims (and the baseline's) too
        study = {**study, **{k: v for k, v in _study_rows(nav_dir).items() if k not in study}}
    first = runs[0]
    suite = rep["suite"]
    family = _suite.Family()
    secondary = _suite.secondary_tests(rep, family)
    equivalence = _suite.equivalence_tests(rep, family)
    nav_rows = _navigator_table(nav, family) if nav else []
    adjusted = family.adjusted()
    n_ep = len(rep["episodes"])
    text = [
        "# Reproduction of Fig. 4", "",
        f"Generated by `{command}` ({len(runs)} seeds, {wall / 60:.1f} min "
        f"{'of its jobs summed ' if summed else ''}on this machine); "
        "every number below comes from that run. Default config (`python -m neffer`), "
        f"phase 1 until {first.segment('phase_1').rf_updates} RF updates (median switch at "
        f"iteration {int(np.median([r.phase_switch_iteration for r in runs]))}), phase 2 "
        f"{first.segment('phase_2').iterations} iterations; then every robot frozen on the "
        f"`eval={suite['name']}` suite: {n_ep} episodes of {suite['iterations']} iterations "
        f"(the arenas {', '.join(suite['arenas'])} and {suite['layouts']} procedural layouts "
        f"per level, each from {suite['starts']} start poses; docs/evaluation.md).", "",
        *_suite.primary_lines(rep), "",
        "## The claims of Fig. 4", "", *_claims_table(runs), "",
        "Final RF weights over the seeds (eq. (2); the control robot learns its RF with the "
        "phase-1 behaviour for as many iterations):", "", *_weights_table(runs), "",
        "![RF weights of all seeds](figures/reproduction_rf_weights.png)", "",
        "## Does learning pay?", "",
        f"Every robot of seeds {runs[0].seed}..{runs[-1].seed} (the learner, its "
        "reflex-only control, the hand-designed controller, `neffer.designed`: the ceiling), "
        "frozen (greedy motor map), on the same episodes with the same random streams per "
        "seed and episode. Per level, mean ± sd over seeds of each seed's mean over the "
        "level's episodes, per 1000 iterations; the normalised score is "
        "(learner − control) / (designed − control) of targets per layout:", "",
        *_suite.level_table(rep), "",
        *_suite.rliable_lines(rep), "",
        *_suite.seed_count_lines(rep), "",
        "Secondary tests, learner against its control (paired over seeds; Holm over every "
        f"test of this document, {len(family.p)} in all):", "",
        *_suite.secondary_table(secondary, adjusted), "",
        "Does the learner collide no more than its control? Only an equivalence test can say "
        f"so: TOST with the margin ±{int(_suite.EQUIVALENCE_MARGIN * 100)}% of the control's "
        "mean collision rate on the level:", "",
        *_suite.equivalence_table(equivalence, adjusted), "",
        *(["### The navigator's choices, one at a time", "",
           "`python -m neffer --multirun +study=...` with the study's seeds, each variant run "
           "whole (learner, control, designed robot) and evaluated on the `light` suite; each "
           "variant against the default (`baseline`), paired over the seeds:", "",
           *_navigator_lines(nav_rows, adjusted), "",
           "Their claims of Fig. 4 are in the study table below."] if nav else []), "",
        *([f"![frozen paths, seed {first.seed}: learner, control, designed, on a few "
           "episodes](figures/reproduction_evaluation_paths.png)", ""]
          if (figures / "reproduction_evaluation_paths.png").exists() else []),
        "The runs themselves (mean ± sd over seeds):", "", *_phase_table(runs), "",
        "Contact sensors that fired (iterations with the sensor on):", "",
        *_contacts_table(runs), "",
        f"![training trajectory of seed {first.seed}](figures/reproduction_trajectory.png)",
        "",
        "What the motor maps learned:", "", *_motor_map_lines(main_dir, len(runs)), "",
    ]
    if study:
        n = len(next(iter(study.values())))
        text += ["## What decides each claim", "",
                 f"`python -m neffer --multirun +study=...` over `conf/study/`, {n} "
                 "seeds each, learners only; cells give the seeds where the claim holds, then "
                 "medians over seeds of k_F / max(other k_i) and |h| / |p|, the total of "
                 "side and back contacts (L, R, BL, BR) in phase 1, the median number of "
                 "20-px cells the robot visited in phase 1 and its mean targets found per "
                 "1000 phase-1 iterations.", "",
                 *_study_table(study), "",
                 "## Sensor fault: a broken front contact sensor", "", *_fault_lines(study), "",
                 "## The appetitive US: the proximity sensor, eq. (4) literally", "",
                 "The default RF learns on the find (`reward.appetitive=found`) with the "
                 "window of eq. (4) ending before the reading after the US. The rows below "
                 "take the paper's other reading of §2.3, the US while the proximity sensor "
                 "reveals a target (`reward.appetitive=proximity`), with eq. (4)'s window "
                 "literally (`reward.include_us_reading=true`), at three approach gains; "
                 "counts of seeds with Wilson 95% intervals:", "",
                 *_appetitive_lines(study), ""]
    write_doc_keeping_discussion(doc, text)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds of the main run")
    ap.add_argument("--study-seeds", type=int, default=10, help="seeds of the study runs")
    ap.add_argument("--suite", default="full", help="the main run's eval suite")
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="the seeds are first-seed .. first-seed + seeds - 1 (1000 on: seeds "
                         "no study of the defaults ran on)")
    ap.add_argument("--out", default="outputs/reproduce")
    ap.add_argument("--doc", default="docs/reproduction.md")
    ap.add_argument("--study", default="all", help="all, none, or variant names (comma list)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="2: the runs on two cores (the main run then the navigator sweep, "
                         "beside the claims sweep); 1: one after the other")
    ap.add_argument("--doc-only", action="store_true",
                    help="write the doc from the runs already in --out, without running")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()

    def seed_list(n: int) -> str:
        return "seed=[" + ",".join(str(s) for s in range(args.first_seed,
                                                         args.first_seed + n)) + "]"
    seeds, study_seeds = seed_list(args.seeds), seed_list(args.study_seeds)
    t0 = time.perf_counter()
    main_dir = out / "main"
    if args.doc_only:
        jobs = [main_dir / "summary.json", *(out / "study").glob("*/summary.json"),
                *(out / "navigator").glob("*/summary.json")]
        wall = sum(Summary.read(p).wall_time_s for p in jobs)
        write_doc(Path(args.doc), main_dir, out / "study", "make reproduce", wall,
                  out / "navigator", summed=True)
        return
    # two lines of work, one core each: the main run then the navigator sweep, beside the
    # claims sweep (with --jobs 1, one after the other)
    parallel = args.jobs > 1
    main_run = _neffer(seeds, f"eval={args.suite}", "protocol.eval_iterations=0",
                       f"hydra.run.dir={main_dir}", *args.overrides, wait=not parallel)
    study_dir = nav_dir = None
    running = [main_run]
    try:
        if args.study != "none":
            names = (sorted(p.stem for p in STUDY_DIR.glob("*.yaml")) if args.study == "all"
                     else args.study.split(","))
            navigator = [n for n in names if n in NAVIGATOR]
            # the navigator sweep runs the baseline whole; its claims come from there
            claims = ([] if navigator else ["baseline"]) + [
                n for n in names if n != "baseline" and n not in NAVIGATOR]
            study_dir, nav_dir = out / "study", out / "navigator"
            shutil.rmtree(study_dir, ignore_errors=True)
            shutil.rmtree(nav_dir, ignore_errors=True)
            if claims:
                running.append(_neffer(
                    "--multirun", f"+study={','.join(claims)}", study_seeds,
                    "protocol.control=false", "protocol.designed=false",
                    "protocol.eval_iterations=0", "protocol.eval_arenas=[]", "eval=none",
                    "figures=false", f"hydra.sweep.dir={study_dir}", *args.overrides,
                    wait=not parallel))
            _done(main_run)
            if navigator:
                running.append(_neffer(
                    "--multirun", f"+study={','.join(['baseline', *navigator])}",
                    study_seeds, "eval=light", "protocol.eval_iterations=0", "figures=false",
                    f"hydra.sweep.dir={nav_dir}", *args.overrides, wait=not parallel))
        for proc in running:
            _done(proc)
    finally:
        for proc in running:
            if proc.poll() is None:
                proc.terminate()
    command = "make reproduce" if argv is None and len(sys.argv) == 1 else \
        "python experiments/reproduce.py " + " ".join(argv if argv is not None else sys.argv[1:])
    write_doc(Path(args.doc), main_dir, study_dir, command, time.perf_counter() - t0, nav_dir)


if __name__ == "__main__":
    main()
