"""The one sensing-perception-action loop: reflex-only robots, overrides, learning, state."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import compose_config

from neffer import Agent, Loop, Modes, Reflexes, RobotRNG, WorldBatch, load_arena
from neffer.config import build
from neffer.perception.settle import settle
from neffer.reflexes import US_NONE, US_PROXIMITY
from neffer.sensing import CS_NAMES


def _agent_and_world(batch: int = 2, seeds=(0, 1)):
    parts = build(compose_config("navigation=paper"))  # the map acts wherever no US is sensed
    agent = parts.make_agent(batch)
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(9))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    return parts, agent, world, rng


def test_reflex_only_loop_is_sense_reflex_step():
    world_a = WorldBatch(load_arena("training"), batch_size=1)
    world_b = WorldBatch(load_arena("training"), batch_size=1)
    loop = Loop(world_a, Agent(Reflexes()))
    for _ in range(150):
        it = loop.step()
        action = Reflexes()(world_b.sense()).action
        res = world_b.step(action)
        assert torch.equal(it.action, action) and torch.equal(it.result.pose, res.pose)
    assert it.pattern is None and it.rf is None


def test_reflexes_override_the_motor_map_and_control_never_uses_it():
    _, agent, world, rng = _agent_and_world()
    world.place_robot(600.0, 240.0, 0.0)  # close to the right wall: USs come soon
    loop = Loop(world, agent, rng)
    modes = Modes(learn_rf=torch.tensor([True, True]), policy=torch.tensor([0, -1]),
                  learn_mm=torch.tensor([True, False]), explore_mm=torch.tensor([True, False]))
    seen_us = False
    for _ in range(300):
        it = loop.step(modes)
        us = it.us != US_NONE
        seen_us |= bool(us[0])
        assert not it.used_mm[us].any()  # a US: the reflex acts
        assert torch.equal(it.used_mm[0], ~us[0])  # else the motor map, on robot 0
        assert not it.used_mm[1] and int(it.winner[1]) == -1  # the control never uses it
        assert not it.mm_updated[1]
    assert seen_us
    assert int(agent.motor_map.t[0]) > 0 and int(agent.motor_map.t[1]) == 0


def test_rf_learns_only_where_switched_on():
    _, agent, world, rng = _agent_and_world()
    loop = Loop(world, agent, rng)
    m0 = agent.reward.m.clone()
    modes = Modes(learn_rf=torch.tensor([True, False]), policy=torch.tensor([-1, -1]),
                  learn_mm=torch.tensor([False, False]), explore_mm=torch.tensor([False, False]))
    updated = torch.zeros(2, dtype=torch.bool)
    for _ in range(400):
        updated |= loop.step(modes).rf_updated
    assert updated.tolist() == [True, False]
    assert not torch.equal(agent.reward.m[0], m0[0]) and torch.equal(agent.reward.m[1], m0[1])


def test_state_dict_continues_bit_for_bit():
    _, agent, world, rng = _agent_and_world()
    modes = Modes.fill(2, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    loop = Loop(world, agent, rng)
    for _ in range(80):
        loop.step(modes)
    saved = loop.state_dict()
    a = [loop.step(modes) for _ in range(120)]
    _, agent2, world2, rng2 = _agent_and_world()
    loop2 = Loop(world2, agent2, rng2)
    loop2.load_state_dict(saved)
    b = [loop2.step(modes) for _ in range(120)]
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x.action, y.action) and torch.equal(x.result.pose, y.result.pose)
        assert torch.equal(x.drf, y.drf)
    assert torch.equal(agent.motor_map.w_out, agent2.motor_map.w_out)


def test_mismatched_parts_are_refused():
    parts, agent, world, rng = _agent_and_world()
    with pytest.raises(ValueError, match="rng has 3 streams"):
        Loop(world, agent, RobotRNG([0, 1, 2]))
    with pytest.raises(ValueError, match="built for 2 robots"):
        Loop(WorldBatch(load_arena("training"), batch_size=3), agent)
    with pytest.raises(ValueError, match="motor_map needs"):
        Loop(world, Agent(parts.reflexes, motor_map=agent.motor_map))


@pytest.mark.parametrize("sizes", [[3] * 70, [9, 3, 1, 200, 3, 3], [192, 192, 5]])
def test_robot_rng_rows_are_each_robots_own_stream_and_resume_exactly(sizes):
    # each row is its robot's torch stream, drawn call by call; a state saved anywhere
    # continues with the same numbers
    seeds = [4, 11, 0]
    rng = RobotRNG(seeds)
    gens = [torch.Generator().manual_seed(s) for s in seeds]
    saved = None
    for k, n in enumerate(sizes):
        if k == len(sizes) // 2:
            saved = (rng.get_state(), [g.get_state() for g in gens])
        want = torch.stack([torch.rand(n, generator=g, dtype=torch.float64) for g in gens])
        assert torch.equal(rng.uniform(n), want)
    again = RobotRNG([99, 98, 97])
    again.set_state(saved[0])
    for g, s in zip(gens, saved[1], strict=True):
        g.set_state(s)
    for n in sizes[len(sizes) // 2:]:
        want = torch.stack([torch.rand(n, generator=g, dtype=torch.float64) for g in gens])
        assert torch.equal(again.uniform(n), want)
    with pytest.raises(ValueError, match="3 saved states for 2 robots"):
        RobotRNG([0, 1]).set_state(saved[0])


def _robots(seeds, feature="output", turn_noise=30.0):
    parts = build(compose_config(f"cnn.feature={feature}", f"reflexes.turn_noise={turn_noise}"))
    agent = parts.make_agent(len(seeds))
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(9))
    mm = agent.motor_map
    mm.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
    return Loop(WorldBatch(parts.layout, batch_size=len(seeds), config=parts.world), agent, rng)


@pytest.mark.parametrize("feature", ["output", "state"])
def test_a_robots_run_depends_only_on_its_seed(feature):
    # seed 3 alone, and in the middle of a batch whose other robots have other seeds and
    # other switches (a reflex-only robot, one whose motor map acts greedily): the same
    # iterations, bit for bit
    alone, batch = _robots([3], feature), _robots([5, 3, 8], feature)
    on = Modes.fill(1, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    mixed = Modes(learn_rf=torch.tensor([True, True, False]),
                  policy=torch.tensor([-1, 0, 0]),
                  learn_mm=torch.tensor([False, True, False]),
                  explore_mm=torch.tensor([False, True, False]))
    used = 0
    for _ in range(300):
        x, y = alone.step(on), batch.step(mixed)
        for name in ("action", "us", "used_mm", "winner", "mm_updated", "rf", "drf",
                     "collision", "found"):
            assert torch.equal(getattr(x, name)[0], getattr(y, name)[1]), name
        assert torch.equal(x.result.pose[0], y.result.pose[1])
        assert torch.equal(x.pattern[0], y.pattern[1])
        used += int(x.used_mm[0])
    assert used > 50
    for name in ("w_in", "w_out", "amp", "t"):
        assert torch.equal(getattr(alone.agent.motor_map, name)[0],
                           getattr(batch.agent.motor_map, name)[1]), name
    assert torch.equal(alone.agent.reward.m[0], batch.agent.reward.m[1])


def test_the_callers_action_applies_where_no_reflex_fires():
    loop = _robots([0, 1])
    loop.world.place_robot(600.0, 240.0, 0.0, index=0)  # near the right wall
    action = torch.tensor([[0.0, 10.0], [15.0, 3.0]], dtype=torch.float64)
    fired = 0
    for _ in range(60):
        it = loop.step(action=action)
        free = it.us == US_NONE
        assert torch.equal(it.action[free], action[free]) and not it.used_mm.any()
        fired += int((~free).sum())
    assert fired > 0
    with pytest.raises(ValueError, match="action must have shape"):
        loop.step(action=torch.zeros(3, 2))


def test_observe_is_what_the_next_step_starts_from():
    loop = _robots([0])
    seen = loop.observe()
    assert loop.observe() is seen  # nothing moved: the same perception
    it = loop.step()
    assert it.reading is seen.reading and torch.equal(it.x0, seen.x0)
    assert loop.observe() is not seen  # the robot acted: sensed anew


def test_restart_forgets_the_links_and_the_rf_history():
    loop = _robots([0, 1])
    modes = Modes.fill(2, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    for _ in range(50):
        loop.step(modes)
    rows = torch.tensor([True, False])
    loop.restart(rows)
    rf = loop.agent.reward
    assert rf.has_prev.tolist() == [False, True] and not loop.prev_mm[0]
    it = loop.step(modes)
    assert float(it.drf[0]) == 0.0 and not it.mm_updated[0]
    with pytest.raises(ValueError, match="rows must have shape"):
        loop.restart(torch.tensor([True]))


@pytest.mark.parametrize(("kw", "match"), [
    ({"learn_rf": torch.zeros(2)}, "learn_rf must be a \\(B,\\) bool tensor"),
    ({"policy": [0, 0]}, "policy must be a \\(B,\\) int64 tensor"),
    ({"policy": torch.zeros(2, dtype=torch.bool)}, "policy must be a \\(B,\\) int64 tensor"),
    ({"explore_mm": torch.zeros(3, dtype=torch.bool)}, "explore_mm has shape \\(3,\\)"),
    ({"learn_mm": torch.zeros(2, 1, dtype=torch.bool)}, "learn_mm must be"),
])
def test_modes_are_checked(kw, match):
    fields = {k: torch.zeros(2, dtype=torch.bool) for k in ("learn_rf", "learn_mm", "explore_mm")}
    fields["policy"] = torch.full((2,), -1)
    with pytest.raises(ValueError, match=match):
        Modes(**{**fields, **kw})


def test_modes_for_another_batch_are_refused():
    loop = _robots([0, 1])
    with pytest.raises(ValueError, match="modes are for 1 robots, the loop has 2"):
        loop.step(Modes.fill(1))


def test_the_loops_inference_mode_leaves_autograd_working():
    # the loop runs in inference mode; what it builds once and keeps (the afferent map's
    # index, the settle's derived matrices) must still serve a differentiable settle later
    from neffer.sensing import afferent_map

    loop = _robots([0])
    it = loop.step()
    cs = it.reading.cs.clone().requires_grad_()
    net = loop.agent.net
    out = settle(net, afferent_map(cs, size=net.size, dtype=net.A.dtype)).state
    out.sum().backward()
    assert net.A.grad is not None and torch.isfinite(net.A.grad).all()


def test_a_pruned_robot_senses_none_where_its_cs_are_pruned_and_reflexes_keep_theirs():
    # two robots at the same pose 30 px from a target, robot 1 without T, O and FL: its
    # CSs and the CNN cells they set read 0, and its approach reflex still turns to the target
    loop = _robots([0, 1])
    pruned = torch.zeros(2, len(CS_NAMES), dtype=torch.bool)
    pruned[1, [CS_NAMES.index(n) for n in ("T", "O", "FL")]] = True
    loop.set_pruned(pruned)
    for i in range(2):
        loop.world.place_robot(560.0, 400.0, 90.0, index=i)  # the target at (580, 420)
    it = loop.step(Modes.fill(2, learn_rf=True))
    full, cut = it.reading[0], it.reading[1]
    assert (full.cs[7:] > 0).all() and torch.isfinite(full.target_orientation)
    assert (cut.cs[7:] == 0).all() and cut.target_distance == math.inf
    assert cut.distance[CS_NAMES.index("FL")] == math.inf
    assert torch.equal(cut.cs[[0, 2, 3, 4, 5, 6]], full.cs[[0, 2, 3, 4, 5, 6]])
    assert it.x0[1].abs().sum() < it.x0[0].abs().sum()
    assert int(it.us[0]) == int(it.us[1]) == US_PROXIMITY
    assert torch.equal(it.action[0], it.action[1])  # the approach reads its own sensors
    with pytest.raises(ValueError, match=r"pruned must be a \(2, 9\) bool tensor"):
        loop.set_pruned(torch.zeros(2, 7, dtype=torch.bool))


@pytest.mark.parametrize("appetitive", ["found", "proximity"])
def test_the_rf_learns_from_the_appetitive_us_its_option_names(appetitive):
    # a robot 30 px from a target: the proximity sensor reveals it at once, the find comes
    # some iterations later; the RF's appetitive US is the one ``reward.appetitive`` names
    parts = build(compose_config(f"reward.appetitive={appetitive}"))
    agent = parts.make_agent(1)
    agent.reward.reset_parameters(uniform=RobotRNG([0]).uniform(9))
    world = WorldBatch(parts.layout, batch_size=1, config=parts.world)
    loop = Loop(world, agent, RobotRNG([0]))
    world.place_robot(560.0, 400.0, 90.0)  # the target at (580, 420)
    updates, proximity, finds = [], [], []
    for _ in range(12):
        it = loop.step(Modes.fill(1, learn_rf=True))
        updates.append(bool(it.rf_updated[0]))
        proximity.append(bool(it.reading.target_proximity[0]) and not bool(it.collision[0]))
        finds.append(bool(it.found[0]))
    assert proximity[0] and any(finds) and not finds[0]
    assert updates == (proximity if appetitive == "proximity" else finds)


def test_pruning_nothing_is_the_unpruned_loop_bit_for_bit():
    a, b = _robots([4]), _robots([4])
    b.set_pruned(torch.zeros(1, len(CS_NAMES), dtype=torch.bool))
    modes = Modes.fill(1, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
    for _ in range(100):
        x, y = a.step(modes), b.step(modes)
        assert torch.equal(x.action, y.action) and torch.equal(x.rf, y.rf)


def test_a_robot_rng_state_with_values_drawn_ahead_is_refused():
    rng = RobotRNG([1, 2])
    state = {**rng.get_state(), "ahead": torch.rand(2, 5, dtype=torch.float64)}
    with pytest.raises(ValueError, match="values drawn ahead"):
        rng.set_state(state)
    rng.set_state({**rng.get_state(), "ahead": torch.empty(2, 0, dtype=torch.float64)})

