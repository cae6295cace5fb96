"""The sensors study (make sensors): the plan of runs, a tiny study into its doc, one CLI run."""

from __future__ import annotations

import json

from conftest import TINY, compose_config, load_experiment

from neffer.app import run_experiment

sensors = load_experiment("sensors")

SUITE = ["eval.iterations=30", "eval.starts=1", "eval.layouts=1", "eval.arenas=[heldout_easy]"]

SMALL = ["--seeds", "2", "--ks", "3", "--draws", "1", "--windows", "3", "--tols", "0.05"]


def test_the_plan_names_every_rule_k_and_draw():
    runs = sensors.plan(["prune", "stop"])
    assert len([n for n in runs if n.startswith("prune/")]) == 1 + len(sensors.KS) * (
        2 + sensors.DRAWS)
    assert "protocol.prune_random=3" in runs["prune/random_k3_d1"]
    assert "protocol.prune_draw=1" in runs["prune/random_k3_d1"]
    assert "protocol.control=false" in runs["prune/lowest_k2"]  # the control is k = 0's
    assert "protocol.control=false" not in runs["prune/k0"]
    assert len([n for n in runs if n.startswith("stop_tune/w")]) == (
        len(sensors.WINDOWS) * len(sensors.TOLS))
    assert "protocol.phase1_stop=stable" in runs["stop/stable"]
    assert set(sensors.plan(["stop"])) >= {"prune/k0", "stop/stable"}  # k0 is the fixed count
    assert set(sensors.plan(["place"])) == {"prune/k0", "place/corners_ahead",
                                            "place/front_pair", "place/front_fan"}
    assert "world/sensors=front_pair" in sensors.plan(["place"])["place/front_pair"]


def test_a_tiny_study_writes_every_table_and_keeps_the_discussion(tmp_path, monkeypatch):
    # each run in this process (a CLI run costs seconds of start-up); the last test runs one
    def in_process(name, overrides, seeds, out, extra, suite):
        if (out / name / "summary.json").exists():
            return 0.0
        cfg = compose_config(*TINY, "protocol.eval_arenas=[heldout_easy,heldout_hard]",
                             seeds, f"eval={suite if sensors.on_suite(name) else 'none'}",
                             *overrides, "figures=false", *extra)
        run_experiment(cfg, out / name, progress_bar=False)
        return 1.0

    monkeypatch.setattr(sensors, "run_one", in_process)
    doc = tmp_path / "docs" / "sensors.md"
    doc.parent.mkdir()
    doc.write_text("stale tables\n<!-- discussion -->\nwhat it means\n")
    sensors.main([*SMALL, "--out", str(tmp_path / "out"), "--doc", str(doc), "--jobs", "1",
                  "protocol.phase2_iterations=60", "protocol.eval_iterations=20",
                  "protocol.phase1_max_iterations=150", *SUITE])
    text = doc.read_text()
    assert text.endswith("<!-- discussion -->\nwhat it means\n") and "stale tables" not in text
    prune = text.split("<!-- section:prune -->")[1].split("<!-- /section:prune -->")[0]
    assert "**Primary endpoint** (declared before any table): pruning the k = 3" in prune
    assert "records that differ: 0" in prune  # every run's references are the same robots
    for row in ("| 0 | none | 2 |", "| 3 | lowest | 2 |", "| 3 | random | 2 |",
                "| 3 | highest | 2 |", "| k = 3: lowest − highest |", "| k = 3: random − none |"):
        assert row in prune, row
    assert "TOST of the procedural score against k = 0" in prune and "Instrument" not in prune
    for name in ("stop", "place"):  # still on the per-arena evaluation, and say so
        section = text.split(f"<!-- section:{name} -->")[1]
        assert section.split("\n\n")[1].startswith("**Instrument.**")
    for row in ("| fixed count |", "| 3 | 0.05 |", "| phase-1 iterations |",
                "| heldout_easy: targets / 1000 |", "| corners_ahead |",
                "| paper (corners at ±45) |", "| front_pair |", "| front_fan |"):
        assert row in text, row
    assert "FML" in text.split("## Where the sensors go")[1]  # the extra sensors' contacts
    assert "The rule for the defaults" in text
    for fig in ("sensors_pruning.png", "sensors_stop.png", "sensors_placement.png"):
        assert (doc.parent / "figures" / fig).exists() and f"figures/{fig}" in text, fig
    # a section whose runs are not there is kept as it was
    empty = tmp_path / "empty"
    empty.mkdir()
    sensors.write_doc(doc, empty, "make sensors")
    again = doc.read_text()
    assert again.split("<!-- section:prune -->")[1] == text.split("<!-- section:prune -->")[1]
    assert "The sections prune, stop, place are kept from the doc's previous generation" in again
    # what the lowest rule pruned is what its runs recorded
    low = json.loads((tmp_path / "out" / "prune" / "lowest_k3" / "summary.json").read_text())
    for run in low["runs"]:
        w = run["phase1_rf_weights"]
        assert len(run["pruned"]) == 3
        assert max(abs(w[k]) for k in w if k in _keys(run["pruned"])) <= min(
            abs(w[k]) for k in w if k not in _keys(run["pruned"]))


def _keys(names):
    from neffer.protocol import RF_KEYS
    from neffer.sensing import CS_NAMES

    return {RF_KEYS[CS_NAMES.index(n)] for n in names}


def test_one_run_from_the_command_line(tmp_path):
    out = tmp_path / "out"
    wall = sensors.run_one("prune/lowest_k1", sensors.plan(["prune"], ks=(1,))["prune/lowest_k1"],
                           "seed=[3]", out, [*TINY, "protocol.phase2_iterations=40"])
    summary = json.loads((out / "prune" / "lowest_k1" / "summary.json").read_text())
    assert wall > 0 and len(summary["runs"][0]["pruned"]) == 1
    assert "control" not in summary["runs"][0]  # only the learner trained
    evaluation = json.loads((out / "prune" / "lowest_k1" / "evaluation.json").read_text())
    assert {r["agent"] for r in evaluation["records"]} == {"learner", "control", "designed"}
    assert sensors.run_one("prune/lowest_k1", (), "seed=[3]", out, []) == 0.0  # done: skipped
