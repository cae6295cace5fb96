"""The hand-designed controller: its rules on readings, and what it does in the arena."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch

from neffer import DesignedController, Loop, Modes, Reflexes, RobotRNG, WorldBatch, load_arena
from neffer.loop import Agent

INF = math.inf
NONE7 = [INF] * 7


def _reading(dist, t_dist=INF, t_or=INF):
    return SimpleNamespace(distance=torch.tensor([dist], dtype=torch.float64),
                           target_distance=torch.tensor([t_dist], dtype=torch.float64),
                           target_orientation=torch.tensor([t_or], dtype=torch.float64))


def _with(**near):
    d = list(NONE7)
    for name, v in near.items():
        d[("F", "FL", "FR", "L", "R", "BL", "BR").index(name)] = v
    return d


@pytest.mark.parametrize("dist, want", [
    (NONE7, (0.0, 8.0)),                       # nothing: explore
    (_with(FL=10.0), (-30.0, 8.0)),            # near on the left: veer right
    (_with(FR=10.0), (30.0, 8.0)),             # near on the right: veer left
    (_with(F=10.0, L=20.0), (-30.0, 0.0)),     # dead ahead, wall on the left: turn right
    (_with(F=10.0, R=20.0), (30.0, 0.0)),      # dead ahead, wall on the right: turn left
    (_with(FL=50.0), (0.0, 8.0)),              # beyond veer_range: explore
])
def test_obstacle_rules(dist, want):
    action = DesignedController()(_reading(dist))
    assert action.tolist() == [list(want)]


@pytest.mark.parametrize("t_or, want", [(10.0, (10.0, 8.0)), (-100.0, (-30.0, 0.0)),
                                        (60.0, (30.0, 8.0))])
def test_steers_to_a_sensed_target(t_or, want):
    assert DesignedController()(_reading(NONE7, 80.0, t_or)).tolist() == [list(want)]


def test_a_target_nearer_than_the_obstacle_wins():
    c = DesignedController()
    assert c(_reading(_with(FL=20.0), 15.0, 5.0)).tolist() == [[5.0, 8.0]]
    assert c(_reading(_with(FL=10.0), 15.0, 5.0)).tolist() == [[-30.0, 8.0]]


def test_bad_values_and_shapes_are_refused():
    with pytest.raises(ValueError, match="DesignedController.veer_range"):
        DesignedController(veer_range=0.0)
    with pytest.raises(ValueError, match="distance must have shape"):
        DesignedController()(SimpleNamespace(distance=torch.zeros(2, 5),
                                              target_distance=torch.zeros(2),
                                              target_orientation=torch.zeros(2)))


def test_in_the_arena_it_collides_less_and_finds_more_than_the_reflexes_alone():
    reflexes = Reflexes(turn_noise=30.0, approach_gain=0.5)
    counts = {}
    for designed in (False, True):
        loop = Loop(WorldBatch(load_arena("training"), batch_size=2), Agent(
            reflexes, designed=DesignedController()), RobotRNG([0, 1]))
        modes = Modes.fill(2, policy=0 if designed else -1)
        col = found = 0
        for _ in range(1500):
            it = loop.step(modes)
            col += int(it.collision.sum())
            found += int(it.found.sum())
        counts[designed] = (col, found)
    assert counts[True][0] < counts[False][0] / 4
    assert counts[True][1] > counts[False][1]


def test_the_wander_turns_only_when_exploring_and_within_its_range():
    c = DesignedController(wander=15.0)
    noise = torch.tensor([0.0, 0.5, 0.999], dtype=torch.float64)
    reading = SimpleNamespace(distance=torch.full((3, 7), INF, dtype=torch.float64),
                              target_distance=torch.full((3,), INF, dtype=torch.float64),
                              target_orientation=torch.full((3,), INF, dtype=torch.float64))
    turn = c(reading, noise)[:, 0]
    assert turn[0] == -15.0 and turn[1] == 0.0 and 14.9 < turn[2] < 15.0
    near = _reading(_with(FL=10.0))
    assert c(near, torch.tensor([0.9])).tolist() == [[-30.0, 8.0]]  # a veer does not wander
