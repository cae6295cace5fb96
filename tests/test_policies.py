"""The policies: what acts where no reflex fires, composed by the loop (reflexes first)."""

from __future__ import annotations

import pytest
import torch
from conftest import compose_config

from neffer import (
    NO_POLICY,
    Agent,
    Decision,
    DesignedController,
    DesignedPolicy,
    Loop,
    Modes,
    ModulePolicy,
    Observation,
    Policy,
    Reflexes,
    RobotRNG,
    WorldBatch,
    load_arena,
)
from neffer.config import build
from neffer.reflexes import US_NONE


class Spin(Policy):
    """A controller of one's own: circle left, only where nothing is near ahead."""

    def __call__(self, obs: Observation) -> Decision:
        b = obs.reading.cs.shape[0]
        action = torch.tensor([[10.0, 6.0]], dtype=torch.float64).expand(b, 2)
        return Decision(action, acts=obs.reading.cs[:, 0] < 0.5)


def test_a_policy_of_ones_own_acts_where_it_says_and_the_reflexes_come_first():
    agent = Agent(Reflexes(), policies={"spin": Spin()})
    loop = Loop(WorldBatch(load_arena("training"), batch_size=2), agent, RobotRNG([0, 1]))
    loop.world.place_robot(600.0, 240.0, 0.0)  # near the right wall: USs come soon
    modes = Modes(learn_rf=torch.zeros(2, dtype=torch.bool), policy=torch.tensor([0, NO_POLICY]),
                  learn_mm=torch.zeros(2, dtype=torch.bool),
                  explore_mm=torch.zeros(2, dtype=torch.bool))
    spun = us_seen = 0
    for _ in range(200):
        it = loop.step(modes)
        free = it.us == US_NONE
        mine = free[0] & (it.reading.cs[0, 0] < 0.5)
        if mine:
            assert it.action[0].tolist() == [10.0, 6.0]
            spun += 1
        elif free[0]:  # where the policy does not act: the explorative move
            assert it.action[0].tolist() == [0.0, Reflexes().explore_forward]
        us_seen += int(not free[0])
        if free[1]:  # robot 1 has no policy: the explorative move
            assert it.action[1].tolist() == [0.0, Reflexes().explore_forward]
        assert not it.used_mm.any()  # no winner: nothing for the motor map to learn from
    assert spun > 0 and us_seen > 0


def test_module_policy_maps_the_cs_vector_to_an_action():
    net = torch.nn.Linear(9, 2)
    with torch.no_grad():
        net.weight.zero_()
        net.bias.copy_(torch.tensor([-5.0, 3.0]))
    agent = Agent(Reflexes(), policies={"mine": ModulePolicy(net)})
    loop = Loop(WorldBatch(load_arena("training"), batch_size=1), agent, RobotRNG([0]))
    it = loop.step(Modes.fill(1, policy=0))
    assert it.us[0] == US_NONE and it.action[0].tolist() == [-5.0, 3.0]


@pytest.mark.parametrize("module, reads, match", [
    (torch.nn.Linear(9, 3), "cs", r"must return a \(1, 2\) tensor"),
    (torch.nn.Linear(9, 2), "pixels", "reads must be one of"),
])
def test_module_policy_refuses_what_it_cannot_use(module, reads, match):
    with pytest.raises(ValueError, match=match):
        agent = Agent(Reflexes(), policies={"mine": ModulePolicy(module, reads=reads)})
        Loop(WorldBatch(load_arena("training"), batch_size=1), agent, RobotRNG([0])).step(
            Modes.fill(1, policy=0))


def test_an_agent_names_its_policies_in_order_and_refuses_a_stranger():
    parts = build(compose_config())
    agent = parts.make_agent(1)
    assert list(agent.policies) == ["motor_map", "designed"]
    assert agent.policy_index("designed") == 1
    with pytest.raises(ValueError, match="no policy 'ppo'"):
        agent.policy_index("ppo")
    with pytest.raises(ValueError, match=r"policies\['x'\] must be a neffer.policies.Policy"):
        Agent(Reflexes(), policies={"x": lambda obs: None})


def test_the_designed_policy_is_the_designed_controller_on_the_papers_roles():
    agent = Agent(Reflexes(), policies={"designed": DesignedPolicy(DesignedController())})
    a = Loop(WorldBatch(load_arena("training"), batch_size=1), agent, RobotRNG([4]))
    b = Loop(WorldBatch(load_arena("training"), batch_size=1), Agent(Reflexes(),
                                                          designed=DesignedController()),
             RobotRNG([4]))
    for _ in range(100):
        x, y = a.step(Modes.fill(1, policy=0)), b.step(Modes.fill(1, policy=0))
        assert torch.equal(x.action, y.action)
