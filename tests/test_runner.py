"""Frozen robots on a suite in one lockstep batch: the same bits alone as in the batch, common
random numbers, nothing learns."""

from __future__ import annotations

import pytest
import torch
from conftest import TINY, compose_config

from neffer import Entrant, Experiment, run_suite
from neffer.config import build
from neffer.evaluation.trained import evaluate_experiment, experiment_entrants, frozen_agents
from neffer.evaluation.trained import suite_episodes as episodes_of


@pytest.fixture(scope="module")
def trained():
    parts = build(compose_config(*TINY, "seed=[0,1]", "eval.starts=2", "eval.iterations=60",
                                 "protocol.prune_lowest=1"))
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=parts.seeds,
                     protocol=parts.protocol)
    exp.run(progress_bar=False)
    return parts, exp, episodes_of(parts)


def test_every_robot_of_the_run_meets_every_episode(trained):
    parts, exp, eps = trained
    ev = evaluate_experiment(parts, exp.agent, exp.progress.pruned, exp.seeds, exp.groups, eps)
    assert len(ev.records) == 6 * len(eps)
    seen = {(r["agent"], r["seed"], r["layout"], r["start"]) for r in ev.records}
    assert len(seen) == len(ev.records)
    assert {r["agent"] for r in ev.records} == {"learner", "control", "designed"}
    for r in ev.records:
        assert r["iterations"] == 60 and 0 <= r["targets"] <= 60 and r["cells_visited"] >= 1
        assert r["targets_per_1000"] == pytest.approx(1000 * r["targets"] / 60)
    assert ev.paths  # the first seed's robots on the first episode of some levels


@pytest.mark.parametrize("which", [0, 3, 5])
def test_an_episode_alone_gives_the_same_bits_as_in_the_batch(trained, which):
    parts, exp, eps = trained
    entrants = experiment_entrants(exp.seeds, exp.groups)
    make = frozen_agents(parts, exp.agent.net)
    batch = run_suite(make, entrants, eps, parts.world, trained=exp.agent,
                      pruned=exp.progress.pruned, keep_paths=lambda i, ep: True)
    e = len(eps) - 1 - which
    alone = run_suite(make, [entrants[which]], [eps[e]], parts.world, trained=exp.agent,
                      pruned=exp.progress.pruned, keep_paths=lambda i, ep: True)
    assert alone.records[0] == batch.records[which * len(eps) + e]
    assert (alone.paths[(0, 0)] == batch.paths[(which, e)]).all()


@pytest.mark.parametrize("policy", ["motor_map", "scripted"])
def test_the_robots_that_read_no_pattern_run_as_in_one_settling_batch(trained, policy):
    """The control, the designed robot (and a learner acting by the scripted prior) run in a
    batch of their own that settles nothing: every record and path is the one-batch run's."""
    parts, exp, eps = trained
    entrants = experiment_entrants(exp.seeds, exp.groups, policy)
    make = frozen_agents(parts, exp.agent.net)
    if policy == "scripted":  # the agent of the scripted arm has the policy by that name
        import dataclasses

        nav = dataclasses.replace(parts.navigation, policy="scripted")
        make = frozen_agents(dataclasses.replace(parts, navigation=nav), exp.agent.net)
    runs = [run_suite(make, entrants, eps, parts.world, trained=exp.agent,
                      pruned=exp.progress.pruned, keep_paths=lambda i, ep: True,
                      settle_all=every) for every in (False, True)]
    assert runs[0].records == runs[1].records
    assert runs[0].paths.keys() == runs[1].paths.keys()
    assert all((runs[0].paths[k] == runs[1].paths[k]).all() for k in runs[0].paths)
    assert {r["agent"] for r in runs[0].records} == {"learner", "control", "designed"}


def test_nothing_learns_and_the_trained_robots_are_untouched(trained):
    parts, exp, eps = trained
    before = {k: v.clone() for k, v in exp.agent.motor_map.state_dict().items()}
    m = exp.agent.reward.m.clone()
    evaluate_experiment(parts, exp.agent, exp.progress.pruned, exp.seeds, exp.groups, eps[:2])
    assert all(torch.equal(v, exp.agent.motor_map.state_dict()[k]) for k, v in before.items())
    assert torch.equal(m, exp.agent.reward.m)


def test_a_seeds_robots_share_their_streams_on_an_episode(trained):
    # common random numbers: the control and the designed robot of a seed draw what the
    # learner draws; another seed draws otherwise
    from neffer.evaluation import stream_seed

    _, exp, eps = trained
    assert stream_seed(0, eps[0]) == stream_seed(0, eps[0])
    assert len({stream_seed(s, e) for s in (0, 1) for e in eps}) == 2 * len(eps)


@pytest.mark.parametrize("entrant, match", [
    (Entrant("rl", 0, 0, "ppo"), "acts by policy 'ppo'"),
    (Entrant("learner", 0, 6, "motor_map"), r"names row 6; the trained robots are rows 0..5"),
])
def test_an_entrant_the_agent_cannot_run_is_refused(trained, entrant, match):
    parts, exp, eps = trained
    with pytest.raises(ValueError, match=match):
        run_suite(frozen_agents(parts, exp.agent.net), [entrant], eps[:1], parts.world,
                  trained=exp.agent)


@pytest.mark.parametrize("cls", ["MotorMap", "RewardFunction"])
def test_the_learners_name_every_per_robot_entry_of_their_state(cls):
    # what the evaluation replicates over a robot's episodes: exactly the entries whose shape
    # follows the batch
    import neffer

    learner = getattr(neffer, cls)
    one, two = learner(batch_size=1).state_dict(), learner(batch_size=2).state_dict()
    assert sorted(learner.PER_ROBOT) == sorted(k for k in one if one[k].shape != two[k].shape)
