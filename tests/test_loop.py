"""The one sensing-perception-action loop: reflex-only robots, overrides, learning, state."""

from __future__ import annotations

import pytest
import torch
from conftest import compose_config

from neffer import Agent, Loop, Modes, Reflexes, RobotRNG, WorldBatch, load_arena
from neffer.config import build
from neffer.reflexes import US_NONE


def _agent_and_world(batch: int = 2, seeds=(0, 1)):
    parts = build(compose_config())
    agent = parts.make_agent(batch)
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(9))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    return parts, agent, world, rng


def test_reflex_only_loop_is_sense_reflex_step():
    world_a = WorldBatch("training", batch_size=1)
    world_b = WorldBatch("training", batch_size=1)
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
    modes = Modes(learn_rf=torch.tensor([True, True]), use_mm=torch.tensor([True, False]),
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
    modes = Modes(learn_rf=torch.tensor([True, False]), use_mm=torch.tensor([False, False]),
                  learn_mm=torch.tensor([False, False]), explore_mm=torch.tensor([False, False]))
    updated = torch.zeros(2, dtype=torch.bool)
    for _ in range(400):
        updated |= loop.step(modes).rf_updated
    assert updated.tolist() == [True, False]
    assert not torch.equal(agent.reward.m[0], m0[0]) and torch.equal(agent.reward.m[1], m0[1])


def test_state_dict_continues_bit_for_bit():
    _, agent, world, rng = _agent_and_world()
    modes = Modes.fill(2, learn_rf=True, use_mm=True, learn_mm=True, explore_mm=True)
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
def test_robot_rng_draws_ahead_without_changing_the_numbers(sizes):
    # each row is its robot's torch stream, as if drawn call by call; a state saved anywhere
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


@pytest.mark.parametrize(("batch", "turn_noise", "feature"), [
    (1, 0.0, "output"), (1, 30.0, "state"), (5, 30.0, "output"), (5, 0.0, "state")])
def test_compiled_choice_is_the_blocks_entry_points(batch, turn_noise, feature):
    # the loop's one-call choice (reflexes, then the motor map) against the blocks' own array
    # entry points: the same iterations, bit for bit, with robots on and off the motor map
    # and its exploration
    def run(compiled: bool):
        parts = build(compose_config(f"cnn.feature={feature}",
                                     f"reflexes.turn_noise={turn_noise}"))
        agent = parts.make_agent(batch)
        rng = RobotRNG(list(range(batch)))
        agent.reward.reset_parameters(uniform=rng.uniform(9))
        mm = agent.motor_map
        mm.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
        loop = Loop(WorldBatch(parts.layout, batch_size=batch, config=parts.world), agent,
                    rng)
        loop._compiled_choice = compiled
        calls = []  # the reflexes' own entry point: not called by the compiled choice
        decide = agent.reflexes._decide
        object.__setattr__(agent.reflexes, "_decide",
                           lambda *a: calls.append(1) or decide(*a))
        flip = torch.arange(batch) % 2 == 1
        out = []
        for t in range(400):
            on = torch.full((batch,), t >= 100) ^ (flip & (t % 150 < 75))
            modes = Modes(learn_rf=torch.ones(batch, dtype=torch.bool), use_mm=on,
                          learn_mm=on, explore_mm=on & (torch.arange(batch) != 2))
            out.append(loop.step(modes))
        assert len(calls) == (0 if compiled else 400)
        return out, loop

    (compiled, a), (blocks, b) = run(True), run(False)
    used = 0
    for x, y in zip(compiled, blocks, strict=True):
        for name in ("action", "us", "used_mm", "winner", "mm_updated", "drf"):
            assert torch.equal(getattr(x, name), getattr(y, name)), name
        assert torch.equal(x.result.pose, y.result.pose)
        used += int(x.used_mm.sum())
    assert 0 < used < 400 * batch
    for k in ("prev_v", "prev_u", "prev_winner", "prev_mm"):
        assert (getattr(a, k) == getattr(b, k)).all(), k


def test_modes_arrays_follow_their_tensors():
    # the loop reads a Modes by numpy views kept on it: in-place changes show, and a field
    # set to another tensor is read anew
    modes = Modes.fill(3, use_mm=True)
    first = modes._arrays()
    assert [a.tolist() for a in first] == [[False] * 3, [True] * 3, [False] * 3, [False] * 3]
    modes.use_mm[1] = False
    assert modes._arrays() is first and first[1].tolist() == [True, False, True]
    modes.learn_rf = torch.tensor([True, False, True])
    assert modes._arrays()[0].tolist() == [True, False, True]
    modes.explore_mm.set_(torch.ones(3, dtype=torch.bool))  # the same tensor, new memory
    assert modes._arrays()[3].tolist() == [True] * 3
