"""neffer.watch: a finished run's frozen learner beside its control, and its animation."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from neffer.app import run_experiment
from neffer.watch import main, play


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    from conftest import TINY, compose_config
    from omegaconf import OmegaConf

    run_dir = tmp_path_factory.mktemp("run")
    cfg = compose_config(*TINY, "seed=[3,4]", "eval=none")
    run_experiment(cfg, run_dir, progress_bar=False)
    (run_dir / ".hydra").mkdir()  # as the CLI writes it: load_run reads the run's config
    (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    return run_dir


def test_play_runs_the_frozen_learner_beside_its_control(finished_run):
    a = play(finished_run, seed=4, iterations=60)
    b = play(finished_run, seed=4, iterations=60)
    assert a.poses.shape == (60, 2, 3) and a.pattern.shape[0] == 60
    assert np.array_equal(a.poses, b.poses)  # frozen and seeded: the same film twice
    assert (a.winner >= 0).any() or a.reflex.all() or (a.winner == -1).all()
    # the same start and stream: the two robots part only where the learner's map acts
    acted = np.flatnonzero(a.winner >= 0)
    first = acted[0] if len(acted) else len(a.winner)
    assert np.array_equal(a.poses[:first, 0], a.poses[:first, 1])


def test_the_cli_writes_an_animation_and_refuses_a_seed_the_run_has_not(finished_run,
                                                                        tmp_path, capsys):
    out = main([str(finished_run), "arena=heldout_hard", "--iterations", "20", "--every",
                "5", "--out", str(tmp_path / "w.gif")])
    assert Image.open(out).n_frames == 4
    with pytest.raises(SystemExit) as err:
        main([str(finished_run), "--seed", "9", "--iterations", "5"])
    assert err.value.code == 2 and "seed 9 is not one of the run's seeds [3, 4]" in \
        capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nosuch")])
    assert "no such run directory" in capsys.readouterr().err
