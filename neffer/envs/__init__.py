"""Gymnasium environments of the paper's navigation task (needs ``pip install 'neffer[rl]'``).

``import neffer.envs`` registers ``neffer/Navigation-v0``::

    import gymnasium
    import neffer.envs

    env = gymnasium.make("neffer/Navigation-v0", arena="training", observation="pattern")
    envs = gymnasium.make_vec("neffer/Navigation-v0", num_envs=16)  # NavigationVectorEnv

The robot, its sensors and the arenas are the experiment's (paper §2.1, §3); observations are
the CS vector of eq. (1) and/or the RD-CNN's settled Turing pattern (§2.2); the reflexes of
§2.3 override the agent where a US is sensed; the reward is a task reward plus, optionally,
the DRF of eq. (7). Modules:

* :mod:`neffer.envs.options`: :class:`NavigationOptions`, the options, their checks, the spaces;
* :mod:`neffer.envs.core`: :class:`NavigationCore`, one step of B robots (both envs run it);
* :mod:`neffer.envs.navigation`: :class:`NavigationEnv`, the single environment;
* :mod:`neffer.envs.vector`: :class:`NavigationVectorEnv`, N robots in one ``WorldBatch``;
* :mod:`neffer.envs.policy`: :class:`ModelPolicy`, a trained model (stable-baselines3) as a
  policy of the loop, for the evaluation on the experiment's suites.

See ``docs/envs.md``. The core package does not import this subpackage.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise ImportError("neffer.envs needs Gymnasium (and stable-baselines3 for the baselines): "
                      "pip install 'neffer[rl]'") from exc

from neffer.envs.core import NavigationCore, Transition
from neffer.envs.navigation import NavigationEnv
from neffer.envs.options import (
    ACTIONS,
    DEFAULT_MAX_EPISODE_STEPS,
    DEFAULT_TURNS,
    LAYOUTS,
    OBSERVATIONS,
    STARTS,
    NavigationOptions,
)
from neffer.envs.policy import ModelPolicy, model_agents
from neffer.envs.vector import NavigationVectorEnv

__all__ = ["ENV_ID", "ACTIONS", "DEFAULT_MAX_EPISODE_STEPS", "DEFAULT_TURNS", "LAYOUTS",
           "OBSERVATIONS", "STARTS", "ModelPolicy", "NavigationCore", "NavigationEnv",
           "NavigationOptions", "NavigationVectorEnv", "Transition", "model_agents"]

ENV_ID = "neffer/Navigation-v0"
"""The registered id."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="neffer.envs.navigation:NavigationEnv",
                       vector_entry_point="neffer.envs.vector:NavigationVectorEnv",
                       max_episode_steps=DEFAULT_MAX_EPISODE_STEPS)
