"""Tests of the unconditioned responses: each rule gives its documented action."""

from __future__ import annotations

from dataclasses import dataclass, fields

import pytest
import torch

from neffer import Agent, Loop
from neffer.config.tree import CONF_DIR
from neffer.reflexes import US_NONE, US_PROXIMITY, Reflexes
from neffer.sensing import OBSTACLE_SENSORS
from neffer.world import World
from neffer.world.layout import load_config_file

INF = float("inf")


@dataclass
class R:
    contact: torch.Tensor
    target_proximity: torch.Tensor
    target_distance: torch.Tensor
    target_orientation: torch.Tensor


def reading(contact=(), prox=False, dist=INF, orient=INF):
    c = torch.tensor([n in contact for n in OBSTACLE_SENSORS])
    return R(c, torch.tensor(prox), torch.tensor(dist), torch.tensor(orient))


DOCUMENTED_ESCAPE = {"F": (180, 6), "FL": (-90, 6), "FR": (90, 6), "L": (-45, 6), "R": (45, 6),
                     "BL": (-20, 8), "BR": (20, 8)}


@pytest.mark.parametrize("sensor", OBSTACLE_SENSORS)
def test_escape_per_contact_sensor(sensor):
    out = Reflexes()(reading(contact={sensor}))
    assert out.action.tolist() == list(map(float, DOCUMENTED_ESCAPE[sensor]))
    assert int(out.us) == OBSTACLE_SENSORS.index(sensor) and out.escape


def test_escapes_differ_per_side():
    table = Reflexes().escape_table()
    assert len({tuple(r) for r in table.tolist()}) == len(OBSTACLE_SENSORS)


def test_escape_priority_and_override():
    out = Reflexes()(reading(contact={"BL", "F"}, prox=True, dist=20.0, orient=10.0))
    assert int(out.us) == OBSTACLE_SENSORS.index("F")
    custom = Reflexes(priority=("BL", "F", "FL", "FR", "L", "R", "BR"))
    assert int(custom(reading(contact={"BL", "F"})).us) == OBSTACLE_SENSORS.index("BL")


@pytest.mark.parametrize("orient,dist,action", [
    (30.0, 20.0, (30.0, 8.0)),      # aligned after the turn: drive the full step
    (10.0, 5.0, (10.0, 5.0)),       # never overshoot the target
    (120.0, 30.0, (90.0, 8.0)),     # turn clipped; 30 degrees left is within approach_align
    (-170.0, 30.0, (-90.0, 0.0)),   # 80 degrees left after the turn: turn only
])
def test_approach(orient, dist, action):
    out = Reflexes()(reading(prox=True, dist=dist, orient=orient))
    assert out.action.tolist() == list(action)
    assert int(out.us) == US_PROXIMITY and out.approach


def test_explore():
    out = Reflexes()(reading())
    assert out.action.tolist() == [0.0, 8.0] and int(out.us) == US_NONE and out.explore
    assert Reflexes(explore_forward=3.0)(reading()).action.tolist() == [0.0, 3.0]


def test_batched_matches_single():
    cases = [reading(contact={"L"}), reading(prox=True, dist=20.0, orient=-40.0), reading()]
    batch = R(*(torch.stack([getattr(c, f) for c in cases]) for f in
                ("contact", "target_proximity", "target_distance", "target_orientation")))
    out = Reflexes()(batch)
    assert out.action.shape == (3, 2) and out.us.shape == (3,)
    for i, c in enumerate(cases):
        single = Reflexes()(c)
        assert torch.equal(out.action[i], single.action) and int(out.us[i]) == int(single.us)
    action, us = out  # unpacks as a pair
    assert us.tolist() == [OBSTACLE_SENSORS.index("L"), US_PROXIMITY, US_NONE]


def test_turn_noise_seeded_and_bounded():
    r = Reflexes(turn_noise=10.0)
    with pytest.raises(ValueError, match="Generator"):
        r(reading(contact={"F"}))
    big = R(torch.ones(500, 7, dtype=torch.bool), torch.zeros(500, dtype=torch.bool),
            torch.full((500,), INF), torch.full((500,), INF))
    a = r(big, torch.Generator().manual_seed(0)).action
    b = r(big, torch.Generator().manual_seed(0)).action
    assert torch.equal(a, b)
    assert (a[:, 0] - 180).abs().max() <= 10 and a[:, 0].std() > 1


def test_config_file_matches_defaults_and_validation():
    # the group file sets only what differs from the code's defaults (Hydra adds the schema)
    cfg = load_config_file(CONF_DIR / "reflexes" / "default.yaml")
    r, default = Reflexes.from_kwargs(**cfg), Reflexes()
    assert all(getattr(r, f.name) == getattr(default, f.name) for f in fields(Reflexes)
               if f.name not in cfg)
    with pytest.raises(ValueError, match="unknown Reflexes fields"):
        Reflexes.from_kwargs(speed=1)
    with pytest.raises(ValueError, match="unknown sensors"):
        Reflexes(escape={"B": (1, 1)})
    with pytest.raises(ValueError, match="approach_max_turn"):
        Reflexes(approach_max_turn=0)
    with pytest.raises(ValueError, match="priority"):
        Reflexes(priority=("F",))


def test_with_world_escape_clears_contact():
    world = World({"size": [400, 300], "start": [389.5, 150, 0]})
    loop = Loop(world.batch, Agent(Reflexes()))
    first = loop.step()  # touching the wall ahead: the front escape
    assert first.reading.contact[0, 0] and int(first.us[0]) == 0
    second = loop.step()  # free again: the robot explores
    assert not second.reading.contact.any() and int(second.us[0]) == US_NONE


@pytest.mark.parametrize("kw", [{}, {"turn_noise": 30.0, "approach_gain": 0.5},
                                {"turn_noise": 5.0, "approach_forward": 0.0,
                                 "priority": ("BL", "F", "FL", "FR", "L", "R", "BR")}])
def test_one_robot_matches_the_batch_bit_for_bit(kw):
    # a robot's action does not depend on the batch it is decided in: bit for bit
    g = torch.Generator().manual_seed(0)
    n = 400
    prox = torch.rand(n, generator=g) < 0.4
    dist = torch.where(prox, torch.rand(n, generator=g) * 40, INF)
    orient = torch.rand(n, generator=g) * 360 - 180
    orient[:8] = torch.tensor([0.0, -0.0, 45.0, -45.0, 90.0, 135.0, -135.0, 180.0])
    batch = R(torch.rand(n, 7, generator=g) < 0.08, prox, dist.float(),
              torch.where(prox, orient, INF).float())
    noise = torch.rand(n, generator=g, dtype=torch.float64)
    r = Reflexes(**kw)
    out = r(batch, noise=noise)
    assert out.escape.any() and out.approach.any() and out.explore.any()
    for i in range(n):
        for sl in (i, slice(i, i + 1)):  # () and (1,)
            one = r(R(*(getattr(batch, f.name)[sl] for f in fields(R))), noise=noise[sl])
            assert one.action.shape == out.action[sl].shape and one.us.shape == out.us[sl].shape
            assert torch.equal(one.action.view(torch.int64), out.action[sl].view(torch.int64))
            assert torch.equal(one.us, out.us[sl])


def test_contact_width_is_checked():
    with pytest.raises(ValueError, match="contact"):
        Reflexes()(R(torch.zeros(3, 6, dtype=torch.bool), torch.zeros(3, dtype=torch.bool),
                     torch.zeros(3), torch.zeros(3)))


def _rules(r, contact, prox, dist, orient, noise):
    """The documented rules for one robot, in plain Python (the reference of the batch)."""
    fired = [n for n in r.priority if contact[OBSTACLE_SENSORS.index(n)]]
    if fired:
        turn, fwd = r.escape[fired[0]]
        if r.turn_noise > 0:
            turn += (2 * noise - 1) * r.turn_noise
        return (turn, fwd), OBSTACLE_SENSORS.index(fired[0])
    if prox:
        turn = min(max(r.approach_gain * orient, -r.approach_max_turn), r.approach_max_turn)
        fwd = min(dist, r.approach_forward) if abs(orient - turn) <= r.approach_align else 0.0
        return (turn, fwd), US_PROXIMITY
    return (0.0, r.explore_forward), US_NONE


@pytest.mark.parametrize("turn_noise", [0.0, 30.0])
def test_batch_decision_follows_the_documented_rules(turn_noise):
    # random readings with every case: contacts, a target in proximity (aligned or not),
    # nothing; the batched tensor decision against the rules robot by robot
    g = torch.Generator().manual_seed(5)
    n = 3000
    contact = torch.rand(n, 7, generator=g) < 0.08
    prox = torch.rand(n, generator=g) < 0.3
    dist = torch.where(prox, torch.rand(n, generator=g) * 40, INF)
    orient = torch.where(prox, torch.rand(n, generator=g) * 360 - 180, INF)
    noise = torch.rand(n, generator=g, dtype=torch.float64)
    r = Reflexes(turn_noise=turn_noise, approach_gain=0.7)
    out = r(R(contact, prox, dist, orient), noise=noise)
    assert len(torch.unique(out.us)) == 9  # every US code and the explore move occur
    for i in range(n):
        action, us = _rules(r, contact[i].tolist(), bool(prox[i]), float(dist[i]),
                            float(orient[i]), float(noise[i]))
        assert int(out.us[i]) == us
        assert out.action[i].tolist() == pytest.approx(action, abs=1e-12)
