"""Structured configs: the one config tree, every group option composes and builds; bad values
name the key."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import pytest
from conftest import CONF, ROOM, ROOT, compose_config
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ConfigKeyError, ValidationError

import neffer
from neffer import FastSettle, Reflexes, TemplateBank, TunerBank, WorldConfig
from neffer.app import config_dirs
from neffer.config import CONF_DIR, SCHEMAS, ConfigError, build
from neffer.perception import turing_analysis
from neffer.perception.turing import read_turing
from neffer.protocol import LoggerConfig

GROUP_OPTIONS = sorted((g.name, p.stem) for g in CONF.iterdir() if g.is_dir()
                       and not g.name.startswith("_") for p in g.glob("*.yaml"))
NESTED_OPTIONS = sorted((f"{g.parent.name}/{g.name}", p.stem) for g in CONF.glob("*/*")
                        if g.is_dir() and g.parent.name != "hydra" for p in g.glob("*.yaml"))
"""Options of the groups inside a block's group (``world/sensors``; the launchers are
test_launchers.py's)."""


# groups that are not a block: the task, and the study's variants (added with +study=...)
EXTRA_GROUPS = {"task", "study"}


def test_the_config_tree_is_the_repositorys_conf():
    assert Path(str(CONF_DIR)).resolve() == CONF.resolve() == ROOT / "conf"
    assert not (Path(neffer.__file__).parent / "conf").exists()  # one tree, not two
    assert build(compose_config()).layout.name == "training"


def test_every_block_has_a_group_with_a_schema():
    groups = {g for g, _ in GROUP_OPTIONS}
    assert groups == set(SCHEMAS) | EXTRA_GROUPS


@pytest.mark.parametrize("group, option", GROUP_OPTIONS + NESTED_OPTIONS)
def test_every_group_option_composes_and_builds(group, option):
    cfg = compose_config(f"{'+' if group == 'study' else ''}{group}={option}")
    parts = build(cfg)
    assert parts.make_agent(2).motor_map.batch_size == 2


def test_defaults_come_from_the_code():
    parts = build(compose_config())
    assert parts.world == WorldConfig()
    assert parts.settle["solver"] == FastSettle()
    # the two documented choices of the experiment's reflexes (docs/reproduction.md)
    assert parts.reflexes == dataclasses.replace(Reflexes(), turn_noise=30.0, approach_gain=0.5)


def test_gammas_follow_the_sensor_ranges():
    parts = build(compose_config("world.obstacle_range=120", "world.target_range=300"))
    assert parts.world.scaling.obstacle == pytest.approx(3 / 120)
    assert parts.world.scaling.target == pytest.approx(3 / 300)


@pytest.mark.parametrize("override, key", [
    ("world.robot_side=-1", "world: WorldConfig.robot_side"),
    ("reflexes.turn_noise=-1", "reflexes: Reflexes.turn_noise"),
    ("perception.d1=-1", "perception: "),
    ("perception.settle.fast.dt_safety=3", "perception.settle.fast: FastSettle.dt_safety"),
    ("perception.settle.solver=magic", "perception.settle.solver"),
    ("perception.settle.grad=magic", "perception.settle: grad must be one of"),
    ("perception.settle.t_max=0", "perception.settle: t_max must be"),
    ("protocol.phase2_iterations=-5", "protocol: ProtocolConfig.phase2_iterations"),
    ("protocol.eval_arenas=[nowhere]", "protocol.eval_arenas: unknown arena 'nowhere'"),
    ("reward.window=0", "reward: RewardFunction.window"),
    ("motor_map.rows=0", "motor_map: MotorMap.rows"),
    ("motor_map.action_high=[90,30]", "motor_map.action_low/action_high"),
    ("seed=-3", "seed must be an int >= 0"),
    ("seed=[1,1]", "seed: the seeds of one run must differ"),
    ("cnn.templates=learned", "cnn.templates must be one of"),
    ("cnn.feature=pixels", "cnn.feature must be one of"),
    ("cnn.tuning.lr=0", "cnn: tuning.lr must be"),
    ("cnn.tuning.every=0", "cnn: tuning.every must be"),
    ("+world.nonexistent=1", "world: "),  # Hydra lets '+' add the key; the build refuses it
    ("eval.starts=0", "eval: SuiteConfig.starts must be an int in [1, 64]"),
    ("eval.first_seed=5", "eval: SuiteConfig.first_seed=5: the procedural layouts' seeds must "
                          "not overlap the training layouts'"),
    ("eval.levels.easy.n_obstacles=-1", "eval: SuiteConfig.levels.easy.n_obstacles must be"),
    ("eval.arenas=[nowhere]", "eval.arenas: unknown arena 'nowhere'"),
])
def test_bad_values_fail_at_build_naming_the_key(override, key):
    cfg = compose_config(override)
    with pytest.raises(ConfigError) as err:
        build(cfg)
    assert str(err.value).startswith(key)


@pytest.mark.parametrize("override, key", [
    ("perception.settle.fast.check_every=often", "check_every"),
    ("perception.d2=abc", "d2"),
    ("world.rays_per_cone=2.5", "rays_per_cone"),
    ("figures=sometimes", "figures"),
])
def test_unknown_keys_and_wrong_types_fail_at_composition(override, key):
    with pytest.raises((ConfigCompositionException, ValidationError, ConfigKeyError)) as err:
        compose_config(override)
    assert key in str(err.value) + str(err.value.__cause__)


def test_solver_options_belong_to_their_solver():
    parts = build(compose_config("perception.settle.fast.kernel=torch"))
    assert parts.settle["solver"] == FastSettle(kernel="torch")
    parts = build(compose_config("perception.settle.solver=odeint",
                                 "perception.settle.odeint.method=rk4"))
    assert parts.settle["solver"].method == "rk4"


def test_seed_list_runs_robots_in_lockstep():
    assert build(compose_config("seed=[3,1,2]")).seeds == [3, 1, 2]


@pytest.mark.parametrize("grad", ["implicit", "unrolled", "adjoint"])
@pytest.mark.parametrize("par", ["turing", "full"])
@pytest.mark.parametrize("obj", ["policy", "readout"])
def test_tuned_composes_with_every_gradient_mode_and_parametrisation(grad, par, obj):
    parts = build(compose_config("cnn=tuned", f"perception.settle.grad={grad}",
                                 f"cnn.tuning.parametrisation={par}",
                                 f"cnn.tuning.objective={obj}"))
    agent = parts.make_agent(2)
    assert agent.tuner is not None and agent.tuner.config.parametrisation == par
    assert agent.settle["grad"] == grad and agent.feature == "tanh"
    assert agent.motor_map.w_in.shape[-1] == 50  # tanh of both layers' 25 cells
    assert agent.net is not parts.net  # the tuner's own copy: the hand-set one stays


def test_tuned_refuses_the_saturated_feature():
    with pytest.raises(ConfigError, match="perception.feature must be 'state' or 'tanh'"):
        build(compose_config("cnn=tuned", "cnn.feature=output"))


@pytest.mark.parametrize("arm", ["tuned", "blackbox"])
def test_lockstep_tuned_seeds_get_a_tuner_and_templates_each(arm):
    parts = build(compose_config(f"cnn={arm}", "seed=[5,6,7]"))
    agent = parts.make_agent(6)  # learners, then their controls
    bank = agent.tuner
    assert isinstance(bank, TunerBank) and len(bank) == 3
    assert [t.robot for t in bank.tuners] == [0, 1, 2]
    assert agent.net is bank.net and agent.net.index.tolist() == [0, 1, 2, 0, 1, 2]
    assert len({id(t.net) for t in bank.tuners} | {id(parts.net)}) == 4  # copies, not shared


def test_random_turing_templates_are_drawn_from_the_seed_inside_the_region():
    draws = {seed: read_turing(build(compose_config("cnn=random_turing", f"seed={seed}")).net.A)
             for seed in (0, 0, 1, 2)}
    assert draws[0] == read_turing(build(compose_config("cnn=random_turing", "seed=0")).net.A)
    assert len({draws[s] for s in (0, 1, 2)}) == 3  # another seed, other templates
    for p in draws.values():
        assert turing_analysis(p.mu, p.eps, p.s, p.d1, p.d2).ok
    lockstep = build(compose_config("cnn=random_turing", "seed=[0,1,2]"))
    bank = lockstep.make_agent(6).net  # learners, then their controls
    assert [read_turing(n.A) for n in bank.nets] == [draws[s] for s in (0, 1, 2)]
    assert bank.index.tolist() == [0, 1, 2, 0, 1, 2]  # each seed perceives with its own draw


@pytest.mark.parametrize("batch", [2, 5, 12])
def test_a_bank_of_robots_repeats_over_a_batch_of_any_size(batch):
    parts = build(compose_config("seed=[0,1,2,3,4,5,6,7,8,9]"))
    nets = [parts.net, copy.deepcopy(parts.net), copy.deepcopy(parts.net)]
    robots = TemplateBank(nets, [2, 0, 1, 1, 0])  # 5 robots' templates (a search's batch)
    agent = dataclasses.replace(parts, net=robots).make_agent(batch)
    assert agent.net.index.tolist() == [[2, 0, 1, 1, 0][j % 5] for j in range(batch)]


def test_handset_on_the_tuned_feature_differs_only_in_the_templates():
    hand = build(compose_config("cnn.feature=tanh"))
    tuned = build(compose_config("cnn=tuned"))
    assert hand.feature == tuned.feature and hand.tuning is None
    assert hand.make_agent(1).motor_map.w_in.shape == tuned.make_agent(1).motor_map.w_in.shape


def test_logger_options_build_their_config():
    assert build(compose_config()).logger == LoggerConfig(name="csv")
    assert build(compose_config("logger=tensorboard",
                                "logger.flush_secs=5")).logger == LoggerConfig("tensorboard", 5)




def _config_dir(tmp_path: Path, **arenas: str) -> Path:
    """A config directory of one's own: ``<tmp>/my_conf/arena/<name>.yaml``."""
    (tmp_path / "my_conf" / "arena").mkdir(parents=True)
    for name, text in arenas.items():
        (tmp_path / "my_conf" / "arena" / f"{name}.yaml").write_text(text)
    return tmp_path / "my_conf"


def test_an_arena_of_a_config_dir_is_an_option_for_training_and_evaluation(tmp_path):
    conf = _config_dir(tmp_path, room=ROOM)
    search = f"hydra.searchpath=[file://{conf}]"  # what --config-dir adds, in compose
    cfg = compose_config(search, "arena=room", "protocol.eval_arenas=[heldout_easy,room]",
                         hydra_node=True)
    assert config_dirs(cfg.hydra)[-1] == str(conf)
    parts = build(cfg, config_dirs=config_dirs(cfg.hydra))
    assert parts.layout.name == "room" and parts.layout.size == (300.0, 300.0)
    assert list(parts.eval_layouts) == ["heldout_easy", "room"]
    assert parts.eval_layouts["room"] == parts.layout
    with pytest.raises(ConfigError, match="^protocol.eval_arenas: unknown arena 'room'"):
        build(cfg)  # without the run's config dirs, the shipped arenas only


def test_a_bad_arena_file_names_the_field(tmp_path):
    bad = ROOM.replace("box: [100, 100, 60, 60]", "box: [100, 100, 60]")
    conf = _config_dir(tmp_path, bad=bad, loose=ROOM.split("\n\n", 1)[1] + "colour: red\n")
    search = f"hydra.searchpath=[file://{conf}]"
    with pytest.raises(ConfigError, match=r"^arena: obstacles\[0\] \(box\): expected 4 numbers"):
        build(compose_config(search, "arena=bad"))
    # without the schema in its defaults, the build still checks every key
    with pytest.raises(ConfigError, match=r"^arena: unknown layout keys \['colour'\]"):
        build(compose_config(search, "arena=loose"))
    with pytest.raises(ConfigError, match=f"unknown arena 'nowhere'.*{conf / 'arena'}"):
        cfg = compose_config(search, "protocol.eval_arenas=[nowhere]", hydra_node=True)
        build(cfg, config_dirs=config_dirs(cfg.hydra))
