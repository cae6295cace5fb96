"""The tuners of a lockstep run (``neffer.tuning.TunerBank``): several tuned (or random) seeds
in one batch run as each seed runs alone, resume bit for bit, and load back for the suite."""

from __future__ import annotations

import json

import pytest
import torch
from conftest import TINY, neffer_here

import neffer.loop as loop_module
from neffer import TemplateBank, TunerBank, load_run
from neffer.app import run_experiment, strip_timing
from neffer.config import build, compose_config
from neffer.protocol import Experiment, Interrupted
from neffer.tuning import load_templates

SEEDS = (7, 8)
ARM = ("cnn.tuning.every=10", "cnn.tuning.min_samples=16", "cnn.blackbox.segment=20",
       "protocol.control=false", "figures=false", "eval=light", *TINY)


def _counts(run_dir, seed):
    """The seed's raw episode counts on the suite (its learner and references)."""
    records = json.loads((run_dir / "evaluation.json").read_text())["records"]
    return [(r["agent"], r["layout"], r["start"], r["targets"], r["collisions"],
             r["cells_visited"]) for r in records if r["seed"] == seed]


@pytest.mark.parametrize("arm", ["tuned", "tuned_probe", "blackbox", "random_turing"])
def test_lockstep_seeds_tune_learn_and_score_as_each_seed_alone(arm, tmp_path):
    both = run_experiment(compose_config(f"cnn={arm}", f"seed=[{SEEDS[0]},{SEEDS[1]}]", *ARM),
                          tmp_path / "both", progress_bar=False)
    assert both["templates"]["per_seed"] is True
    for i, seed in enumerate(SEEDS):
        alone = run_experiment(compose_config(f"cnn={arm}", f"seed={seed}", *ARM),
                               tmp_path / f"alone{seed}", progress_bar=False)
        run = strip_timing(both["runs"][i])
        own_templates, own_tuning = run.pop("templates"), run.pop("tuning", None)
        assert run == strip_timing(alone["runs"][0])
        assert own_templates == alone["templates"]
        assert own_tuning == (strip_timing(alone["tuning"]) if "tuning" in alone else None)
        assert _counts(tmp_path / "both", seed) == _counts(tmp_path / f"alone{seed}", seed)
        if arm != "random_turing":  # each seed's tuned templates, saved on their own
            mine = load_templates(tmp_path / "both" / "templates" / f"seed{seed}.pt")
            solo = load_templates(tmp_path / f"alone{seed}" / "templates.pt")
            assert torch.equal(mine.A, solo.A) and torch.equal(mine.z, solo.z)
    first, second = (t["turing"] for t in (r["templates"] for r in both["runs"]))
    assert first != second  # two seeds, two template sets


def test_a_lockstep_tuned_run_loads_back_with_each_seeds_templates(tmp_path):
    done = neffer_here("cnn=tuned", "seed=[7,8]", *ARM, f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr
    trained = load_run(tmp_path)
    assert isinstance(trained.agent.net, TemplateBank)
    for i, seed in enumerate(SEEDS):
        saved = load_templates(tmp_path / "templates" / f"seed{seed}.pt")
        assert torch.equal(trained.agent.net.net_of(i).A, saved.A)
    (tmp_path / "templates" / "seed8.pt").unlink()
    with pytest.raises(FileNotFoundError, match="seed8.pt"):
        load_run(tmp_path)


def _experiment(parts, run_dir):
    return Experiment(make_agent=parts.make_agent, world_config=parts.world,
                      layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=parts.seeds,
                      protocol=parts.protocol, run_dir=run_dir, fingerprint={"a": 1})


@pytest.mark.parametrize("arm", ["tuned", "blackbox"])
def test_an_interrupted_lockstep_tuned_run_resumes_bit_for_bit(arm, tmp_path, monkeypatch):
    parts = build(compose_config(f"cnn={arm}", "seed=[7,8]", *ARM))
    ref = _experiment(parts, tmp_path / "ref")
    reference = ref.run(progress_bar=False)
    step, calls = loop_module.Loop.step, {"n": 0}
    exp = _experiment(parts, tmp_path / "run")

    def counting(self, modes=None):
        calls["n"] += 1
        if calls["n"] == 260:  # in phase 2, the tuners part way
            exp._on_signal(2, None)
        return step(self, modes)

    monkeypatch.setattr(loop_module.Loop, "step", counting)
    with pytest.raises(Interrupted):
        exp.run(progress_bar=False)
    monkeypatch.setattr(loop_module.Loop, "step", step)
    resumed = _experiment(parts, tmp_path / "run")
    assert strip_timing(resumed.run(resume=True, progress_bar=False)) == strip_timing(reference)
    for a, b in zip(resumed.agent.tuner.tuners, ref.agent.tuner.tuners, strict=True):
        assert torch.equal(a.net.A, b.net.A) and a.log == b.log


def test_the_bank_refuses_tuners_out_of_order_and_a_checkpoint_of_another_size():
    parts = build(compose_config("cnn=tuned", "seed=[7,8]", *ARM))
    bank = parts.make_agent(2).tuner
    with pytest.raises(ValueError, match="tuner i must tune robot i"):
        TunerBank(bank.tuners[::-1], [0, 1])
    with pytest.raises(ValueError, match="holds 1 tuners, this bank 2"):
        bank.restore({"tuners": bank.checkpoint()["tuners"][:1]})
