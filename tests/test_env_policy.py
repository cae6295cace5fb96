"""A trained model of the Gymnasium environment as a policy of the loop, on the suites."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import DQN, PPO  # noqa: E402

from neffer import Entrant, WorldBatch, load_arena, run_suite  # noqa: E402
from neffer.envs import NavigationEnv, NavigationOptions, model_agents  # noqa: E402
from neffer.evaluation import SuiteConfig, build_suite  # noqa: E402


class Recorder:
    """A model that turns right by half its range and records what it was shown."""

    def __init__(self):
        self.seen = []

    def predict(self, obs, deterministic=True):
        self.seen.append(obs)
        b = len(obs["cs"] if isinstance(obs, dict) else obs)
        return np.tile(np.array([[0.5, 1.0]], dtype=np.float32), (b, 1)), None


@pytest.mark.parametrize("observation", ["cs", "pattern", "both"])
def test_the_model_sees_what_the_env_shows_and_acts_through_its_action_space(observation):
    options = NavigationOptions(observation=observation, action="normalized")
    model = Recorder()
    episodes = build_suite(SuiteConfig(arenas=("training",), layouts=0, starts=1,
                                       iterations=3), options.world, load_arena)
    ev = run_suite(model_agents(model, options), [Entrant("model", 0, 0, "model")], episodes,
                   options.world, keep_paths=lambda i, ep: True)
    env = NavigationEnv(observation=observation, action="normalized")
    first, _ = env.reset(seed=0)  # the training arena from its own start: the same reading
    shown = model.seen[0]
    if observation == "both":
        assert np.array_equal(shown["cs"][0], first["cs"])
        assert np.array_equal(shown["pattern"][0], first["pattern"])
    else:
        assert np.array_equal(shown[0], first) and shown.dtype == np.float32
    world = WorldBatch(load_arena("training"), batch_size=1)
    step = world.step(np.array([[0.5 * options.world.max_turn, options.world.max_forward]]))
    assert np.allclose(ev.paths[(0, 0)][0, :2], step.pose[0, :2].numpy())
    assert len(ev.records) == 1


@pytest.mark.parametrize("algo", [PPO, DQN])
def test_an_sb3_model_runs_the_suite_beside_its_control_and_designed_robot(algo):
    action = "discrete" if algo is DQN else "normalized"
    options = NavigationOptions(action=action)
    model = algo("MlpPolicy", NavigationEnv(action=action), seed=0, device="cpu")
    episodes = build_suite(SuiteConfig(arenas=("heldout_easy",), layouts=1, starts=1,
                                       iterations=40), options.world, load_arena)
    entrants = [Entrant("model", 3, 0, "model"), Entrant("control", 3, 0, None),
                Entrant("designed", 3, 0, "designed")]
    batch = run_suite(model_agents(model, options), entrants, episodes, options.world)
    alone = run_suite(model_agents(model, options), entrants[:1], episodes[-1:],
                      options.world)
    assert alone.records[0] == batch.records[len(episodes) - 1]
    assert {r["agent"] for r in batch.records} == {"model", "control", "designed"}
