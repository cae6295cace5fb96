"""The RL baseline script (experiments/rl_baseline.py) on a tiny budget: summaries, resume,
determinism, the SB3 adapter of the vector env, the IQM statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import load_experiment

pytest.importorskip("stable_baselines3")

rl_baseline = load_experiment("rl_baseline")
stats = load_experiment("_stats")

KEYS = {"arm", "algo", "obs", "budget", "layouts", "seed", "n_envs", "train_steps",
        "train_time_s", "wall_time_s", "eval_training", "eval_heldout_easy",
        "eval_heldout_hard", "curve", "evaluation"}
ARMS = ["ppo_cs_1x", "dqn_pattern_1x", "random_cs_1x", "dqn_cs_10x_random_layouts"]
TINY = ["--steps", "30", "--seeds", "1", "--long-seeds", "1", "--n-envs", "2",
        "--eval-steps", "50", "--jobs", "1", "--curve-window", "100", "--ppo-n-steps", "15",
        "--ppo-batch-size", "30", "--suite", "light", "--suite-overrides", "eval.iterations=20",
        "eval.starts=1", "eval.layouts=1", "eval.arenas=[heldout_easy]"]
UNTIMED = ("wall_time_s", "train_time_s")


def _untimed(summary):
    return {k: v for k, v in summary.items() if k not in UNTIMED}


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl")
    summaries = rl_baseline.main([*TINY, "--arms", ",".join(ARMS), "--out", str(out)])
    return out, summaries


def test_summaries_have_the_keys_and_consistent_counts(tiny_runs):
    out, summaries = tiny_runs
    assert sorted(s["arm"] for s in summaries) == sorted(ARMS)
    for s in summaries:
        path = out / "runs" / f"{s['arm']}_seed0" / "summary.json"
        assert json.loads(path.read_text()) == s
        sampled = s["algo"] == "ppo"  # PPO is also evaluated with sampled actions
        assert set(s) == KEYS | ({"sampled"} if sampled else set())
        assert s["seed"] == 0 and s["wall_time_s"] > 0
        evals = [s[f"eval_{a}"] for a in rl_baseline.ARENAS]
        if sampled:
            evals += [s["sampled"][f"eval_{a}"] for a in rl_baseline.ARENAS]
        for e in evals:
            assert set(e) == {"iterations", "targets_per_1000", "collisions_per_1000"}
            assert e["iterations"] == 50
            for key in ("targets_per_1000", "collisions_per_1000"):
                assert 0 <= e[key] <= 1000
                assert e[key] * 50 / 1000 == pytest.approx(round(e[key] * 50 / 1000))
        # the frozen policy on the suite, beside its control and designed robot
        ev = json.loads((path.parent / "evaluation.json").read_text())
        assert {r["agent"] for r in ev["records"]} == {s["arm"], "control", "designed"}
        assert len(ev["records"]) == 3 * 3 and s["evaluation"]["suite"] == "light"
        assert all(r["iterations"] == 20 for r in ev["records"])
        if s["algo"] == "random":
            assert s["train_steps"] == 0 and s["curve"] == []
            assert not (path.parent / "model.zip").exists()
        else:
            steps = 30 * s["budget"]
            assert s["train_steps"] == steps
            assert (path.parent / "model.zip").exists()
            ends = list(range(100, steps + 1, 100)) + ([steps] if steps % 100 else [])
            assert [p[0] for p in s["curve"]] == ends
            assert all(0 <= p[1] <= 1000 and 0 <= p[2] <= 1000 for p in s["curve"])


def test_same_seed_same_summary_and_resume(tiny_runs, tmp_path):
    out, summaries = tiny_runs
    # each algorithm once more (PPO with its sampled evaluation, DQN on the pattern, random)
    rerun = ["ppo_cs_1x", "dqn_pattern_1x", "random_cs_1x"]
    again = rl_baseline.main([*TINY, "--arms", ",".join(rerun), "--out", str(tmp_path)])
    by_arm = {s["arm"]: _untimed(s) for s in summaries}
    assert {s["arm"]: _untimed(s) for s in again} == {a: by_arm[a] for a in rerun}
    # a run with a summary is skipped (read back as is), unless --force
    path = tmp_path / "runs" / "random_cs_1x_seed0" / "summary.json"
    mark = json.loads(path.read_text()) | {"wall_time_s": -1.0}
    path.write_text(json.dumps(mark))
    resumed = rl_baseline.main([*TINY, "--arms", "random_cs_1x", "--out", str(tmp_path)])
    assert resumed == [mark]
    forced = rl_baseline.main([*TINY, "--arms", "random_cs_1x", "--out", str(tmp_path),
                               "--force"])
    assert forced[0]["wall_time_s"] > 0 and _untimed(forced[0]) == by_arm["random_cs_1x"]


@pytest.mark.parametrize("argv", [["--arms", "sac_cs_1x"], ["--seeds", "0"],
                                  ["--n-envs", "0"]])
def test_bad_arguments_are_refused(argv):
    with pytest.raises(SystemExit):
        rl_baseline.parse_args(argv)


@pytest.mark.parametrize("obs", ["cs", "pattern"])
def test_sb3_adapter_steps_the_vector_env_with_sb3_time_limits(obs):
    arm = rl_baseline.Arm("ppo", obs)
    venv = rl_baseline.sb3_vector_env(arm, 3, episode_steps=4)
    venv.seed(6)
    first = venv.reset()
    assert first.shape == (3, *venv.observation_space.shape)
    for k in range(1, 9):
        venv.step_async(np.tile(np.float32([0.0, 1.0]), (3, 1)))  # straight ahead
        obs_k, rewards, dones, infos = venv.step_wait()
        assert rewards.shape == (3,) and len(infos) == 3
        assert dones.tolist() == [k % 4 == 0] * 3
        if k % 4 == 0:  # same-step reset: the start again (layout start pose, no action)
            assert all(i["TimeLimit.truncated"] for i in infos)
            assert np.array_equal(obs_k, first)
            assert not np.array_equal(infos[0]["terminal_observation"], first[0])
    # robot k is seeded 6 + k, as the single env with that seed
    single = rl_baseline.make_env("training", arm, 10)
    assert np.array_equal(single.reset(seed=7)[0], first[1])


def test_the_table_cell_gives_the_iqm_of_rliable_with_its_interval():
    x = [1, 2, 3, 4, 5, 6, 7, 100]
    text = stats.ms_iqm(x)  # the middle half: 3, 4, 5, 6
    q, lo, hi = (float(v) for v in text.split("IQM ")[1].replace("[", "").replace("]", "")
                 .replace(",", "").split())
    assert q == pytest.approx(4.5) and lo <= q <= hi
    assert text.startswith("16 ± ") and stats.ms_iqm(x) == text  # seeded: the same interval


@pytest.mark.parametrize("n,d", [(5, 1.68), (10, 0.996), (30, 0.529)])
def test_detectable_effect_is_the_paired_t_tests_80_percent_power_point(n, d):
    assert stats.detectable_effect(n) == pytest.approx(d, abs=2e-3)
    assert stats.detectable_effect(2) == float("inf")


def test_a_ppo_run_without_its_sampled_evaluation_gets_it_from_its_model(tiny_runs, tmp_path):
    import shutil

    out, summaries = tiny_runs
    (ppo,) = [s for s in summaries if s["arm"] == "ppo_cs_1x"]
    shutil.copytree(out / "runs" / "ppo_cs_1x_seed0", tmp_path / "runs" / "ppo_cs_1x_seed0")
    path = tmp_path / "runs" / "ppo_cs_1x_seed0" / "summary.json"
    path.write_text(json.dumps({k: v for k, v in ppo.items() if k != "sampled"}))
    (again,) = rl_baseline.main([*TINY, "--arms", "ppo_cs_1x", "--out", str(tmp_path)])
    assert again["sampled"] == ppo["sampled"]  # the same numbers as in the run itself
    assert json.loads(path.read_text()) == again
    assert any("sampled actions" in line for line in rl_baseline.table([again]))
