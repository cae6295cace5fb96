"""python -m neffer.evaluate: a finished run's robots, brought back from its directory, on any
suite."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import TINY, compose_config

from neffer.app import run_experiment
from neffer.evaluate import main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = compose_config(*TINY, "seed=[0,1]")
    (out / ".hydra").mkdir()
    (out / ".hydra" / "config.yaml").write_text(__import__("omegaconf").OmegaConf.to_yaml(cfg))
    run_experiment(cfg, out, progress_bar=False)
    return out


def test_the_runs_own_suite_gives_back_what_the_run_wrote(run_dir, tmp_path):
    written = json.loads((run_dir / "evaluation.json").read_text())
    again = main([str(run_dir), "--out", str(tmp_path), "--no-progress"])
    assert again["records"] == written["records"]  # the robots from the checkpoint: same bits
    assert (tmp_path / "evaluation.json").exists() and (tmp_path / "evaluation_paths.png").exists()


def test_another_suite_evaluates_every_robot_on_its_episodes(run_dir, tmp_path, capsys):
    rep = main([str(run_dir), "eval=heldout", "eval.starts=2", "eval.iterations=25",
                "--out", str(tmp_path), "--no-progress"])
    assert rep["suite"]["name"] == "heldout" and len(rep["episodes"]) == 6
    assert len(rep["records"]) == 6 * 6  # 2 seeds x 3 robots x 6 episodes
    keys = {"agent", "seed", "layout", "start", "targets_per_1000", "collisions_per_1000",
            "cells_visited", "targets_score", "collision_ratio"}
    assert all(keys <= set(r) for r in rep["records"])
    printed = capsys.readouterr().out
    assert "suite heldout, 6 episodes x 6 robots" in printed and "verdict" in printed
    saved = json.loads((tmp_path / "evaluation.json").read_text())
    assert saved["by_level"].keys() == {"training", "heldout_easy", "heldout_hard"}


@pytest.mark.parametrize("prune", [[], ["protocol.prune_lowest=2"]])
def test_a_run_that_trained_only_its_learner_is_scored_against_the_same_references(
        run_dir, tmp_path, prune):
    """The control and the designed robot read nothing a run learns: a run that did not train
    them gets them on its suite all the same (reading every CS), the same bits as a run that
    trained them."""
    cfg = compose_config(*TINY, "seed=[0,1]", "protocol.control=false",
                         "protocol.designed=false", *prune)
    summary = run_experiment(cfg, tmp_path, progress_bar=False)
    alone = json.loads((tmp_path / "evaluation.json").read_text())
    full = json.loads((run_dir / "evaluation.json").read_text())

    def refs(rep):
        return [r for r in rep["records"] if r["agent"] in ("control", "designed")]

    assert refs(alone) and refs(alone) == refs(full)
    assert {r["agent"] for r in alone["records"]} == {"learner", "control", "designed"}
    if prune:
        assert all(len(r["pruned"]) == 2 for r in summary["runs"])
    else:  # the same learner too: only the robots beside it differ
        assert [r for r in alone["records"] if r["agent"] == "learner"] == \
            [r for r in full["records"] if r["agent"] == "learner"]


@pytest.mark.parametrize("args, says", [
    (["nowhere"], "no such run directory"),
    (["{run}", "protocol.phase2_iterations=5"], "only the eval group can be overridden"),
    (["{run}", "eval=nosuch"], "nosuch"),
    (["{run}", "eval=none"], "the suite has no episodes"),
])
def test_bad_arguments_exit_2_naming_them(run_dir, tmp_path, args, says):
    args = [a.format(run=run_dir) for a in args]
    done = subprocess.run([sys.executable, "-m", "neffer.evaluate", *args, "--out",
                           str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert says in done.stderr and "Traceback" not in done.stderr
