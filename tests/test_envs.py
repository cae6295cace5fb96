"""The Gymnasium environments of neffer.envs: registration, both env checkers for every
observation and action option, option checks, reproducibility, long rollouts (observations in
their space, the robot in the arena), reflexes and rewards, the vector env against single envs
step for step, and a PPO smoke run (the longer run is marked slow)."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip("gymnasium", reason="pip install 'neffer[rl]'")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from neffer import arena_names  # noqa: E402
from neffer.config import build, compose_config  # noqa: E402
from neffer.envs import (  # noqa: E402
    ACTIONS,
    ENV_ID,
    OBSERVATIONS,
    NavigationEnv,
    NavigationVectorEnv,
)
from neffer.reflexes import US_NONE, US_PROXIMITY  # noqa: E402


def parts(*overrides: str):
    """The blocks of the experiment config with ``overrides``, built by the caller (the
    environment composes no config)."""
    return build(compose_config(*overrides))
from neffer.sensing import CS_NAMES  # noqa: E402
from neffer.world.layout import Obstacle, robot_vertices, separation  # noqa: E402

OPTIONS = list(itertools.product(OBSERVATIONS, ACTIONS))
# one small open arena: a target 30 px ahead of the start (inside the proximity range)
NEAR_TARGET = {"size": [200, 200], "targets": [[100, 130]], "start": [100, 100, 90]}
# the same, facing a wall 15 px ahead
NEAR_WALL = {"size": [200, 200], "targets": [], "start": [100, 175, 90]}


def _quiet(fn, *args, **kwargs):
    """Call ``fn`` with the checkers' advice warnings (e.g. "use a normalized Box") silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fn(*args, **kwargs)


def _equal(a, b) -> bool:
    """Exact equality of observations / infos (arrays, dicts of arrays, scalars)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(np.asarray(a), np.asarray(b))


def _rollout(env, seed: int, steps: int, action_seed: int = 0):
    """(observations, rewards, infos) of ``steps`` seeded random actions after reset(seed)."""
    env.action_space.seed(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for _ in range(steps):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        out.append((obs, reward, info))
    return out


# ------------------------------------------------------------------ packaging and registration


def test_core_does_not_import_gymnasium_and_envs_needs_it():
    code = (
        "import sys\n"
        "import neffer\n"
        "assert 'gymnasium' not in sys.modules, 'import neffer imported gymnasium'\n"
        "sys.modules['gymnasium'] = None  # as if it were not installed\n"
        "try:\n"
        "    import neffer.envs\n"
        "except ImportError as exc:\n"
        "    assert \"pip install 'neffer[rl]'\" in str(exc), exc\n"
        "else:\n"
        "    raise AssertionError('neffer.envs imported without gymnasium')\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


@pytest.mark.parametrize("arena", arena_names())
def test_make_builds_the_registered_env_with_a_time_limit(arena):
    env = gymnasium.make(ENV_ID, arena=arena)
    assert isinstance(env.unwrapped, NavigationEnv)
    assert env.spec.max_episode_steps == 1000
    assert env.unwrapped.options.layout.name == arena
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["pose"] == pytest.approx(env.unwrapped.options.layout.start)


def test_episodes_truncate_after_max_episode_steps():
    env = gymnasium.make(ENV_ID, max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


# ------------------------------------------------------------------ checkers and spaces


@pytest.mark.parametrize("observation,action", OPTIONS)
def test_both_env_checkers_pass(observation, action):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker",
                                      reason="pip install 'neffer[rl]'")
    _quiet(check_env, NavigationEnv(observation=observation, action=action))
    _quiet(sb3_checker.check_env, NavigationEnv(observation=observation, action=action))


@pytest.mark.parametrize("options", [
    {"start": "random", "reflexes": False},
    {"drf_weight": 1.0, "rf_weights": [0.1] * 9, "arena": "heldout_hard"},
    {"components": ("world.max_turn=90", "reflexes.turn_noise=0"), "action": "discrete",
     "turns": [-90, 0, 90], "forward": 5},
    {"components": ("world/sensors=front_pair",), "observation": "both"},
])
def test_env_checker_passes_other_options(options):
    if "components" in options:
        options = {**options, "components": parts(*options["components"])}
    _quiet(check_env, NavigationEnv(**options))


def test_components_with_a_template_set_per_seed_are_refused():
    with pytest.raises(ValueError, match=r"components: an environment perceives with one "
                                         r"template set.*\(2 seeds\)"):
        NavigationEnv(components=parts("cnn=random_turing", "seed=[0,1]"))


def test_a_robot_with_extra_sensors_observes_one_cs_per_sensor():
    front_pair = parts("world/sensors=front_pair")
    env = NavigationEnv(components=front_pair)
    assert env.observation_space.shape == (11,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (11,) and env.step(env.action_space.sample())[0].shape == (11,)
    with pytest.raises(ValueError, match=r"rf_weights must be None or 11 finite floats in the "
                                         r"order \('F', .*'FML', 'FMR', 'T', 'O'\)"):
        NavigationEnv(components=front_pair, rf_weights=[0.0] * 9)


def test_render_rgb_array():
    env = NavigationEnv(render_mode="rgb_array")
    _quiet(check_env, env)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


def test_spaces_have_the_bounds_of_the_cs_the_pattern_and_the_world():
    back4 = parts("world.max_back=4")
    env = NavigationEnv(observation="both", components=back4)
    cs, pattern = env.observation_space["cs"], env.observation_space["pattern"]
    assert cs.shape == (len(CS_NAMES),) and (cs.low == 0).all() and (cs.high == 1).all()
    assert pattern.shape == (5, 5) and (pattern.low == -1).all() and (pattern.high == 1).all()
    assert cs.dtype == pattern.dtype == np.float32
    box = env.action_space
    assert box.low.tolist() == [-180, -4] and box.high.tolist() == [180, 10]
    norm = NavigationEnv(action="normalized", components=back4).options
    assert norm.world_actions([1, 1], None).tolist() == [180, 10]
    assert norm.world_actions([[-1, -1], [0.5, -0.5]], 2).tolist() == [[-180, -4], [90, -2]]
    assert norm.world_actions([3, -7], None).tolist() == [180, -4]  # clipped to [-1, 1]
    disc = NavigationEnv(action="discrete", turns=[-30, 0, 30], forward=6)
    assert disc.action_space.n == 3
    assert disc.options.world_actions(np.int64(2), None).tolist() == [30, 6]
    assert NavigationEnv(action="discrete").options.turn_table[:, 1].tolist() == [8.0] * 7


# ------------------------------------------------------------------ checks of options, actions


@pytest.mark.parametrize("options,message", [
    ({"observation": "x"}, r"observation must be one of \('cs', 'pattern', 'both'\), got 'x'"),
    ({"action": "box"}, r"action must be one of \('continuous', 'normalized', 'discrete'\)"),
    ({"start": "anywhere"}, r"start must be one of \('layout', 'random'\), got 'anywhere'"),
    ({"layouts": "new"}, r"layouts must be one of \('fixed', 'random'\), got 'new'"),
    ({"arena": "nowhere"}, r"arena must be one of \('heldout_easy', 'heldout_hard', "
                           r"'training'\) or a layout, got 'nowhere'"),
    ({"arena": {"size": [100, 100], "start": [5, 5, 0]}}, r"arena: start"),
    ({"reflexes": 1}, r"reflexes must be a bool \(True or False\), got 1"),
    ({"turns": [0, 200]}, r"turns must be a non-empty sequence of finite turns in "
                          r"\[-180, 180\] degrees"),
    ({"turns": []}, r"turns must be a non-empty"),
    ({"forward": 11}, r"forward must be a finite float in \[-10, 10\], got 11"),
    ({"target_reward": -1}, r"target_reward must be a finite float in \[0, inf\)"),
    ({"collision_penalty": math.nan}, r"collision_penalty must be a finite float"),
    ({"drf_weight": "1"}, r"drf_weight must be a finite float"),
    ({"rf_weights": [0.0] * 8}, r"rf_weights must be None or 9 finite floats"),
    ({"components": "world.max_turn=90"}, r"components must be the built blocks of a config "
                                          r"\(neffer.config.build\(cfg\)\), got str"),
    ({"overrides": ["world.max_turn=90"]}, r"unknown NavigationEnv options \['overrides'\]"),
    ({"speed": 3}, r"unknown NavigationEnv options \['speed'\]"),
    ({"render_mode": "human"}, r"render_mode must be None or one of \('rgb_array',\)"),
])
def test_bad_options_are_refused_with_the_option_named(options, message):
    with pytest.raises(ValueError, match=message):
        NavigationEnv(**options)


@pytest.mark.parametrize("kwargs,message", [
    ({"num_envs": 0}, r"num_envs must be an int in \[1, inf\), got 0"),
    ({"num_envs": 2, "max_episode_steps": 0}, r"max_episode_steps must be an int in \[1"),
    ({"num_envs": 2, "observation": "y"}, r"observation must be one of"),
    ({"num_envs": 2, "layouts": "random"}, r"NavigationVectorEnv.layouts must be 'fixed'"),
])
def test_bad_vector_options_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NavigationVectorEnv(**kwargs)


@pytest.mark.parametrize("action_kind,bad", [
    ("continuous", [1.0, 2.0, 3.0]), ("continuous", [math.nan, 0.0]), ("continuous", "go"),
    ("normalized", [[0.0, 0.0]]), ("discrete", 7), ("discrete", -1), ("discrete", 1.5),
])
def test_bad_actions_are_refused(action_kind, bad):
    env = NavigationEnv(action=action_kind)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.step(bad)


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        NavigationEnv().step([0.0, 5.0])
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        NavigationVectorEnv(2).step(np.zeros((2, 2)))


# ------------------------------------------------------------------ reproducibility


@pytest.mark.parametrize("options", [
    {"observation": "both"}, {"observation": "cs", "start": "random", "action": "discrete"},
    {"observation": "pattern", "action": "normalized", "drf_weight": 0.5},
])
def test_same_seed_same_trajectory(options):
    first = _rollout(NavigationEnv(**options), seed=3, steps=150)
    again = _rollout(NavigationEnv(**options), seed=3, steps=150)
    assert all(_equal(a, b) for a, b in zip(first, again, strict=True))
    # the same env, reset with the seed after another run, repeats it too
    env = NavigationEnv(**options)
    _rollout(env, seed=11, steps=80, action_seed=5)
    assert all(_equal(a, b) for a, b in zip(first, _rollout(env, seed=3, steps=150),
                                            strict=True))
    # another seed: other RF weights (and start, escape noise), so another run
    other = _rollout(NavigationEnv(**options), seed=4, steps=150)
    assert not all(_equal(a[2]["rf"], b[2]["rf"]) for a, b in zip(first, other, strict=True))


def test_random_layouts_give_a_new_arena_each_episode_and_repeat_with_the_seed():
    env = NavigationEnv(layouts="random", start="random")
    seen = []
    for seed in (0, None, None, 0):
        env.reset(seed=seed)
        lay = env.core.layout
        assert lay.size == env.options.layout.size
        assert env.observation_space.contains(env.step(env.action_space.sample())[0])
        seen.append(tuple(repr(ob.spec) for ob in lay.obstacles))
    assert len(set(seen[:3])) == 3  # every episode in another layout
    assert seen[3] == seen[0]  # the same seed, the same layout
    fixed = NavigationEnv()
    fixed.reset(seed=0)
    assert fixed.core.layout is fixed.options.layout


# ------------------------------------------------------------------ long rollouts


def _inside_arena(layout, pose, side: float, slop: float = 0.5) -> bool:
    """The robot's square lies in the arena and overlaps no obstacle by more than ``slop``
    px (the solver lets a pushed body sink in ~0.1 px)."""
    corners = robot_vertices(*pose, side)
    w, h = layout.size
    if corners.min() < -slop or (corners[:, 0] > w + slop).any() or \
            (corners[:, 1] > h + slop).any():
        return False
    robot = Obstacle("polygon", tuple(map(tuple, corners)), -1)
    return all(separation(robot, ob) >= -slop for ob in layout.obstacles)


@pytest.mark.parametrize("options", [
    {"observation": "both", "arena": "training"},
    {"observation": "both", "arena": "heldout_hard", "reflexes": False, "start": "random"},
])
def test_long_random_rollout_stays_in_the_spaces_and_the_arena(options):
    env = NavigationEnv(**options)
    env.action_space.seed(1)
    obs, info = env.reset(seed=1)
    layout, side = env.options.layout, env.options.world.robot_side
    collisions = 0
    for _ in range(1200):
        assert env.observation_space.contains(obs)
        assert _inside_arena(layout, info["pose"], side), info["pose"]
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated and not truncated and math.isfinite(reward)
        collisions += info["collision"]
    assert collisions > 0  # the rollout did push into walls and obstacles


# ------------------------------------------------------------------ reflexes and rewards


def test_reflexes_override_the_agent_where_a_us_is_sensed():
    env = NavigationEnv(arena=NEAR_TARGET, target_reward=2.0)
    obs, info = env.reset(seed=0)
    found = False
    for _ in range(10):
        obs, reward, _, _, info = env.step([90.0, -10.0])  # the agent backs off, turning
        assert info["us"] == US_PROXIMITY  # the target stays in proximity: approach
        if info["target_found"]:
            found = True
            assert reward == 2.0 and info["task_reward"] == 2.0 and info["found_target"] == 0
            break
    assert found
    # without reflexes the agent's action (clipped by the world) is what is applied
    env = NavigationEnv(arena=NEAR_TARGET, reflexes=False)
    env.reset(seed=0)
    info = env.step([400.0, -3.0])[4]
    assert info["us"] == US_NONE and info["action"].tolist() == [180.0, -3.0]


def test_collisions_cost_the_collision_penalty_and_trigger_escape():
    env = NavigationEnv(arena=NEAR_WALL, collision_penalty=0.5, reflexes=True)
    env.reset(seed=0)
    rewards, us = [], []
    for _ in range(4):
        _, reward, _, _, info = env.step([0.0, 10.0])  # straight into the wall
        rewards.append(reward)
        us.append(info["us"])
        assert reward == -0.5 * info["collision"]
    assert -0.5 in rewards
    assert any(0 <= u < US_PROXIMITY for u in us)  # an escape reflex followed the contact


def test_fixed_rf_weights_give_eq2_and_eq7():
    weights = np.linspace(-0.5, 0.4, 9)
    env = NavigationEnv(rf_weights=weights.tolist(), drf_weight=3.0)
    obs, info = env.reset(seed=2)
    assert info["drf"] == 0.0
    prev = obs
    for a in np.random.default_rng(0).uniform([-180, -10], [180, 10], (60, 2)):
        obs, reward, _, _, info = env.step(a)
        rf = -(weights * obs.astype(np.float64)).sum()
        assert info["rf"] == pytest.approx(rf, abs=1e-12)  # eq. (2)
        drf = -(weights * obs.astype(np.float64)).sum() + (weights * prev).sum()
        assert info["drf"] == pytest.approx(drf, abs=1e-12)  # eq. (7)
        assert reward == pytest.approx(info["task_reward"] + 3.0 * info["drf"], abs=1e-12)
        prev = obs.astype(np.float64)
    assert torch.equal(env.core.rf.m[0], torch.tensor(weights))  # never learned


def test_online_rf_learns_on_uss_and_is_redrawn_on_a_seeded_reset():
    env = NavigationEnv(arena="heldout_hard", reflexes=True)
    env.reset(seed=5)
    env.action_space.seed(5)  # the random actions too: an unseeded walk may meet no US
    m0 = env.core.rf.m.clone()
    assert (m0.abs() <= env.core.rf.init_range).all()
    for _ in range(400):
        env.step(env.action_space.sample())
    assert int(env.core.rf.n_updates[0]) > 0 and not torch.equal(env.core.rf.m, m0)
    env.reset()  # unseeded: the learned weights carry over
    assert not torch.equal(env.core.rf.m, m0)
    env.reset(seed=5)
    assert torch.equal(env.core.rf.m, m0)


# ------------------------------------------------------------------ the vector env


def _same_infos(a: dict, b: dict) -> bool:
    """Vector infos equal: the same keys and masks, and the same values where a mask is set
    (Gymnasium leaves the values of unmasked rows unspecified)."""
    if a.keys() != b.keys():
        return False
    for key in a:
        if key.startswith("_"):
            continue
        mask = a[f"_{key}"]
        if not (np.array_equal(mask, b[f"_{key}"]) and _equal(a[key][mask], b[key][mask])):
            return False
    return True


@pytest.mark.parametrize("options", [
    {"observation": "both", "action": "continuous", "start": "random"},
    {"observation": "cs", "action": "discrete", "start": "random", "drf_weight": 1.0},
    {"observation": "pattern", "action": "normalized", "reflexes": False,
     "arena": "heldout_hard", "start": "random"},
])
def test_vector_env_matches_single_envs_step_for_step(options):
    n, limit, steps = 4, 23, 150
    vec = NavigationVectorEnv(n, max_episode_steps=limit, **options)
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, max_episode_steps=limit, **options)] * n)
    assert vec.single_observation_space == sync.single_observation_space
    assert vec.single_action_space == sync.single_action_space
    obs_v, info_v = vec.reset(seed=7)
    obs_s, info_s = sync.reset(seed=7)
    assert _equal(obs_v, obs_s) and _equal(info_v, info_s)
    # each world's motion is its own: the rows are single envs, bit for bit, as they are
    vec.action_space.seed(0)
    truncated, collisions, found, us = 0, 0, 0, []
    for k in range(steps):
        if k == 30:  # rows 0 and 2 start anew (seeded): from here on the rows are out of step
            mask = np.array([True, False, True, False])
            seeds = [70, None, 72, None]
            out_v = vec.reset(seed=seeds, options={"reset_mask": mask.copy()})
            out_s = sync.reset(seed=seeds, options={"reset_mask": mask.copy()})
            assert _equal(out_v[0], out_s[0]) and _same_infos(out_v[1], out_s[1])
        actions = vec.action_space.sample()
        out_v = vec.step(actions)
        out_s = sync.step(actions)
        for a, b in zip(out_v[:4], out_s[:4], strict=True):
            assert _equal(a, b)
        assert _same_infos(out_v[4], out_s[4])
        assert vec.observation_space.contains(out_v[0])
        info = out_v[4]
        truncated += int(out_v[3].sum())
        collisions += int(info["collision"].sum())
        found += int(info["target_found"].sum())
        us.append(info["us"])
    us = np.concatenate(us)
    # every row ran several episodes (next-step autoreset) and met the USs on the way
    assert truncated >= n * (steps // (limit + 1) - 1)
    assert collisions > 0
    if options.get("reflexes", True):  # escapes (with their noise) and approaches happened
        assert found > 0 and ((us >= 0) & (us < US_PROXIMITY)).any() and \
            (us == US_PROXIMITY).any()


def test_vector_env_of_one_matches_a_single_env():
    options = {"observation": "both", "start": "random"}
    vec = NavigationVectorEnv(1, max_episode_steps=30, **options)
    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, max_episode_steps=30, **options)])
    assert _equal(vec.reset(seed=1), sync.reset(seed=1))
    vec.action_space.seed(2)
    for _ in range(100):
        actions = vec.action_space.sample()
        assert all(_equal(a, b) for a, b in zip(vec.step(actions), sync.step(actions),
                                                strict=True))


def test_vector_env_partial_reset_touches_only_the_masked_rows():
    vec = NavigationVectorEnv(3, observation="cs", start="random")
    vec.reset(seed=0)
    for _ in range(20):
        obs, *_ = vec.step(vec.action_space.sample())
    rf_before = vec.core.rf.state_dict()
    rf_before = {k: v.clone() for k, v in rf_before.items()}
    mask = np.array([False, True, False])
    obs2, info = vec.reset(seed=[None, 42, None], options={"reset_mask": mask})
    assert np.array_equal(obs2[~mask], obs[~mask]) and info["_pose"].tolist() == mask.tolist()
    single_obs, single_info = NavigationEnv(observation="cs", start="random").reset(seed=42)
    assert np.array_equal(obs2[1], single_obs)
    assert np.array_equal(info["pose"][1], single_info["pose"])
    for k, v in vec.core.rf.state_dict().items():
        assert torch.equal(v[~torch.from_numpy(mask)], rf_before[k][~torch.from_numpy(mask)])


def test_make_vec_builds_the_vector_env():
    vec = gymnasium.make_vec(ENV_ID, num_envs=3, observation="pattern")
    assert isinstance(vec, NavigationVectorEnv) and vec.max_episode_steps == 1000
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 5, 5)
    obs, rewards, terminations, truncations, infos = vec.step(vec.action_space.sample())
    assert rewards.shape == terminations.shape == truncations.shape == (3,)
    assert infos["pose"].shape == (3, 3) and infos["_pose"].all()


# ------------------------------------------------------------------ stable-baselines3


def test_ppo_smoke_run():
    sb3 = pytest.importorskip("stable_baselines3", reason="pip install 'neffer[rl]'")
    torch.manual_seed(0)  # SB3's policy initialisation uses torch's global generator
    env = gymnasium.make(ENV_ID, action="normalized", max_episode_steps=100)
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0,
                    device="cpu", policy_kwargs={"net_arch": [32]})
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256


@pytest.mark.slow
@pytest.mark.parametrize("observation", ["cs", "both"])
def test_ppo_run(observation):
    sb3 = pytest.importorskip("stable_baselines3", reason="pip install 'neffer[rl]'")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    envs = make_vec_env(ENV_ID, n_envs=4, seed=0, env_kwargs={
        "observation": observation, "action": "normalized", "start": "random",
        "max_episode_steps": 500})
    policy = "MultiInputPolicy" if observation == "both" else "MlpPolicy"
    model = sb3.PPO(policy, envs, n_steps=256, seed=0, device="cpu")
    model.learn(total_timesteps=20_000)
    mean, std = evaluate_policy(model, envs, n_eval_episodes=4)
    assert math.isfinite(mean) and math.isfinite(std)


def test_envs_share_no_mutable_block_unless_given_the_same_components():
    a, b = NavigationEnv(observation="pattern"), NavigationEnv(observation="pattern")
    assert a.options.net is not b.options.net  # each default env builds its own RD-CNN
    given = parts()
    c, d = (NavigationEnv(observation="pattern", components=given) for _ in range(2))
    assert c.options.net is d.options.net is given.net  # shared by the caller's choice


def test_the_env_composes_no_config():
    # Hydra stays in the app: the environment's modules import neither Hydra nor the
    # composition of the config tree (the default blocks come built, from neffer.config)
    import ast
    from pathlib import Path

    import neffer.envs

    for path in Path(neffer.envs.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not name.startswith(("hydra", "omegaconf", "neffer.config.groups")), \
                    (path.name, name)
            if isinstance(node, ast.ImportFrom) and node.module == "neffer.config":
                assert {a.name for a in node.names} <= {"default_components"}, path.name
