"""Where and how the navigator's motor map acts, and the sided afferent map."""

from __future__ import annotations

import pytest
import torch
from conftest import compose_config

from neffer import CS_NAMES, Loop, Modes, Navigation, RobotRNG, WorldBatch, afferent_map
from neffer.config import build
from neffer.reflexes import US_NONE

T = CS_NAMES.index("T")


def _loop(*overrides: str, batch: int = 2):
    parts = build(compose_config(*overrides))
    agent = parts.make_agent(batch)
    rng = RobotRNG(list(range(batch)))
    agent.reward.reset_parameters(uniform=rng.uniform(9))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    return parts, Loop(world, agent, rng)


@pytest.mark.parametrize("field, value", [("map_acts", "near"), ("afferent", "left"),
                                          ("turn_only", "yes"), ("near_range", 0.0),
                                          ("near_range", 2000.0)])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"Navigation.{field}"):
        Navigation(**{field: value})


def test_the_configs_are_the_paper_and_the_target_navigator():
    assert Navigation.paper() == Navigation(map_acts="free", turn_only=False,
                                            afferent="symmetric") == Navigation()
    assert Navigation.target() == Navigation(map_acts="target", turn_only=True, afferent="sided")
    assert build(compose_config()).navigation == Navigation.target()  # the experiment's
    assert build(compose_config("navigation=paper")).navigation == Navigation.paper()


@pytest.mark.parametrize("navigation", ["target", "paper"])
def test_the_map_acts_where_the_navigation_says(navigation):
    parts, loop = _loop(f"navigation={navigation}")
    modes = Modes.fill(2, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    acted = target_free = 0
    for _ in range(400):
        it = loop.step(modes)
        free = it.us == US_NONE
        may = free & (it.reading.cs[:, T] > 0) if navigation == "target" else free
        assert torch.equal(it.used_mm, may)
        acted += int(it.used_mm.sum())
        target_free += int((free & (it.reading.cs[:, T] == 0)).sum())
        if navigation == "target" and bool(it.used_mm.any()):
            # the map steers, the step stays the explorative one
            assert torch.all(it.action[it.used_mm, 1] == parts.reflexes.explore_forward)
    assert acted > 0 and target_free > 0


def test_the_near_zone_is_a_target_or_an_obstacle_ahead_nearer_than_its_range():
    parts, loop = _loop("navigation.map_acts=target_near", "navigation.near_range=30")
    modes = Modes.fill(2, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    front = [CS_NAMES.index(n) for n in ("F", "FL", "FR")]
    near = far = 0
    for _ in range(600):
        it = loop.step(modes)
        free = it.us == US_NONE
        ahead = it.reading.distance[:, front].amin(dim=1)
        may = free & ((it.reading.cs[:, T] > 0) | (ahead < 30.0))
        assert torch.equal(it.used_mm, may)
        near += int((free & (ahead < 30.0) & (it.reading.cs[:, T] == 0)).sum())
        far += int((free & (ahead >= 30.0) & (ahead < 80.0) & ~it.used_mm).sum())
    assert near > 0 and far > 0  # it acts near an obstacle, and not between 30 and 80 px


def test_sided_afferent_map_shows_the_targets_side():
    cs = torch.zeros(3, 9, dtype=torch.float64)
    cs[:, 7], cs[:, 8] = 0.6, 0.4
    x0 = afferent_map(cs, side=torch.tensor([30.0, -30.0, 0.0]))[:, 0]
    assert x0[0, 1, 1] == 0.6 and x0[0, 3, 1] == 0.4 and x0[0, 1, 3] == 0 and x0[0, 3, 3] == 0
    assert x0[1, 1, 3] == 0.6 and x0[1, 3, 3] == 0.4 and x0[1, 1, 1] == 0 and x0[1, 3, 1] == 0
    assert torch.equal(x0[2], afferent_map(cs)[2, 0])  # ahead: both cells, as the paper's


def test_sided_afferent_map_mirrors_with_the_robot():
    gen = torch.Generator().manual_seed(0)
    cs = torch.rand(16, 9, generator=gen, dtype=torch.float64)
    side = torch.randn(16, generator=gen, dtype=torch.float64)
    mirror = [CS_NAMES.index(n) for n in ("F", "FR", "FL", "R", "L", "BR", "BL", "T", "O")]
    x0 = afferent_map(cs, side=side)
    assert torch.equal(afferent_map(cs[:, mirror], side=-side), x0.flip(-1))


def test_sided_afferent_map_checks_the_side_shape():
    with pytest.raises(ValueError, match="side must have the batch shape"):
        afferent_map(torch.zeros(4, 9), side=torch.zeros(3))


@pytest.mark.parametrize("policy", [2, -2])
def test_a_policy_the_agent_lacks_is_refused(policy):
    _, loop = _loop()
    with pytest.raises(ValueError, match=r"Modes.policy must lie in \[-1, 1\].*'motor_map', "
                                         r"'designed'"):
        loop.step(Modes.fill(2, policy=policy))
