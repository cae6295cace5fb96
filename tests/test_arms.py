"""The arms of the ablation (docs/learners.md, "Arms of the ablation"), each one override away
from the default learner: the untrained map (``motor_map.frozen``), the scripted navigator
(``navigation.policy=scripted``), the classic Ritter-Schulten rule (``motor_map.rule``)."""

from __future__ import annotations

import json
import math

import pytest
import torch
from conftest import TINY, compose_config

from neffer import Experiment, MotorMap, Observation, Reflexes
from neffer.app import run_experiment
from neffer.config import ConfigError, build
from neffer.evaluation.trained import EVALUATION, experiment_entrants
from neffer.learners.motor_map import GATES, RULES
from neffer.navigation import LEARNER_POLICIES, Navigation
from neffer.policies import MotorMapPolicy, ScriptedPolicy
from neffer.sensing import cs_vector
from neffer.world import Reading, WorldConfig

INF = math.inf


def _experiment(*overrides: str) -> tuple[Experiment, dict[str, torch.Tensor]]:
    """A tiny two-seed experiment (no evaluations) and its motor map's state at the start
    (the random association drawn from the robots' streams)."""
    parts = build(compose_config(*TINY, "seed=[0,1]", "protocol.eval_iterations=0",
                                 "eval=none", *overrides))
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=parts.seeds,
                     protocol=parts.protocol)
    reset = {k: v.clone() for k, v in exp.agent.motor_map.state_dict().items()}
    return exp, reset


# --------------------------------------------------------------------------- untrained
def _watch(exp: Experiment, see) -> None:
    """Call ``see(iteration)`` on every iteration of ``exp``'s run (through its records)."""
    add = exp.records.add

    def record(seg, active, it, wall):
        see(it)
        add(seg, active, it, wall)

    exp.records.add = record


@pytest.mark.parametrize("navigation", ["target", "paper"])
@pytest.mark.parametrize("frozen", [False, True])
def test_the_untrained_map_keeps_its_random_association_through_phase_2(navigation, frozen):
    exp, reset = _experiment(f"navigation={navigation}", f"motor_map.frozen={frozen}")
    mm = exp.agent.motor_map
    rated = []
    phase1: dict[int, dict[str, torch.Tensor]] = {}  # a learner's map when phase 1 ended

    def see(it):
        rated.append(it.mm_rated[:exp.n].clone())
        for r in it.modes.learn_mm[:exp.n].nonzero().squeeze(1).tolist():
            # its first phase-2 iteration rates no action of the map yet: nothing learned
            phase1.setdefault(r, {k: getattr(mm, k)[r].clone() for k in ("w_in", "w_out")})

    _watch(exp, see)
    exp.run(progress_bar=False)
    learners = slice(0, exp.n)
    assert (exp.progress.phase[learners] == 2).all() and sorted(phase1) == [0, 1]
    for r, w in phase1.items():  # phase 1 leaves the random association (MotorMap.reset)
        assert all(torch.equal(x, reset[k][r]) for k, x in w.items())
    # the map acted, explored and DRF rated its actions, in both
    assert torch.stack(rated).any(0).all(), "a learner's map was never rated"
    same = [torch.equal(getattr(mm, k)[r], phase1[r][k]) for k in ("w_in", "w_out")
            for r in phase1]
    if frozen:  # and nothing of it moved in phase 2
        assert all(same)
        for k in MotorMap.PER_ROBOT:
            assert torch.equal(mm.state_dict()[k], reset[k]), k
    else:
        assert not any(same)
        assert (mm.t[learners] > 0).all()


def test_a_frozen_map_changes_nothing_on_a_passing_gate():
    mm = MotorMap(batch_size=3, frozen=True, gate="baseline")
    mm.reset_parameters(generator=torch.Generator().manual_seed(0))
    before = {k: v.clone() for k, v in mm.state_dict().items()}
    v = torch.rand(3, 25, dtype=torch.float64)
    u, s = mm.act(v, torch.full((3, 2), 0.3, dtype=torch.float64))
    applied = mm.learn(v, u, s, torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64))
    assert applied.tolist() == [False] * 3
    assert all(torch.equal(v, mm.state_dict()[k]) for k, v in before.items())


# --------------------------------------------------------------------------- scripted
def _observation(orientation: list[float], distance: list[float],
                 ahead: list[float]) -> Observation:
    """A hand-made observation of ``len(orientation)`` robots: target orientation (degrees,
    positive left; inf: none) and distance (pixels; inf: none), the F sensor's obstacle
    distance (the other obstacle sensors see nothing)."""
    b = len(orientation)
    cfg = WorldConfig()
    dist = torch.full((b, len(cfg.obstacle_names)), INF)
    dist[:, cfg.obstacle_names.index("F")] = torch.tensor(ahead)
    t_dist, t_or = torch.tensor(distance), torch.tensor(orientation)
    reading = Reading(contact=torch.zeros(dist.shape, dtype=torch.bool), distance=dist,
                      target_proximity=torch.zeros(b, dtype=torch.bool),
                      target_distance=t_dist, target_orientation=t_or,
                      cs=cs_vector(dist, t_dist, t_or, cfg.scaling))
    return Observation(reading=reading, member=None,
                       feature=torch.rand(b, 25, generator=torch.Generator().manual_seed(1),
                                          dtype=torch.float64) * 2 - 1,
                       settled=None, noise=torch.full((b, 2), 0.5, dtype=torch.float64),
                       explore=torch.zeros(b, dtype=torch.bool),
                       front=[cfg.obstacle_names.index(n) for n in ("F", "FL", "FR")])


# target left, right, right and near, straight ahead, the O sensor pruned (orientation
# "none", the distance sensed), none; an obstacle ahead without a target; nothing at all
ORIENTATION = [30.0, -45.0, -2.0, 0.0, INF, INF, INF, INF]
DISTANCE = [120.0, 80.0, 40.0, 60.0, 100.0, INF, INF, INF]
AHEAD = [INF, INF, 30.0, INF, INF, INF, 25.0, INF]


@pytest.mark.parametrize("turn", [5.0, 20.0, 45.0])
def test_the_scripted_turn_is_plus_or_minus_c_toward_the_target_where_the_map_would_act(turn):
    obs = _observation(ORIENTATION, DISTANCE, AHEAD)
    forward = Reflexes().explore_forward
    scripted = ScriptedPolicy(turn, forward, Navigation.target())(obs)
    mm_policy = MotorMapPolicy(MotorMap(batch_size=len(ORIENTATION)), Navigation.target(),
                               forward)
    mapped = mm_policy(obs)
    # where it acts: exactly where the target navigator's map acts (a target sensed)
    assert scripted.acts.tolist() == mapped.acts.tolist()
    assert scripted.acts.tolist() == [True] * 5 + [False] * 3
    # how: +c left, -c right, 0 where no side is known; the explorative step; no map
    want = [turn, -turn, -turn, 0.0, 0.0]
    assert scripted.action[:5, 0].tolist() == want
    assert scripted.action[:, 1].tolist() == [forward] * len(ORIENTATION)
    assert scripted.action.dtype == torch.float64 and scripted.winner is None
    # the side is the sided afferent map's
    side = Navigation.target().side(obs.reading.target_orientation)
    assert scripted.action[:5, 0].tolist() == (side.sign() * turn)[:5].tolist()


@pytest.mark.parametrize("kw, match", [
    ({"turn_deg": 0.0}, r"ScriptedPolicy\.turn_deg must"),
    ({"turn_deg": 200.0}, r"ScriptedPolicy\.turn_deg must"),
    ({"forward": -1.0}, r"ScriptedPolicy\.forward must"),
])
def test_the_scripted_policy_refuses_a_bad_argument_naming_it(kw, match):
    with pytest.raises(ValueError, match=match):
        ScriptedPolicy(**{"turn_deg": 20.0, "forward": 8.0, **kw})


def test_the_scripted_learner_acts_by_its_turn_in_the_loop_and_its_map_never_learns():
    exp, reset = _experiment("navigation.policy=scripted", "navigation.scripted_turn=30")
    assert exp.agent.learner_policy == "scripted"
    assert list(exp.agent.policies) == ["motor_map", "scripted", "designed"]
    seen = []
    _watch(exp, lambda it: seen.append((it.modes.policy.clone(), it.us.clone(),
                                        it.reading.cs[:, -2].clone(), it.action.clone(),
                                        it.used_mm.clone())))
    exp.run(progress_bar=False)
    scripted = exp.agent.policy_index("scripted")
    turned = 0
    for policy, us, target, action, used_mm in seen:
        assert not used_mm.any()  # no robot's action is the map's
        mine = (policy == scripted) & (us < 0) & (target > 0)
        turned += int(mine.sum())
        assert set(action[mine, 0].abs().tolist()) <= {0.0, 30.0}
        assert (action[mine, 1] == Reflexes().explore_forward).all()
    assert turned > 0
    for k in MotorMap.PER_ROBOT:
        assert torch.equal(exp.agent.motor_map.state_dict()[k], reset[k]), k


def test_a_scripted_run_goes_end_to_end_and_its_suite_learner_acts_by_it(tmp_path):
    summary = run_experiment(compose_config(*TINY, "navigation.policy=scripted"), tmp_path,
                             progress_bar=False)
    rep = json.loads((tmp_path / EVALUATION).read_text())
    assert rep["policies"] == {"learner": "scripted", "control": None, "designed": "designed"}
    assert {r["agent"] for r in rep["records"]} == {"learner", "control", "designed"}
    assert summary["runs"][0]["motor_map_winners"] == 0  # the map never learned
    assert summary["runs"][0]["eval_training"]["iterations"] == 40


def test_the_default_run_evaluates_its_learner_by_the_motor_map():
    assert [e.policy for e in experiment_entrants([0], ["learner", "control"])] == [
        "motor_map", None, "designed"]
    assert [e.policy for e in experiment_entrants([0], ["learner"], "scripted")] == [
        "scripted", None, "designed"]


# --------------------------------------------------------------------------- classic rule
@pytest.mark.parametrize("gate", GATES)
@pytest.mark.parametrize("rule", RULES)
def test_the_classic_rule_moves_w_in_where_the_gate_fails_and_w_out_only_where_it_passes(
        gate, rule):
    # robots: gate fails, gate passes, gate passes but not asked (inactive)
    b = 3
    mm = MotorMap(batch_size=b, gate=gate, rule=rule, noise_init=1.0)
    mm.reset_parameters(generator=torch.Generator().manual_seed(2))
    paper = MotorMap(batch_size=b, gate=gate, noise_init=1.0)
    paper.load_state_dict(mm.state_dict())
    before = {k: v.clone() for k, v in mm.state_dict().items()}
    g = torch.Generator().manual_seed(3)
    v = torch.rand(b, 25, generator=g, dtype=torch.float64) * 2 - 1
    u, s = mm.act(v, torch.rand(b, 2, generator=g, dtype=torch.float64))
    drf = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)  # b_s = 0 at first
    active = torch.tensor([True, True, False])
    applied = mm.learn(v, u, s, drf, active=active)
    moved_in = [not torch.equal(mm.w_in[i], before["w_in"][i]) for i in range(b)]
    moved_out = [not torch.equal(mm.w_out[i], before["w_out"][i]) for i in range(b)]
    assert applied.tolist() == [False, True, False]
    assert moved_out == [False, True, False]  # the gate gates w_out under both rules
    assert moved_in == [rule == "classic", True, False]
    assert mm.t.tolist() == [0, 1, 0]  # the schedules count the gated updates alone
    # the failing robot's w_in made the passing robot's move (the same rates at t = 0):
    # the paper's rule on a passing gate
    paper.learn(v, u, s, drf.abs(), active=active)
    assert torch.equal(mm.w_in[1], paper.w_in[1]) and torch.equal(mm.w_out[1], paper.w_out[1])
    if rule == "classic":
        assert torch.equal(mm.w_in[0], paper.w_in[0])
        assert torch.equal(mm.w_out[0], before["w_out"][0])
        assert torch.equal(mm.amp[0], before["amp"][0])


@pytest.mark.parametrize("rule", RULES)
def test_in_an_experiment_the_classic_rule_moves_w_in_on_every_rated_step(rule):
    exp, _ = _experiment(f"motor_map.rule={rule}")
    mm = exp.agent.motor_map
    last = [mm.w_in.clone()]
    failed = []  # per rated step whose gate failed: did the robot's w_in move?

    def see(it):
        moved = (mm.w_in != last[0]).flatten(1).any(1)
        failed.extend(moved[it.mm_rated & ~it.mm_updated].tolist())
        assert not moved[~it.mm_rated].any()  # a map not asked does not move
        assert moved[it.mm_updated].all()
        last[0] = mm.w_in.clone()

    _watch(exp, see)
    exp.run(progress_bar=False)
    assert mm.rule == rule and (mm.t[:exp.n] > 0).all()
    assert len(failed) > 5
    assert all(failed) if rule == "classic" else not any(failed)


# --------------------------------------------------------------------------- config
@pytest.mark.parametrize("overrides, check", [
    (("motor_map.frozen=true",), lambda p, a: a.motor_map.frozen),
    (("motor_map.rule=classic",), lambda p, a: a.motor_map.rule == "classic"),
    (("motor_map.rule=paper",), lambda p, a: a.motor_map.rule == "paper"),
    (("motor_map.gate=baseline",), lambda p, a: a.motor_map.gate == "baseline"),
    (("navigation.policy=scripted",),
     lambda p, a: (a.learner_policy == "scripted"
                   and a.policies["scripted"].turn_deg == Navigation().scripted_turn)),
    (("navigation.policy=scripted", "navigation.scripted_turn=10"),
     lambda p, a: a.policies["scripted"].turn_deg == 10.0
     and a.policies["scripted"].navigation == p.navigation),
    (("navigation=paper", "navigation.policy=scripted"),
     lambda p, a: a.policies["scripted"].navigation.map_acts == "free"),
])
def test_each_arm_composes_and_builds(overrides, check):
    parts = build(compose_config(*overrides))
    assert check(parts, parts.make_agent(2))


def test_the_default_is_the_paper_rule_the_learning_map_and_the_motor_map_policy():
    parts = build(compose_config())
    agent = parts.make_agent(1)
    assert (agent.motor_map.rule, agent.motor_map.frozen) == ("paper", False)
    assert agent.learner_policy == "motor_map" == LEARNER_POLICIES[0]
    assert list(agent.policies) == ["motor_map", "designed"]


@pytest.mark.parametrize("overrides, key", [
    (("motor_map.rule=ritter",), "motor_map: MotorMap.rule must be one of ('paper', "
                                 "'classic')"),
    (("navigation.policy=map",), "navigation: Navigation.policy must be one of "
                                 "('motor_map', 'scripted')"),
    (("navigation.scripted_turn=0",), "navigation: Navigation.scripted_turn must be"),
    (("navigation.scripted_turn=-10",), "navigation: Navigation.scripted_turn must be"),
    (("navigation.policy=scripted", "navigation.scripted_turn=60", "world.max_turn=45"),
     "navigation.scripted_turn: 60 degrees exceeds the world's largest turn"),
])
def test_a_bad_value_is_refused_naming_the_field(overrides, key):
    with pytest.raises(ConfigError) as err:
        build(compose_config(*overrides))
    assert str(err.value).startswith(key)


def test_a_wrong_type_is_refused_at_composition_naming_the_field():
    from hydra.errors import ConfigCompositionException
    from omegaconf.errors import ValidationError

    with pytest.raises((ConfigCompositionException, ValidationError)) as err:
        compose_config("motor_map.frozen=maybe")
    assert "frozen" in str(err.value) + str(err.value.__cause__)


def test_a_scripted_agent_needs_the_reflexes():
    from neffer import Agent

    with pytest.raises(ValueError, match="navigation.policy='scripted'"):
        Agent(None, navigation=Navigation(policy="scripted"))
