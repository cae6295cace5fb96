"""A multirun's jobs in one table: ``python -m neffer.collect multirun/<dir>``.

Every job of a sweep (a folder below the sweep directory holding ``.hydra/overrides.yaml``)
becomes one row: its overrides (a column per overridden key) and the key figures of its
``summary.json``. For an experiment, the mean over the job's seeds of, per evaluation arena,
the learner's, the control's and the designed controller's targets and collisions per 1000
frozen iterations, the phase-2 targets and collisions, the claims of Fig. 4 that hold, and the
job's wall time; for the perception demo, its settle figures. A job without a summary (it
failed, or still runs) keeps its row, with its status. :func:`collect` writes the table as
``results.csv`` (one column per figure, named after the summary's segment and key) and
``results.md`` (the overrides all jobs share above it, an arena's learner / control /
designed figures in one cell) into the sweep directory. :class:`CollectSweep`, a Hydra
callback of ``conf/config.yaml``, does it at the end of every ``--multirun``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from neffer.protocol.config import CLAIMS
from neffer.protocol.summary import RunRecord, Summary, SummaryError

__all__ = ["CollectError", "CollectSweep", "arm_table", "arms", "collect", "find_jobs",
           "job_row", "main", "markdown_table", "seed_values", "write_csv"]

RESULTS_CSV = "results.csv"
RESULTS_MD = "results.md"
_ROLES = (("learner", "eval_{}"), ("control", "control_eval_{}"),
          ("designed", "designed_eval_{}"))
"""Who is evaluated, and the summary segment of their frozen evaluation on an arena."""
_RATES = ("targets_per_1000", "collisions_per_1000")
_DEMO = ("inputs", "settled_fraction", "distinct_patterns", "settle_time_mean",
         "settle_time_max", "ms_per_pattern")
"""The key figures of a perception demo's summary."""


class CollectError(ValueError):
    """A folder that holds no sweep's jobs, or a file of a job that does not read."""


def find_jobs(sweep_dir: str | Path) -> list[Path]:
    """The job folders below ``sweep_dir`` (each holds ``.hydra/overrides.yaml``), in the
    order of their job numbers; :class:`CollectError` naming the folder where there is none."""
    root = Path(sweep_dir)
    if not root.is_dir():
        raise CollectError(f"{root}: no such folder (expected a sweep directory of "
                           f"python -m neffer --multirun, such as multirun/<date_time>)")
    jobs = [p.parent.parent for p in root.rglob(".hydra/overrides.yaml")
            if not any(part.startswith(".") for part in p.parent.parent.relative_to(root).parts)]
    if not jobs:
        raise CollectError(f"{root}: no jobs in this folder (no <job>/.hydra/overrides.yaml "
                           f"below it); expected a sweep directory of python -m neffer "
                           f"--multirun, such as multirun/<date_time>")
    return sorted(jobs, key=lambda j: _job_order(root, j))


def _job_order(root: Path, job: Path) -> tuple[Any, ...]:
    """Sort key: the sweep's folder, then Hydra's job number (else the folder's name)."""
    rel = job.relative_to(root)
    hydra_yaml = job / ".hydra" / "hydra.yaml"
    num = None
    if hydra_yaml.is_file():
        num = OmegaConf.select(OmegaConf.load(hydra_yaml), "hydra.job.num")
    if num is None and rel.name.isdigit():
        num = int(rel.name)
    return (str(rel.parent), 0 if num is not None else 1, num if num is not None else 0,
            rel.name)


def _overrides(job: Path) -> dict[str, str]:
    """The job's overrides as key -> value (``+study=x`` -> ``study``; ``~key``: deleted)."""
    path = job / ".hydra" / "overrides.yaml"
    try:
        items = OmegaConf.load(path)
    except Exception as exc:  # a YAML or I/O error, whatever its type: name the file
        raise CollectError(f"{path}: does not read as a list of overrides: {exc}") from exc
    out = {}
    for item in items:
        key, eq, value = str(item).partition("=")
        if not eq:  # ~key
            out[key] = "(deleted)"
        else:
            out[key.lstrip("+")] = value
    return out


def job_row(job: Path, name: str) -> dict[str, Any]:
    """One row of the table: ``job`` (``name``), its overrides, ``status`` (``ok``,
    ``partial``, ``no summary``) and the key figures of its summary."""
    row: dict[str, Any] = {"job": name, **_overrides(job)}
    path = job / "summary.json"
    if not path.is_file():
        return {**row, "status": "no summary"}
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CollectError(f"{path}: does not read as JSON: {exc}") from exc
    if isinstance(summary, dict) and summary.get("layout") == "runs":
        try:
            return {**row, **_experiment_figures(Summary.from_json(summary, str(path)))}
        except SummaryError as exc:
            raise CollectError(str(exc)) from exc
    return {**row, "status": "partial" if summary.get("interrupted") else "ok",
            **{k: summary.get(k) for k in _DEMO}}


def _experiment_figures(summary: Summary) -> dict[str, Any]:
    """The key figures of an experiment's summary, each the mean over its seeds."""
    runs = summary.runs
    out: dict[str, Any] = {"status": "partial" if summary.partial else "ok",
                           "seeds": " ".join(str(s) for s in summary.seeds)}
    for seg in ("phase_2", *_arena_segments(runs)):
        for rate in _RATES:
            out[f"{seg}.{rate}"] = (summary.aggregate.get(seg) or {}).get(rate)
    claims = [sum(bool(v) for v in r.claims.values()) for r in runs]
    out["claims_held"] = sum(claims) / len(claims) if claims else None
    out["wall_time_s"] = summary.wall_time_s
    return out


def _arena_segments(runs: Sequence[RunRecord]) -> list[str]:
    """The segments of the evaluation arenas of a job's runs, in the order it ran them."""
    if not runs:
        return []
    return [seg.format(a) for a in runs[0].eval_arenas for _, seg in _ROLES
            if seg.format(a) in runs[0].segments]


def collect(sweep_dir: str | Path, *, csv_path: str | Path | None = None,
            md_path: str | Path | None = None,
            reference: dict[str, str] | None = None) -> list[dict[str, Any]]:
    """Read every job of the sweep in ``sweep_dir``; write ``results.csv`` and ``results.md``
    (by default into ``sweep_dir``: the jobs' table, then the per-arm table of
    :func:`arm_table`, against ``reference`` where given); return the rows."""
    root = Path(sweep_dir)
    rows = [job_row(j, str(j.relative_to(root))) for j in find_jobs(root)]
    write_csv(rows, Path(csv_path) if csv_path else root / RESULTS_CSV)
    md = Path(md_path) if md_path else root / RESULTS_MD
    text = markdown_table(rows, title=f"Sweep `{root}`: {len(rows)} jobs")
    per_arm = arm_table(root, reference)
    if per_arm:
        text += ("\n\nPer arm (the swept keys other than the seed), over its seeds"
                 + (" (paired differences against the reference arm over their common "
                    "seeds)" if reference else "") + ":\n\n" + per_arm)
    md.write_text(text + "\n")
    sweep_curves(root)
    return rows


def sweep_curves(sweep_dir: str | Path) -> Path | None:
    """``learning_curves.png`` in the sweep directory: the learner's curves per arm (the
    jobs' ``metrics.csv``, seeds of one arm stacked); None where no job logged metrics."""
    import numpy as np

    from neffer.viz.plots import learning_curves, sweep_curves_png

    root = Path(sweep_dir)
    per_arm: dict[str, list[dict[str, Any]]] = {}
    for job in find_jobs(root):
        if (job / "metrics.csv").is_file():
            arm = " ".join(f"{k}={v}" for k, v in _arm_of(job)) or "(default)"
            curves = learning_curves(job / "metrics.csv")
            if "learner" in curves:
                per_arm.setdefault(arm, []).append(curves)
    stacked = {}
    for arm, jobs in per_arm.items():
        n = min(c["learner"].shape[1] for c in jobs)
        stacked[arm] = {"learner": np.concatenate([c["learner"][:, :n] for c in jobs]),
                        "start": jobs[0]["start"][:n]}
    return sweep_curves_png(root / "learning_curves.png", stacked,
                            title=f"sweep {root.name}: the learner's curves per arm")


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    return list(cols)


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """``rows`` as CSV: a column per key of any row (a figure without data left empty)."""
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=_columns(rows), restval="")
        writer.writeheader()
        writer.writerows([{k: "" if v is None else v for k, v in r.items()} for r in rows])


def _fmt(value: Any, digits: int = 1) -> str:
    if value is None or value == "":
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(rows: Sequence[dict[str, Any]], title: str = "") -> str:
    """``rows`` as a markdown table: the overrides every job shares in a line above it, those
    that differ as columns; per arena one cell of the learner's / the control's / the
    designed controller's targets (and one of their collisions) per 1000 iterations."""
    cols = _columns(rows)
    figures = {"status", "seeds", "claims_held", "wall_time_s", *_DEMO}
    figures |= {c for c in cols if c.endswith(_RATES)}
    keys = [c for c in cols if c != "job" and c not in figures]
    shared = [k for k in keys if len({r.get(k) for r in rows}) == 1 and rows[0].get(k)]
    varied = [k for k in keys if k not in shared]
    arenas = list(dict.fromkeys(c.split(".")[0][len("eval_"):] for c in cols
                                if c.startswith("eval_") and c.endswith(_RATES)))
    phase_2 = f"phase_2.{_RATES[0]}" in cols
    seeds = "seeds" in cols and "seed" not in keys  # else the override says them
    header = ["job", *varied, "status", *(["seeds"] if seeds else [])]
    header += ["phase 2 targets/1000", "phase 2 collisions/1000"] if phase_2 else []
    for a in arenas:
        header += [f"{a} targets/1000 (L / C / D)", f"{a} collisions/1000 (L / C / D)"]
    demo = [k for k in _DEMO if k in cols]
    held = [f"claims held (of {len(CLAIMS)})"] if "claims_held" in cols else []
    wall = "wall_time_s" in cols
    header += [*demo, *held, *(["wall s"] if wall else [])]
    lines = []
    if title:
        lines += [title, ""]
    if shared:
        lines += ["Shared by every job: " + " ".join(f"`{k}={rows[0][k]}`" for k in shared), ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for r in rows:
        cells = [r["job"], *(_fmt(r.get(k, "")) for k in varied), r.get("status", "")]
        if seeds:
            cells.append(_fmt(r.get("seeds", "")))
        if phase_2:
            cells += [_fmt(r.get(f"phase_2.{rate}")) for rate in _RATES]
        for a in arenas:
            cells += [" / ".join(_fmt(r.get(f"{seg.format(a)}.{rate}")) for _, seg in _ROLES)
                      for rate in _RATES]
        cells += [_fmt(r.get(k), 3) for k in demo]
        if "claims_held" in cols:
            cells.append(_fmt(r.get("claims_held")))
        if wall:
            cells.append(_fmt(r.get("wall_time_s")))
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


SEED_KEYS = ("seed",)
"""Overrides that tell seeds apart, not arms: an arm is a sweep's setting of its other keys."""
ARM_MEASURES = (("procedural_score", "procedural score"),
                ("phase_2.targets_per_1000", "phase 2 targets/1000"),
                ("phase_2.collisions_per_1000", "phase 2 collisions/1000"))
"""What the per-arm table reports per seed: the learner's normalised targets score on the
procedural layouts of its suite (the docs' primary endpoint; from ``evaluation.json``) and its
phase-2 rates."""


def seed_values(job: Path) -> dict[int, dict[str, float]]:
    """Seed -> the :data:`ARM_MEASURES` of the job's learner on that seed (the ones its files
    hold)."""
    from neffer.evaluation.scores import per_seed

    path = job / "summary.json"
    if not path.is_file():
        return {}
    try:
        summary = Summary.read(path)
    except SummaryError:  # a demo's summary, or not a summary: no learner to compare
        return {}
    if summary.partial:
        return {}
    out: dict[int, dict[str, float]] = {}
    for r in summary.runs:
        seg = r.get("phase_2")
        out[r.seed] = {f"phase_2.{k}": getattr(seg, k) for k in _RATES
                       if seg is not None and getattr(seg, k) is not None}
    evaluation = job / "evaluation.json"
    if evaluation.is_file():
        rep = json.loads(evaluation.read_text())
        if rep.get("scores") and rep.get("procedural_levels"):
            for seed, v in per_seed(rep["scores"], "learner", rep["procedural_levels"]).items():
                out.setdefault(int(seed), {})["procedural_score"] = v
    return out


def _arm_of(job: Path) -> tuple[tuple[str, str], ...]:
    """A job's arm: its overrides other than :data:`SEED_KEYS` and Hydra's, sorted."""
    return tuple(sorted((k, v) for k, v in _overrides(job).items()
                        if k not in SEED_KEYS and not k.startswith("hydra")))


def arms(sweep_dir: str | Path) -> dict[tuple[tuple[str, str], ...], dict[int, dict]]:
    """The sweep's arms (its jobs' overrides other than :data:`SEED_KEYS`, as sorted
    ``(key, value)`` pairs) -> seed -> measures, over every job of the arm (seeds run in
    lockstep in one job, or one job per seed)."""
    out: dict[tuple[tuple[str, str], ...], dict[int, dict]] = {}
    for job in find_jobs(sweep_dir):
        arm = _arm_of(job)
        out.setdefault(arm, {}).update(seed_values(job))
    return out


def _reference_of(arm: tuple[tuple[str, str], ...], reference: dict[str, str],
                  all_arms: Sequence[tuple[tuple[str, str], ...]]
                  ) -> tuple[tuple[str, str], ...] | None:
    """The arm ``arm`` is compared with: the same values of the keys ``reference`` does not
    name, the reference's values of those it names (None where the sweep has no such arm)."""
    want = {**dict(arm), **reference}
    return next((a for a in all_arms if dict(a) == want), None)


def arm_table(sweep_dir: str | Path, reference: dict[str, str] | None = None) -> str:
    """Per arm, each measure's mean ± sd over its seeds and, with ``reference`` (key ->
    value, e.g. ``{"cnn": "handset"}``), the paired difference against the reference arm
    over their common seeds: mean with its 95% t interval and the paired t-test's p
    (``neffer.evaluation.statistics.paired_t``, the docs' statistics)."""
    import numpy as np

    from neffer.evaluation.statistics import paired_t

    table = arms(sweep_dir)
    names = list(table)
    # an arm is named by the keys that differ between arms; the shared ones say nothing
    varied = {k for a in names for k, v in a if any(dict(b).get(k) != v for b in names)}
    measures = [(k, label) for k, label in ARM_MEASURES
                if any(k in v for seeds in table.values() for v in seeds.values())]
    if not measures:
        return ""
    ref_text = " ".join(f"{k}={v}" for k, v in (reference or {}).items())
    head = ["arm", "seeds"]
    for _, label in measures:
        head.append(f"{label} mean ± sd")
        if reference:
            head.append(f"{label} − {ref_text} [95% t], p")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for arm in names:
        seeds = table[arm]
        cells = [" ".join(f"{k}={v}" for k, v in arm if k in varied) or "(default)",
                 str(len(seeds))]
        ref = _reference_of(arm, reference, names) if reference else None
        for key, _ in measures:
            x = [v[key] for v in seeds.values() if key in v]
            cells.append(f"{np.mean(x):.3g} ± {np.std(x, ddof=1):.2g}" if len(x) > 1 else
                         (f"{x[0]:.3g}" if x else "n/a"))
            if not reference:
                continue
            common = sorted(s for s in seeds if ref is not None and key in seeds[s]
                            and key in table[ref].get(s, {}))
            if ref is None or ref == arm or len(common) < 2:
                cells.append("reference" if ref == arm else "n/a")
                continue
            d = paired_t([seeds[s][key] for s in common], [table[ref][s][key] for s in common])
            cells.append(f"{d['diff']:+.3g} [{d['lo']:+.3g}, {d['hi']:+.3g}], p {d['p']:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


class CollectSweep(Callback):
    """At the end of a ``--multirun``: :func:`collect` into the sweep directory. A table that
    cannot be made is said, and leaves the sweep's own outcome alone."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        if not sweep_dir.is_dir():
            return
        try:
            rows = collect(sweep_dir)
        # the jobs ran and wrote their outputs; a table that fails must not fail the sweep
        except Exception as exc:
            print(f"neffer: no results table for {sweep_dir}: {exc}", file=sys.stderr)
            return
        print(f"neffer: {len(rows)} jobs in {sweep_dir / RESULTS_MD} and {RESULTS_CSV}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m neffer.collect SWEEP_DIR [--csv PATH] [--md PATH]``: write the table and
    print it; exit status 2, naming the folder, where it holds no jobs."""
    ap = argparse.ArgumentParser(prog="python -m neffer.collect", description=(
        "One row per job of a neffer multirun (its overrides and the key figures of its "
        "summary.json), as results.csv and results.md in the sweep directory."))
    ap.add_argument("sweep_dir", help="the sweep directory, e.g. multirun/<date_time>")
    ap.add_argument("--csv", help=f"where the CSV goes (default SWEEP_DIR/{RESULTS_CSV})")
    ap.add_argument("--md", help=f"where the markdown goes (default SWEEP_DIR/{RESULTS_MD})")
    ap.add_argument("--reference", nargs="*", default=[], metavar="KEY=VALUE",
                    help="the reference arm (e.g. cnn=handset): each arm's paired difference "
                         "against it, over their common seeds, with its 95%% t interval")
    args = ap.parse_args(argv)
    bad = [r for r in args.reference if "=" not in r]
    if bad:
        ap.error(f"--reference takes KEY=VALUE, got {bad}")
    reference = dict(r.split("=", 1) for r in args.reference) or None
    try:
        collect(args.sweep_dir, csv_path=args.csv, md_path=args.md, reference=reference)
    except CollectError as exc:
        print(f"neffer.collect: {exc}", file=sys.stderr)
        return 2
    root = Path(args.sweep_dir)
    print((Path(args.md) if args.md else root / RESULTS_MD).read_text(), end="")
    print(f"\nwrote {args.csv or root / RESULTS_CSV} and {args.md or root / RESULTS_MD}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
