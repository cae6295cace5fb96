"""The comparison script (make compare) on a tiny sweep: the hand-set arm's seeds in lockstep,
each tuned arm one run per seed, all on the same small suite, aggregated with the RL baseline's
runs into the doc's tables and figures."""

from __future__ import annotations

import json

import pytest
from conftest import load_experiment

compare = load_experiment("compare")

SUITE = ["eval.iterations=30", "eval.starts=1", "eval.layouts=1", "eval.arenas=[heldout_easy]"]
TINY = ["protocol.phase1_rf_updates=3", "protocol.phase1_max_iterations=200",
        "protocol.phase2_iterations=150", "protocol.checkpoint_every=100",
        "cnn.tuning.every=10", "cnn.tuning.min_samples=16", "cnn.blackbox.segment=20",
        "cnn.evolution.popsize=4", "cnn.evolution.generations=1", "cnn.evolution.iterations=30",
        "cnn.evolution.layouts=1", "cnn.evolution.validation_layouts=1", *SUITE]


def test_the_plan_runs_each_arm_as_one_lockstep_run_longest_first():
    jobs = compare.plan(seeds=3, secondary_seeds=2, first_seed=1000)
    assert [arm for arm, _, _ in jobs] == list(compare.SWEEP_ORDER)
    assert {name for _, name, _ in jobs} == {"lockstep"}
    by_arm = {arm: overrides for arm, _, overrides in jobs}
    assert by_arm["handset"] == ["seed=[1000,1001,1002]", "cnn=handset"]
    for arm in ("tuned", "tuned_probe", "blackbox", "random_turing", "evolved"):
        assert by_arm[arm] == ["seed=[1000,1001,1002]", f"cnn={arm}", *compare.LEARNER_ONLY]
    for arm in ("tuned_region", "tuned_readout"):
        assert by_arm[arm] == ["seed=[1000,1001]", f"cnn={arm}", *compare.LEARNER_ONLY]
    assert [a for a, _, _ in compare.plan(3, 2, 1000, arms=("tuned",))] == ["handset", "tuned"]


def test_unknown_arms_are_refused(capsys):
    with pytest.raises(SystemExit):
        compare.main(["--arms", "tuned,tunned", "--print-runs"])
    assert "--arms: unknown ['tunned']" in capsys.readouterr().err


def test_print_runs_gives_one_command_per_run_for_a_scheduler(tmp_path, capsys):
    compare.main(["--seeds", "3", "--secondary-seeds", "2", "--out", str(tmp_path),
                  "--print-runs", "protocol.phase2_iterations=10"])
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(compare.ARMS)
    assert all(" -m neffer " in line and line.endswith("protocol.phase2_iterations=10")
               for line in lines)
    assert f"hydra.run.dir={tmp_path}/runs/evolved/lockstep" in lines[0]
    assert f"hydra.run.dir={tmp_path}/runs/tuned_region/lockstep" in lines[-1]
    assert not (tmp_path / "runs").exists()  # nothing ran


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare")
    doc = tmp / "docs" / "comparison.md"
    doc.parent.mkdir()
    doc.write_text("old\n<!-- discussion -->\nkept by hand\n")
    compare.main(["--seeds", "2", "--secondary-seeds", "1", "--jobs", "2", "--suite", "light",
                  "--arms", "evolved,tuned_region", "--out", str(tmp / "out"),
                  "--doc", str(doc), "--rl-out", str(tmp / "no_rl"), *TINY])
    return tmp, doc


def test_compare_runs_the_arms_on_the_suite_and_writes_the_doc(tiny_sweep):
    tmp, doc = tiny_sweep
    arms = compare.load_runs(tmp / "out")
    ran = {a: [r.seed for r in runs] for a, runs in arms.items() if runs}
    assert ran == {"handset": [1000, 1001], "tuned": [1000, 1001], "tuned_region": [1000],
                   "evolved": [1000, 1001]}  # handset and tuned always, then --arms
    assert all(r.final_templates["feature"] == "tanh" for runs in arms.values() for r in runs)
    # every arm ran as one lockstep run; each tuned seed kept templates and a tuner of its own
    assert all(len({r.job.run_dir for r in runs}) == 1 for runs in arms.values() if runs)
    tuned = arms["tuned"]
    assert tuned[0].job.templates["per_seed"] and tuned[0].templates is not None
    assert tuned[0].final_templates["turing"] != tuned[1].final_templates["turing"]
    assert all(r.tuning_totals["steps"] > 0 for r in tuned)
    # the hand-set run's controls and designed robots stand for every arm's: the others ran
    # their learner alone, and the merge holds one record per robot and episode
    assert all(r.control is None for a in ("tuned", "tuned_region", "evolved")
               for r in arms[a])
    # the evolved seeds learned with the one template set the search selected
    assert len({r.job.run_dir for r in arms["evolved"]}) == 1
    chosen = arms["evolved"][0].job.tuning["selected"]
    assert all(r.final_templates["turing"]["d2"] == pytest.approx(chosen["d2"], rel=1e-5)
               for r in arms["evolved"])
    rep = compare.merge(compare.template_sources(arms))
    assert rep["mismatches"] == 0
    assert {r["agent"] for r in rep["records"]} == {*ran, "control", "designed"}
    keys = [(r["agent"], r["seed"], r["layout"], r["start"]) for r in rep["records"]]
    assert len(keys) == len(set(keys))
    text = doc.read_text()
    assert "**Primary endpoint** (declared before any table): tuned minus hand-set" in text
    for head in ("## Scores on the suite", "## Each arm against the hand-set one",
                 "## What the seeds can detect", "## Final RF weights", "## What tuning did",
                 "## How stable each arm's code is"):
        assert head in text
    assert "seeds per arm: handset 2, tuned 2, tuned_region 1, evolved 2" in text
    assert "| tuned_region | 1 |" in text  # one seed: a score without an interval
    assert "- `evolved`: one search of 1 generations, 5 candidates" in text
    stable = text.split("## How stable each arm's code is")[1].split("## ")[0]
    for arm, n in (("handset", 2), ("tuned", 2), ("tuned_region", 1), ("evolved", 2)):
        assert f"| {arm} | {n} | " in stable, arm
    assert "Equivalence (TOST, margin ±0.10" in text
    goal = text.split("## The goal: a gain that keeps the Turing regime")[1].split("## ")[0]
    assert "| tuned | " in goal and "(primary)" in goal  # the one arm with two seeds
    assert text.endswith("<!-- discussion -->\nkept by hand\n")
    for name in ("comparison_curves.png", "comparison_points.png"):
        assert (doc.parent / "figures" / name).stat().st_size > 5000
    assert "## Standard RL" not in text  # no RL runs yet


def test_an_interrupted_sweep_resumes_and_a_missing_hand_set_seed_is_refused(tiny_sweep):
    tmp, _ = tiny_sweep
    out = tmp / "out"
    before = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/*/evaluation.json")}
    compare.run_sweep(out, 2, 1, 1, "light", TINY, arms=("tuned", "tuned_region", "evolved"))
    # everything has its evaluation: nothing ran
    assert {p: p.stat().st_mtime_ns for p in before} == before
    lone = out / "runs" / "tuned" / "extra"
    lone.mkdir()
    for name in ("summary.json", "evaluation.json"):
        (lone / name).write_text((out / "runs" / "tuned" / "lockstep" / name).read_text()
                                 .replace('"seed": 1000', '"seed": 1005'))
    try:
        with pytest.raises(SystemExit, match="hand-set run"):
            compare.load_runs(out)
        (lone / "evaluation.json").unlink()  # a run still on its suite is left out
        assert [r.seed for r in compare.load_runs(out)["tuned"]] == [1000, 1001]
    finally:
        for path in lone.iterdir():
            path.unlink()
        lone.rmdir()


def test_the_rl_arms_join_the_doc_on_the_same_suite(tiny_sweep, tmp_path):
    pytest.importorskip("stable_baselines3")
    rl_baseline = load_experiment("rl_baseline")
    tmp, _ = tiny_sweep
    rl_out = tmp_path / "rl"
    rl_baseline.main(["--arms", "random_cs_1x,dqn_cs_1x", "--steps", "30", "--seeds", "1",
                      "--n-envs", "2", "--eval-steps", "20", "--jobs", "1",
                      "--curve-window", "100", "--out", str(rl_out), "--suite", "light",
                      "--suite-overrides", *SUITE])
    doc = tmp_path / "comparison.md"
    compare.main(["--doc-only", "--out", str(tmp / "out"), "--doc", str(doc),
                  "--rl-out", str(rl_out)])
    text = doc.read_text()
    assert "## Scores on the suite" in text and "## Standard RL on the same task" in text
    assert "- `dqn_cs_1x` (DQN, cs obs, 1x budget, trained on training arena): 1 seeds" in text
    assert "| random_cs_1x | 1 |" in text and "| dqn_cs_1x | 1 |" in text
    assert "Memorised or learned" in text
    assert (doc.parent / "figures" / "comparison_rl_curves.png").stat().st_size > 5000
    # the RL agents are scored with the same gaps as the learners: their records join the merge
    arms = compare.load_runs(tmp / "out")
    rep = compare.merge({**compare.template_sources(arms),
                         **compare.rl_sources(compare.load_rl(rl_out))})
    assert {"random_cs_1x", "dqn_cs_1x"} <= set(rep["agents"]) and rep["mismatches"] == 0
    assert json.loads((tmp / "out" / "sweep.json").read_text())["wall_s"] > 0
