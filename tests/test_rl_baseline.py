"""The RL baseline script (experiments/rl_baseline.py) on a tiny budget: summaries, resume,
determinism."""

from __future__ import annotations

import json

import pytest
from conftest import load_experiment

pytest.importorskip("stable_baselines3")

rl_baseline = load_experiment("rl_baseline")

KEYS = {"algo", "seed", "train_steps", "wall_time_s", "eval_training", "eval_heldout_easy",
        "eval_heldout_hard", "curve"}
TINY = ["--steps", "300", "--seeds", "1", "--eval-steps", "50", "--jobs", "1",
        "--curve-window", "100", "--ppo-n-steps", "100", "--ppo-batch-size", "50"]


def _untimed(summary):
    return {k: v for k, v in summary.items() if k != "wall_time_s"}


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl")
    summaries = rl_baseline.main([*TINY, "--out", str(out)])
    return out, summaries


def test_summaries_have_the_keys_and_consistent_counts(tiny_runs):
    out, summaries = tiny_runs
    assert sorted(s["algo"] for s in summaries) == ["dqn", "ppo", "random"]
    for s in summaries:
        path = out / "runs" / f"{s['algo']}_seed0" / "summary.json"
        assert json.loads(path.read_text()) == s
        assert set(s) == KEYS and s["seed"] == 0 and s["wall_time_s"] > 0
        for arena in rl_baseline.ARENAS:
            e = s[f"eval_{arena}"]
            assert set(e) == {"iterations", "targets_per_1000", "collisions_per_1000"}
            assert e["iterations"] == 50
            for key in ("targets_per_1000", "collisions_per_1000"):
                assert 0 <= e[key] <= 1000
                assert e[key] * 50 / 1000 == pytest.approx(round(e[key] * 50 / 1000))
        if s["algo"] == "random":
            assert s["train_steps"] == 0 and s["curve"] == []
            assert not (path.parent / "model.zip").exists()
        else:
            assert s["train_steps"] == 300
            assert (path.parent / "model.zip").exists()
            assert [p[0] for p in s["curve"]] == [100, 200, 300]
            assert all(0 <= p[1] <= 1000 and 0 <= p[2] <= 1000 for p in s["curve"])


def test_same_seed_same_summary_and_resume(tiny_runs, tmp_path):
    out, summaries = tiny_runs
    again = rl_baseline.main([*TINY, "--out", str(tmp_path)])
    by_algo = {s["algo"]: _untimed(s) for s in summaries}
    assert {s["algo"]: _untimed(s) for s in again} == by_algo
    # a run with a summary is skipped (read back as is), unless --force
    path = tmp_path / "runs" / "random_seed0" / "summary.json"
    mark = json.loads(path.read_text()) | {"wall_time_s": -1.0}
    path.write_text(json.dumps(mark))
    resumed = rl_baseline.main([*TINY, "--algos", "random", "--out", str(tmp_path)])
    assert resumed == [mark]
    forced = rl_baseline.main([*TINY, "--algos", "random", "--out", str(tmp_path), "--force"])
    assert forced[0]["wall_time_s"] > 0 and _untimed(forced[0]) == by_algo["random"]


def test_bad_algo_is_refused():
    with pytest.raises(SystemExit):
        rl_baseline.parse_args(["--algos", "sac"])
