"""A trained agent of the Gymnasium environment as a :class:`~neffer.policies.Policy`: the loop
asks it for an action where no reflex fires, showing it what the environment shows it.

:class:`ModelPolicy` wraps anything with stable-baselines3's ``predict(obs, deterministic=True)``
(PPO, DQN, a random policy of the same spaces): its observation is the CS vector and/or the
settled pattern of the loop's reading (``NavigationOptions.observation``, float32 as the env
gives them), its action goes through ``NavigationOptions.world_actions``. Because the env's
observation after a step is the reading the loop senses at the start of the next iteration,
a robot evaluated through this policy meets what it met in training.

:func:`model_agents` builds, for the evaluation (``neffer.evaluation.run_suite``), the agents
of a model's robots beside a reflex-only control and the designed robot on the same episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from neffer.designed import DesignedController
from neffer.envs.options import NavigationOptions
from neffer.loop import Agent
from neffer.policies import Decision, DesignedPolicy, Observation, Policy

__all__ = ["ModelPolicy", "model_agents"]


class ModelPolicy(Policy):
    """A trained model (``model.predict(obs, deterministic=True) -> (actions, state)``) acting
    through the environment's observation and action spaces (``options``)."""

    def __init__(self, model: Any, options: NavigationOptions,
                 deterministic: bool = True) -> None:
        if not callable(getattr(model, "predict", None)):
            raise ValueError(f"ModelPolicy: the model must have predict(obs, deterministic) "
                             f"(a stable-baselines3 model), got {type(model).__name__}")
        self.model, self.options, self.deterministic = model, options, deterministic

    def _observation(self, obs: Observation) -> Any:
        cs = obs.reading.cs.to(torch.float32).numpy()
        kind = self.options.observation
        if kind == "cs":
            return cs
        if obs.settled is None:
            raise ValueError(f"ModelPolicy: observation={kind!r} needs the settled pattern "
                             f"(build the Agent with the options' net)")
        pattern = obs.settled.pattern.to(torch.float32).numpy()
        return pattern if kind == "pattern" else {"cs": cs, "pattern": pattern}

    def __call__(self, obs: Observation) -> Decision:
        actions, _ = self.model.predict(self._observation(obs), deterministic=self.deterministic)
        b = obs.reading.cs.shape[0]
        u = self.options.world_actions(np.asarray(actions), b)
        return Decision(torch.from_numpy(np.ascontiguousarray(u, dtype=np.float64)))


def model_agents(model: Any, options: NavigationOptions,
                 designed: DesignedController | None = None) -> Callable[[int], Agent]:
    """``make_agent(B)`` of the evaluation for a model's robots: the options' reflexes (and,
    for pattern observations, its RD-CNN), the policies ``"model"`` (the model) and
    ``"designed"`` (the hand-designed controller, the ceiling); a robot with no policy is the
    reflex-only control."""
    policy = ModelPolicy(model, options)
    ceiling = DesignedPolicy(designed)

    def make(batch_size: int) -> Agent:
        return Agent(reflexes=options.reflex_rules, net=options.net if options.pattern else None,
                     settle=dict(options.settle),
                     policies={"model": policy, "designed": ceiling})

    return make
