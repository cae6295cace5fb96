"""The template bank (robots perceiving with templates of their own) and the CMA-ES search of
``cnn=evolved`` (``neffer.evolution``)."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest
import torch

from neffer.config import ConfigError, build
from neffer.evolution import STATE, Evolution, EvolutionConfig
from neffer.perception import (
    DEFAULT_TURING,
    RDCNN,
    TemplateBank,
    TemplateError,
    turing_analysis,
)
from neffer.perception.settle import settle
from neffer.perception.turing import random_region_scalars
from neffer.protocol import Experiment

TINY_SEARCH = ("cnn=evolved", "cnn.evolution.popsize=4", "cnn.evolution.generations=2",
               "cnn.evolution.seeds=2", "cnn.evolution.iterations=40",
               "cnn.evolution.layouts=1", "cnn.evolution.validation_layouts=1")


def _random_nets(k: int, seed: int = 0) -> list[RDCNN]:
    g = torch.Generator().manual_seed(seed)
    return [RDCNN.from_turing(*random_region_scalars(DEFAULT_TURING.tensor(), g).tolist())
            for _ in range(k)]


# ------------------------------------------------------------------------------ the bank
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("with_drive", [False, True])
def test_bank_settles_each_robot_with_its_own_templates(dtype, with_drive):
    nets = [n.to(dtype) for n in _random_nets(3)]
    index = torch.tensor([2, 0, 0, 1, 2, 1, 0])
    g = torch.Generator().manual_seed(1)
    x0 = (torch.rand(7, 2, 5, 5, generator=g) * 2 - 1).to(dtype)
    drive = (0.1 * torch.randn(7, 2, 5, 5, generator=g)).to(dtype) if with_drive else None
    with torch.inference_mode():
        got = settle(TemplateBank(nets, index), x0, drive=drive)
        for b in range(7):
            one = settle(nets[int(index[b])], x0[b:b + 1],
                         drive=None if drive is None else drive[b:b + 1])
            assert torch.equal(got.state[b], one.state[0])
            assert torch.equal(got.time[b], one.time[0])
            assert bool(got.converged[b]) == bool(one.converged[0])


def test_bank_select_reindexes_the_same_nets():
    nets = _random_nets(2)
    bank = TemplateBank(nets, torch.tensor([0, 1, 1]))
    sub = bank.select(torch.tensor([2, 2, 0, 1]))
    assert sub.index.tolist() == [1, 1, 0, 1]
    assert sub.nets[0] is nets[0] and sub.net_of(2) is nets[0]
    assert [rows.tolist() for _, rows in sub.groups()] == [[2], [0, 1, 3]]


@pytest.mark.parametrize(("nets", "index", "match"), [
    ([], [0], "non-empty list of RDCNNs"),
    ([RDCNN(size=5), RDCNN(size=6)], [0, 1], "one grid size"),
    ([RDCNN()], [0, 1], r"lie in 0\.\.0"),
    ([RDCNN()], [[0]], "1-D integer"),
    ([RDCNN()], [0.0], "1-D integer"),
])
def test_bank_refuses_bad_input(nets, index, match):
    with pytest.raises(TemplateError, match=match):
        TemplateBank(nets, torch.tensor(index))


def test_bank_refuses_a_batch_of_another_size():
    bank = TemplateBank([RDCNN()], torch.zeros(3, dtype=torch.int64))
    with pytest.raises(ValueError, match="indexes 3 robots"):
        settle(bank, torch.zeros(2, 2, 5, 5))


def test_a_bank_of_one_net_runs_the_experiment_bit_for_bit(tiny_cfg):
    """Robots given the same templates through a bank learn exactly as with the net."""
    parts = build(tiny_cfg("seed=[0,1]", "protocol.eval_iterations=0"))
    runs = {}
    for name, net in (("net", parts.net), ("bank", TemplateBank(
            [parts.net, RDCNN.from_turing(*DEFAULT_TURING.tensor().tolist())],
            torch.zeros(6, dtype=torch.int64)))):
        p = dataclasses.replace(parts, net=net)
        exp = Experiment(make_agent=p.make_agent, world_config=p.world, layout=p.layout,
                         eval_layouts={}, seeds=p.seeds, protocol=p.protocol)
        exp.run(progress_bar=False)
        runs[name] = exp.agent
    assert torch.equal(runs["net"].reward.m, runs["bank"].reward.m)
    assert torch.equal(runs["net"].motor_map.w_out, runs["bank"].motor_map.w_out)


def test_learners_of_one_stream_meet_the_same_random_numbers(tiny_cfg):
    """Common random numbers: two learners labelled apart but of one stream, with the same
    templates, learn the same; a third of another stream does not."""
    parts = build(tiny_cfg("protocol.eval_iterations=0", "protocol.control=false",
                           "protocol.designed=false"))
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts={}, seeds=[0, 1, 2], streams=[7, 7, 8],
                     protocol=parts.protocol)
    exp.run(progress_bar=False)
    m = exp.agent.reward.m
    assert torch.equal(m[0], m[1]) and not torch.equal(m[0], m[2])
    with pytest.raises(ValueError, match="streams: one per seed"):
        Experiment(make_agent=parts.make_agent, world_config=parts.world, layout=parts.layout,
                   eval_layouts={}, seeds=[0, 1], streams=[7], protocol=parts.protocol)


# ---------------------------------------------------------------------------- the search
@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """One tiny search, run in its folder."""
    from conftest import TINY

    from neffer.config import compose_config

    parts = build(compose_config(*TINY, *TINY_SEARCH))
    run_dir = tmp_path_factory.mktemp("search")
    result = Evolution(parts, parts.evolution, seed=3, run_dir=run_dir).run()
    return parts, run_dir, result


def test_search_scores_every_candidate_and_selects_on_validation(searched):
    parts, _, result = searched
    cfg = parts.evolution
    assert len(result.candidates) == cfg.popsize * cfg.generations + 1  # and the hand-set
    start = [c for c in result.candidates if c["index"] == "handset"]
    assert len(start) == 1 and start[0]["scalars"] == pytest.approx(
        DEFAULT_TURING.tensor().tolist(), rel=1e-5)
    for c in result.candidates:  # the region keeps every candidate Turing
        assert turing_analysis(*c["scalars"], size=parts.net.size).ok
        assert -1.0 < c["validation"] < 2.0 and c["fitness"] > -2.0
    best = [c for c in result.candidates if c["best_of_generation"]]
    assert len(best) == cfg.generations
    for c in best:
        assert c["fitness"] == max(o["fitness"] for o in result.candidates
                                   if o["generation"] == c["generation"])
    assert result.selected == max(best, key=lambda c: c["validation"])
    assert result.scalars == result.selected["scalars"]
    train_robots = (cfg.popsize * cfg.generations + 1) * cfg.seeds
    assert result.robot_iterations > train_robots * parts.protocol.phase2_iterations


def test_search_is_reproducible_and_resumes_bit_for_bit(searched, tmp_path):
    parts, _, result = searched

    class Stop(Exception):
        pass

    def stop_after_first(line: str) -> None:
        raise Stop(line)

    with pytest.raises(Stop):
        Evolution(parts, parts.evolution, seed=3, run_dir=tmp_path,
                  report=stop_after_first).run()
    with open(tmp_path / STATE, "rb") as fh:
        assert pickle.load(fh)["generation"] == 1
    resumed = Evolution(parts, parts.evolution, seed=3, run_dir=tmp_path).run(resume=True)
    assert resumed.candidates == result.candidates
    other = dataclasses.replace(parts.evolution, sigma=0.5)
    with pytest.raises(ValueError, match="other options"):
        Evolution(parts, other, seed=3, run_dir=tmp_path).run(resume=True)


def test_a_generation_scores_the_same_whatever_the_runs_seeds(searched):
    """The generation's batch is its candidates' robots, however many seeds the run that
    searches has (a run of 12 seeds against a search of 2 x 2 + 2 robots)."""
    from conftest import TINY

    from neffer.config import compose_config

    parts, _, _ = searched
    many = build(compose_config(*TINY, *TINY_SEARCH, f"seed=[{','.join(map(str, range(12)))}]"))
    thetas = [np.zeros(5), np.full(5, 0.3)]
    scored = [Evolution(p, p.evolution, seed=3).score_generation(thetas)[0]
              for p in (parts, many)]
    assert scored[0] == scored[1]


def test_evolved_run_learns_with_the_selected_templates(tmp_path):
    """``python -m neffer cnn=evolved``: the search, then the run's seeds in lockstep with
    what it selected; the finished run loads back with those templates."""
    from conftest import TINY, neffer_here

    from neffer.evaluation import load_run
    from neffer.tuning import load_templates

    done = neffer_here(*TINY, *TINY_SEARCH, "seed=[0,1]", "figures=false",
                       f"hydra.run.dir={tmp_path}")
    assert done.returncode == 0, done.stderr
    assert "evolution: generation 2/2: best fitness" in done.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    chosen = json.loads((tmp_path / "evolution.json").read_text())["selected"]
    assert summary["templates"]["source"] == "evolved"
    assert summary["tuning"]["method"] == "evolved"
    for k in ("mu", "eps", "s", "d1", "d2"):
        assert summary["templates"]["turing"][k] == pytest.approx(chosen[k], rel=1e-5)
    assert [r["seed"] for r in summary["runs"]] == [0, 1]
    assert (tmp_path / "evaluation.json").is_file()
    run = load_run(tmp_path)
    assert torch.equal(run.agent.net.A, load_templates(tmp_path / "templates.pt").A)
    again = neffer_here(f"resume={tmp_path}")  # finished: nothing to resume
    assert again.returncode == 0 and "has finished" in again.stdout


@pytest.mark.parametrize(("override", "match"), [
    ("cnn.evolution.popsize=3", r"cnn\.evolution: EvolutionConfig\.popsize must be an int"),
    ("cnn.evolution.first_seed=5", r"EvolutionConfig\.first_seed must be an int"),
    ("cnn.evolution.sigma=0", r"EvolutionConfig\.sigma"),
    ("cnn.evolution.first_stream=1", r"the run's seeds \[1\] are streams of the search"),
    ("cnn.evolution.first_seed=2147483648", "meet the evaluation suite's"),
])
def test_evolved_config_refuses_bad_values(tiny_cfg, override, match):
    with pytest.raises(ConfigError, match=match):
        build(tiny_cfg("cnn=evolved", "seed=[0,1]", override))


def test_evolution_config_defaults_are_the_documented_search():
    cfg = EvolutionConfig()
    train, validation = cfg.suites()
    assert (cfg.popsize, cfg.generations, cfg.seeds) == (8, 6, 2)
    assert train.first_seed != validation.first_seed and not train.arenas
