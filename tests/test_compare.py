"""The comparison script (make compare) on a tiny multirun: 2 seeds x the three arms through the
joblib launcher, aggregated into the doc's tables and figures."""

from __future__ import annotations

import importlib.util
import json

import pytest
from conftest import load_experiment

compare = load_experiment("compare")

TINY = ["protocol.phase1_rf_updates=3", "protocol.phase1_max_iterations=200",
        "protocol.phase2_iterations=150", "protocol.eval_iterations=20",
        "protocol.checkpoint_every=100", "cnn.tuning.every=10", "cnn.tuning.min_samples=16",
        "cnn.blackbox.segment=20", "eval=none"]


@pytest.mark.skipif(importlib.util.find_spec("hydra_plugins.hydra_joblib_launcher") is None,
                    reason="hydra-joblib-launcher is not installed: pip install 'neffer[study]'")
def test_compare_runs_the_arms_and_writes_the_doc(tmp_path):
    doc = tmp_path / "docs" / "comparison.md"
    doc.parent.mkdir()
    doc.write_text("old\n<!-- discussion -->\nkept by hand\n")
    compare.main(["--seeds", "2", "--jobs", "2", "--out", str(tmp_path / "out"), "--doc",
                  str(doc), "--rl-out", str(tmp_path / "no_rl"), *TINY])
    arms = compare.load_runs(tmp_path / "out")
    assert {a: [r["seed"] for r in runs] for a, runs in arms.items()} == \
        {a: [1000, 1001] for a in ("handset", "tuned", "tuned_readout", "blackbox")}
    assert all(r["templates"]["feature"] == "tanh" for runs in arms.values() for r in runs)
    text = doc.read_text()
    for head in ("## Frozen evaluation", "## What the seeds can detect", "## Final RF weights",
                 "## What tuning did"):
        assert head in text
    assert "| heldout_hard | collisions |" in text and "tuned − handset" in text
    assert "80% power for an effect of inf sd" in text  # 2 seeds: no finite effect
    assert text.endswith("<!-- discussion -->\nkept by hand\n")
    for name in ("comparison_curves.png", "comparison_points.png"):
        assert (doc.parent / "figures" / name).stat().st_size > 5000
    assert "## Standard RL" not in text  # no RL runs yet
    # the doc regenerates from the runs alone, with the RL baseline's runs where there are any
    ev = {"iterations": 20, "targets_per_1000": 0.0, "collisions_per_1000": 50.0}
    for arm, seed in (("ppo_cs_1x", 0), ("ppo_cs_1x", 1), ("random_cs_1x", 0),
                      ("dqn_cs_10x_random_layouts", 0)):
        run = tmp_path / "rl" / "runs" / f"{arm}_seed{seed}"
        run.mkdir(parents=True)
        algo, budget = arm.split("_")[0], 10 if "10x" in arm else 1
        (run / "summary.json").write_text(json.dumps({
            "arm": arm, "algo": algo, "obs": "cs", "budget": budget,
            "layouts": "random" if "random_layouts" in arm else "fixed", "seed": seed,
            "n_envs": 8, "train_steps": 0 if algo == "random" else 300 * budget,
            "wall_time_s": 1.0, "curve": [[100, 0.0, 10.0], [300, 0.0, 5.0]],
            **{f"eval_{a}": ev for a in ("training", "heldout_easy", "heldout_hard")}}))
    compare.main(["--doc-only", "--out", str(tmp_path / "out"), "--doc", str(doc),
                  "--rl-out", str(tmp_path / "rl")])
    text = doc.read_text()
    assert "## Frozen evaluation" in text and "## Standard RL on the same task" in text
    assert "| PPO, cs obs, 1x budget, trained on training arena | 2 |" in text
    assert "| DQN, cs obs, 10x budget, trained on random layouts | 1 |" in text
    assert "| reflex-only control | 2 |" in text and "| random policy | 1 |" in text
    assert "| hand-designed controller | 2 |" in text
    assert "| 0 ± 0; IQM 0 [0, 0] | 50 ± 0; IQM 50 [50, 50] |" in text
    assert (doc.parent / "figures" / "comparison_rl_curves.png").stat().st_size > 5000
