"""The ablation study (make ablations) on a tiny budget: the plan of arms, every arm one run of
its seeds in lockstep on the same suite, the decomposition with Holm, the verdict on the
perception and the stability of each code."""

from __future__ import annotations

import json

import pytest
from conftest import TINY, load_experiment

ablations = load_experiment("ablations")

ARMS = "turing,afferent,cs,untrained,scripted,avoid"


def test_every_arm_is_the_default_with_one_override_and_only_the_learner_trains(tmp_path):
    assert ablations.ARMS["turing"] == ()
    assert all(len(o) == 1 for a, o in ablations.ARMS.items() if a != "turing")
    cmd = ablations.command("cs", [3, 4], tmp_path, "light", ["protocol.phase2_iterations=5"])
    assert "seed=[3,4]" in cmd and "encoder=cs" in cmd and "protocol.control=false" in cmd
    assert cmd[-1] == "protocol.phase2_iterations=5" and f"hydra.run.dir={tmp_path / 'cs'}" in cmd


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ablations")
    doc = tmp / "docs" / "ablations.md"
    doc.parent.mkdir()
    doc.write_text("old\n<!-- discussion -->\nby hand\n")
    ablations.main(["--seeds", "2", "--arms", ARMS, "--suite", "light", "--out",
                    str(tmp / "out"), "--doc", str(doc), "--tune-seeds", "2",
                    "--candidates", "target,near,near_two_sided",
                    "--compare-out", str(tmp / "no_compare"), *TINY])
    return tmp, doc


def test_a_tiny_study_writes_the_decomposition_and_keeps_the_discussion(tiny_study):
    tmp, doc = tiny_study
    text = doc.read_text()
    assert text.endswith("<!-- discussion -->\nby hand\n") and "old" not in text
    assert "records that differ: 0" in text  # one control and designed robot per seed
    for row in ("| prior | scripted − control |", "| learning | turing − untrained |",
                "| learning | turing − scripted |", "| perception | turing − afferent |",
                "| perception | turing − cs |", "| turing | `(default)` | 2 |",
                "| cs | `encoder=cs` | 2 |", "| control (reference) |"):
        assert row in text, row
    assert "**The Turing perception" in text  # a verdict either way
    assert "## How stable each code is" in text and "| untrained |" in text
    # the avoiding navigator: candidates on the tuning seeds 0..1, the rule's pick, its bars
    section = text.split("## A learner that avoids obstacles")[1]
    assert "tuning seeds 0..1" in section and "| near_two_sided" in section
    assert "The rule's pick:" in section and "| collisions at most 0.5 of the control's" \
        in section and "closes" in section
    assert "| avoid |" in section.split("Where the evaluation arms")[1]  # where it spends
    assert "| scripted |" not in text.split("## How stable each code is")[1]  # no map
    summary = json.loads((tmp / "out" / "cs" / "summary.json").read_text())
    assert summary["templates"]["encoder"] == "cs" and "control" not in summary["runs"][0]


def test_the_comparisons_template_arms_join_the_table_of_every_arm(tiny_study, tmp_path):
    """A run of experiments/compare.py's layout (``runs/<arm>/<run>/``) on the same suite
    becomes a row ``cnn=<arm>`` of the table, scored with the same gaps, outside the tests."""
    tmp, _ = tiny_study
    compare_out = tmp_path / "compare"
    (compare_out / "runs" / "evolved").mkdir(parents=True)
    (compare_out / "runs" / "evolved" / "lockstep").symlink_to(tmp / "out" / "cs")
    doc = tmp_path / "ablations.md"
    ablations.write_doc(doc, tmp / "out", "cmd", with_stability=False,
                        compare_out=compare_out)
    text = doc.read_text()
    table = text.split("## Every arm on the suite")[1]
    row = next(line for line in table.splitlines() if line.startswith("| cnn=evolved |"))
    same = next(line for line in table.splitlines() if line.startswith("| cs |"))
    assert "`cnn=evolved cnn.feature=tanh` | 2 |" in row
    assert row.split("|")[4:] == same.split("|")[4:]  # the same runs: the same scores
    assert "descriptive here, outside this document's tests" in text
    before = (tmp / "docs" / "ablations.md").read_text()
    assert before.split("## The decomposition")[1].split("## Every arm")[0] == \
        text.split("## The decomposition")[1].split("## Every arm")[0]  # tests unchanged


def test_a_finished_arm_is_not_run_again(tiny_study):
    tmp, _ = tiny_study
    assert ablations.run_one("cs", [1000, 1001], tmp / "out", "light", list(TINY)) == 0.0


def test_the_selection_rule_picks_the_best_score_under_the_collision_bar():
    def rep(rows):  # name -> (score, collision ratio), two seeds alike
        scores = [{"agent": a, "seed": s, "layout": "p0", "level": "easy",
                   "targets_score": sc, "collision_ratio": cr}
                  for a, (sc, cr) in rows.items() for s in (0, 1)]
        return {"agents": list(rows), "procedural_levels": ["easy"], "scores": scores}
    assert ablations.select(rep({"target": (0.5, 0.9), "near": (0.3, 0.2),
                                 "near_two_sided": (0.4, 0.5)})) == "near_two_sided"
    assert ablations.select(rep({"target": (0.5, 0.9)})) is None


def test_unknown_arms_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        ablations.main(["--arms", "turing,nosuch", "--out", str(tmp_path)])
    assert "unknown ['nosuch']" in capsys.readouterr().err
