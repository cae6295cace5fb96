"""python -m neffer.collect: a sweep's jobs in one table (CSV and markdown), one row per job
with its overrides and its summary's key figures; a folder without jobs refused, named."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from neffer.app import run_experiment
from neffer.collect import CollectError, CollectSweep, collect, find_jobs, main
from neffer.protocol import RF_KEYS
from neffer.protocol.summary import Summary


@pytest.fixture(scope="module")
def summary_file(tmp_path_factory) -> Path:
    """A real summary.json of a tiny run (two seeds in lockstep)."""
    from conftest import TINY, compose_config

    out = tmp_path_factory.mktemp("run")
    run_experiment(compose_config(*TINY, "protocol.eval_iterations=20", "seed=[0,1]",
                                  "protocol.checkpoint_every=100000"), out, progress_bar=False)
    return out / "summary.json"


def _job(sweep: Path, num: int, overrides: list[str], summary: Path | dict | None) -> Path:
    """A job folder as Hydra leaves it: .hydra/overrides.yaml, hydra.yaml's job number and
    the job's summary.json (copied, written, or none)."""
    job = sweep / str(num)
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (job / ".hydra" / "hydra.yaml").write_text(f"hydra:\n  job:\n    num: {num}\n")
    if isinstance(summary, Path):
        shutil.copy(summary, job / "summary.json")
    elif summary is not None:
        (job / "summary.json").write_text(json.dumps(summary))
    return job


def test_one_row_per_job_with_its_overrides_and_key_figures(summary_file, tmp_path):
    sweep = tmp_path / "multirun" / "2026-12-17_10-00-00-000000"
    for num in (10, 2, 0):  # job numbers, not the folders' alphabetical order
        _job(sweep, num, ["protocol.phase2_iterations=100", f"+study=v{num}"], summary_file)
    _job(sweep, 11, ["protocol.phase2_iterations=100", "+study=v11"], None)  # failed
    partial = json.loads(summary_file.read_text()) | {"partial": True}
    _job(sweep, 12, ["protocol.phase2_iterations=100", "+study=v12"], partial)
    rows = collect(sweep)
    assert [r["job"] for r in rows] == ["0", "2", "10", "11", "12"]
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "no summary", "partial"]
    summary = json.loads(summary_file.read_text())
    agg = summary["aggregate"]  # the mean over the job's seeds
    with (sweep / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    first = table[0]
    assert first["study"] == "v0" and first["protocol.phase2_iterations"] == "100"
    assert first["seeds"] == "0 1"
    for seg in ("phase_2", "eval_training", "control_eval_heldout_easy",
                "designed_eval_heldout_easy"):
        for rate in ("targets_per_1000", "collisions_per_1000"):
            assert float(first[f"{seg}.{rate}"]) == pytest.approx(agg[seg][rate]), (seg, rate)
    assert float(first["wall_time_s"]) == pytest.approx(summary["wall_time_s"])
    held = [sum(r["claims"].values()) for r in summary["runs"]]
    assert float(first["claims_held"]) == pytest.approx(sum(held) / len(held))
    assert table[3]["status"] == "no summary" and table[3]["eval_training.targets_per_1000"] == ""
    md = (sweep / "results.md").read_text()
    assert "Shared by every job: `protocol.phase2_iterations=100`" in md
    header = md.splitlines()[4]
    assert header.startswith("| job | study | status | seeds | phase 2 targets/1000 |")
    assert "heldout_easy targets/1000 (L / C / D)" in header and "claims held (of 5)" in header
    cell = " / ".join(f"{agg[s]['targets_per_1000']:.1f}" for s in (
        "eval_heldout_easy", "control_eval_heldout_easy", "designed_eval_heldout_easy"))
    assert "| 0 | v0 | ok | 0 1 |" in md and cell in md.splitlines()[6]
    assert len(md.split("\n\nPer arm")[0].splitlines()) == 4 + 2 + 5
    assert (sweep / "learning_curves.png").exists() is False  # the copied jobs logged none


def _lockstep_summary(rates: dict[int, float]) -> dict:
    claims = {"all_k_positive": True, "k_F_largest": False, "h_negative": True,
              "p_negative": True, "abs_h_gt_abs_p": True}
    weights = dict.fromkeys(RF_KEYS, 1.0)

    def phase_2(t: float) -> dict:
        return {"iterations": 1000, "targets": int(t), "collisions": 40,
                "targets_per_1000": t, "collisions_per_1000": 40.0, "distinct_patterns": 9,
                "cells_visited": 30, "settle_time_mean": 2.0, "settle_time_max": 5.0,
                "unsettled": 0, "rf_updates": 0, "mm_updates": 12,
                "contacts_per_sensor": {"F": 40}, "wall_time_s": 1.0}
    return Summary.from_runs([
        {"seed": s, "rf_weights": weights, "claims": claims, "phase_switch_iteration": 100,
         "phase1_reached_rf_updates": True, "phase1_stop": "rf_updates",
         "phase1_rf_update_count": 10, "phase1_rf_weights": weights, "pruned": [],
         "phase_2": phase_2(t), "motor_map_winners": 4} for s, t in rates.items()],
        wall_time_s=1.0, partial=False, templates={"source": "handset"}).to_json()


def _evaluation(job: Path, scores: dict[int, float]) -> None:
    (job / "evaluation.json").write_text(json.dumps({"procedural_levels": ["easy"], "scores": [
        {"agent": "learner", "seed": s, "layout": "p0", "level": "easy", "targets_score": v}
        for s, v in scores.items()]}))


def test_the_per_arm_table_pairs_each_arm_with_the_reference_over_common_seeds(tmp_path):
    # handset: three seeds in lockstep in one job; tuned: one job per seed
    sweep = tmp_path / "sweep"
    job = _job(sweep, 0, ["cnn=handset", "seed=[0,1,2]"],
               _lockstep_summary({0: 10.0, 1: 12.0, 2: 14.0}))
    _evaluation(job, {0: 0.5, 1: 0.4, 2: 0.6})
    for i, (t, sc) in enumerate(((11.0, 0.6), (14.0, 0.6), (15.0, 0.7))):
        job = _job(sweep, 1 + i, ["cnn=tuned", f"seed={i}"], _lockstep_summary({i: t}))
        _evaluation(job, {i: sc})
    assert main([str(sweep), "--reference", "cnn=handset"]) == 0
    md = (sweep / "results.md").read_text()
    rows = {line.split(" | ")[0].strip("| "): line for line in md.splitlines()
            if line.startswith("| cnn=")}
    assert rows["cnn=handset"].count("reference") == 3
    tuned = rows["cnn=tuned"]
    assert "| 3 |" in tuned and "+0.133 [" in tuned  # score: (0.1 + 0.2 + 0.1) / 3
    assert "+1.33 [" in tuned  # phase 2 targets: (1 + 2 + 1) / 3
    with pytest.raises(SystemExit):
        main([str(sweep), "--reference", "handset"])


def test_demo_jobs_give_their_settle_figures(tmp_path):
    demo = {"inputs": 30, "interrupted": False, "settled_fraction": 1.0,
            "distinct_patterns": 17, "settle_time_mean": 11.5, "settle_time_max": 20.0,
            "ms_per_pattern": 0.25}
    for num, d2 in enumerate((2.5, 3.0)):
        _job(tmp_path, num, ["task=demo", f"perception.d2={d2}"], demo)
    rows = collect(tmp_path, csv_path=tmp_path / "t.csv", md_path=tmp_path / "t.md")
    assert [(r["perception.d2"], r["distinct_patterns"]) for r in rows] == [("2.5", 17),
                                                                          ("3.0", 17)]
    md = (tmp_path / "t.md").read_text()
    assert "`task=demo`" in md and "| 0 | 2.5 | ok | 30 | 1.000 | 17 |" in md
    assert not (tmp_path / "results.csv").exists()


def test_a_folder_without_jobs_is_refused_naming_it(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(CollectError, match="no jobs in this folder"):
        find_jobs(tmp_path / "empty")
    assert main([str(tmp_path / "empty")]) == 2
    assert f"neffer.collect: {tmp_path / 'empty'}: no jobs" in capsys.readouterr().err
    assert main([str(tmp_path / "nowhere")]) == 2
    assert f"{tmp_path / 'nowhere'}: no such folder" in capsys.readouterr().err
    assert not (tmp_path / "empty" / "results.csv").exists()


def test_main_prints_the_table_and_the_callback_survives_a_bad_sweep(tmp_path, capsys):
    from omegaconf import OmegaConf

    demo = {"inputs": 5, "settled_fraction": 1.0, "distinct_patterns": 3}
    _job(tmp_path, 0, ["task=demo"], demo)
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| job | status |" in out and f"wrote {tmp_path / 'results.csv'}" in out
    (tmp_path / "0" / "summary.json").write_text("{not json")
    CollectSweep().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}}))
    err = capsys.readouterr().err
    assert f"neffer: no results table for {tmp_path}" in err and "summary.json" in err


def test_the_sweep_gets_its_learning_curves_per_arm(summary_file, tmp_path):
    sweep = tmp_path / "sweep"
    for num, arm in enumerate(("cnn=handset", "cnn=tuned")):
        job = _job(sweep, num, [arm, "seed=[0,1]"], summary_file)
        shutil.copy(summary_file.parent / "metrics.csv", job / "metrics.csv")
    collect(sweep)
    assert (sweep / "learning_curves.png").stat().st_size > 1000
