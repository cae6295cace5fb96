"""``neffer.protocol.summary``: summary.json as typed records, its schema, the arena verdict."""

from __future__ import annotations

import json

import pytest
from conftest import ROOT

from neffer.protocol import CLAIMS, RF_KEYS
from neffer.protocol.summary import (
    SCHEMA_VERSION,
    RunRecord,
    SegmentRecord,
    Summary,
    SummaryError,
    aggregate,
    arena_verdicts,
    summary_schema,
    verdict_lines,
)


def seg(targets: int, collisions: int, n: int = 100, **extra) -> dict:
    """A segment as the protocol writes it (``Records.segment``)."""
    return {"iterations": n, "targets": targets, "collisions": collisions,
            "targets_per_1000": 1000 * targets / n if n else float("nan"),
            "collisions_per_1000": 1000 * collisions / n if n else float("nan"),
            "distinct_patterns": 7, "cells_visited": 12, "settle_time_mean": 3.5,
            "settle_time_max": 9.0, "unsettled": 0, "rf_updates": 4, "mm_updates": 2,
            "contacts_per_sensor": {"F": collisions}, "wall_time_s": 0.25, **extra}


def run(seed: int = 0, **segments: dict) -> dict:
    weights = {k: float(i) for i, k in enumerate(RF_KEYS)}
    return {"seed": seed, "rf_weights": weights, "claims": dict.fromkeys(CLAIMS, True) |
            {"k_F_largest": False}, "phase_switch_iteration": 50,
            "phase1_reached_rf_updates": True, "phase1_stop": "rf_updates",
            "phase1_rf_update_count": 4, "phase1_rf_weights": weights, "pruned": [],
            **(segments or {"phase_1": seg(1, 3), "phase_2": seg(2, 1)}),
            "motor_map_winners": 5}


def summary(*runs: dict) -> Summary:
    return Summary.from_runs(runs or [run()], wall_time_s=1.5, partial=False,
                             templates={"source": "handset", "turing": None})


def test_the_records_write_and_read_back_the_same_file(tmp_path):
    control = seg(0, 2, rf_weights={"F": 1.0}, claims={"all_k_positive": True})
    s = summary(run(0), run(1, phase_1=seg(3, 0), phase_2=seg(0, 9), control=control))
    written = s.write(tmp_path / "summary.json")
    back = Summary.read(tmp_path)
    assert back.to_json() == written == json.loads((tmp_path / "summary.json").read_text())
    assert written["schema"] == SCHEMA_VERSION and written["layout"] == "runs"
    assert back.run_dir == tmp_path and back.runs[1].job is back
    assert back.runs[1].control.rf_weights == {"F": 1.0}
    assert back.runs[0].claims_failed == [CLAIMS["k_F_largest"]]
    assert isinstance(back.runs[0].segment("phase_2"), SegmentRecord)


def test_aggregate_is_the_mean_over_seeds_per_segment():
    s = summary(run(0, phase_2=seg(2, 4)), run(1, phase_2=seg(4, 0)))
    assert s.aggregate["seeds"] == 2
    assert s.aggregate["phase_2"]["targets_per_1000"] == pytest.approx(30.0)
    assert s.aggregate["phase_2"]["collisions_per_1000"] == pytest.approx(20.0)
    assert s.aggregate["claims_fraction"]["k_F_largest"] == 0.0
    assert aggregate(s.runs) == s.aggregate


def test_a_summary_written_before_the_schema_reads_the_same():
    # no "schema", no "claims_failed", no segment counts (only their rates)
    old = summary().to_json()
    del old["schema"]
    for r in old["runs"]:
        del r["claims_failed"]
        for name in ("phase_1", "phase_2"):
            del r[name]["targets"], r[name]["collisions"]
    back = Summary.from_json(old)
    assert back.runs[0].claims_failed == [CLAIMS["k_F_largest"]]
    assert back.runs[0].segment("phase_1").collisions == 3


@pytest.mark.parametrize("data, match", [
    ({"layout": "demo"}, "not an experiment summary"),
    ([], "not an experiment summary"),
    ({"layout": "runs", "schema": SCHEMA_VERSION + 1}, "newer than this neffer reads"),
    ({"layout": "runs", "runs": []}, "missing field 'seeds'"),
    ({"layout": "runs", "seeds": [0], "runs": [{"seed": 0}], "wall_time_s": 1.0,
      "templates": {}, "partial": False}, r"runs\[0\]: run record missing"),
])
def test_what_is_not_a_summary_is_refused_naming_the_field(data, match):
    with pytest.raises(SummaryError, match=match):
        Summary.from_json(data, "x.json")


def test_a_missing_file_and_a_missing_segment_are_named(tmp_path):
    with pytest.raises(SummaryError, match="no such file"):
        Summary.read(tmp_path)
    with pytest.raises(KeyError, match=r"no segment 'eval_training'; it has \['phase_1'"):
        summary().runs[0].segment("eval_training")


def test_the_schema_is_the_records_and_docs_has_it():
    schema = summary_schema()
    seg_fields = set(SegmentRecord.__dataclass_fields__)
    assert set(schema["$defs"]["SegmentRecord"]["properties"]) == seg_fields
    run_fields = set(RunRecord.__dataclass_fields__) - {"segments", "job"}
    assert set(schema["$defs"]["RunRecord"]["properties"]) == run_fields
    on_disk = json.loads((ROOT / "docs" / "summary.schema.json").read_text())
    assert on_disk == schema, "docs/summary.schema.json is stale: python -m " \
                              "neffer.protocol.summary > docs/summary.schema.json"


def test_a_written_summary_validates_against_the_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    s = summary(run(0, phase_1=seg(1, 0), eval_training=seg(0, 0, n=0)))  # NaN: null
    jsonschema.validate(s.write(tmp_path / "summary.json"), summary_schema())
    bad = s.to_json()
    bad["runs"][0]["phase_1"]["targets"] = "three"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, summary_schema())


def _verdict_run() -> RunRecord:
    return summary(run(0, eval_training=seg(1, 0, n=100), control_eval_training=seg(0, 1),
                       eval_heldout_easy=seg(16, 66, n=2000),
                       control_eval_heldout_easy=seg(9, 64, n=2000),
                       designed_eval_training=seg(3, 0))).runs[0]


def test_verdict_says_whether_learning_paid_per_arena_and_why():
    r = _verdict_run()
    assert r.eval_arenas == ["training", "heldout_easy"]
    lines = verdict_lines(r)
    assert lines[0].endswith("learning paid") and "designed 30.0 / 0.0" in lines[0]
    assert lines[2].endswith("learning did not pay")  # more targets, but more collisions
    paid, not_paid = arena_verdicts(r)
    assert paid["paid"] and not not_paid["paid"]
    assert not_paid["learner"] == {"targets": 16, "collisions": 66, "iterations": 2000}
    assert not_paid["reason"] == ("more targets (16 against the control's 9) but more "
                                  "collisions (66 against 64) in 2000 iterations; one target "
                                  "is 0.5 per 1000 here")
    assert "because: " + not_paid["reason"] in lines[3]
    assert arena_verdicts(r, ["heldout_easy"]) == [not_paid]


def test_the_verdict_skips_an_arena_without_its_control():
    r = summary(run(0, eval_training=seg(1, 0))).runs[0]
    assert arena_verdicts(r) == [] and verdict_lines(r) == []
