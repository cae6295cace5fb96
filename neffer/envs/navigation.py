"""``neffer/Navigation-v0``: the paper's navigation task as a Gymnasium environment.

The simulated square robot of §2.1 in a pymunk arena of §3 (Fig. 3) senses obstacles and
targets; the agent observes the CS vector of eq. (1) and/or the Turing pattern the two-layer
RD-CNN settles to from it (§2.2, Fig. 2b), and chooses ``(turn_deg, forward_px)`` actions. The
unconditioned responses of §2.3 override the agent where a US is sensed (``reflexes=True``), as
in the paper's loop. The reward is a task reward (targets found minus collisions) plus,
optionally, the paper's DRF of eq. (7) from an RF (eq. (2)) that learns online on the USs
(eqs. (3)-(6)) or has fixed weights. See :mod:`neffer.envs.options` for every option,
:mod:`neffer.envs.core` for what one step does, and ``docs/envs.md``.

No episode terminates (the paper's robot navigates for as long as it runs);
``gymnasium.make`` truncates episodes after ``max_episode_steps`` (``TimeLimit``, default
1000 actions).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from neffer.envs.core import NavigationCore, Transition
from neffer.envs.options import NavigationOptions, draw_layout

__all__ = ["NavigationEnv"]

_RENDER_MODES = ("rgb_array",)


class NavigationEnv(gymnasium.Env):
    """One robot of the paper's navigation task (``gymnasium.make("neffer/Navigation-v0",
    arena="training", ...)``); keyword arguments are :class:`NavigationOptions` fields.

    ``observation_space``: ``Box(0, 1, (9,))`` (``observation="cs"``), ``Box(-1, 1, (N, N))``
    (``"pattern"``) or ``Dict(cs=..., pattern=...)`` (``"both"``), float32.
    ``action_space``: ``Box`` of ``(turn_deg, forward_px)`` in the world's limits
    (``action="continuous"``), ``Box(-1, 1, (2,))`` scaled to them (``"normalized"``) or
    ``Discrete(len(turns))`` (``"discrete"``). ``info`` (after reset and every step):
    ``pose`` (3,), ``collision``, ``target_found``, ``found_target``, ``contact`` (7,),
    ``action`` (2,) the action applied, ``us`` (-1: the agent's action; else the reflex's US
    code), ``task_reward``, ``rf``, ``drf`` and, with the pattern, ``converged``.
    """

    metadata = {"render_modes": list(_RENDER_MODES), "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None and render_mode not in _RENDER_MODES:
            raise ValueError(f"NavigationEnv.render_mode must be None or one of "
                             f"{_RENDER_MODES}, got {render_mode!r}")
        self.render_mode = render_mode
        self.options = NavigationOptions.from_kwargs(**options)
        self.observation_space = self.options.observation_space()
        self.action_space = self.options.action_space()
        self.core = NavigationCore(self.options, 1)
        self._stepping = np.ones(1, dtype=bool)
        self._last: Transition | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        """Start an episode. ``seed`` reseeds ``np_random`` (the source of the random start
        pose, the reflexes' escape-turn noise and the online RF's initial weights, which are
        drawn afresh) and builds a fresh pymunk space, so the same seed gives the same
        trajectory whatever ran before. With ``layouts="random"`` every episode is in a new
        random layout drawn from ``np_random``. ``options`` takes no keys."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"NavigationEnv.reset: options takes no keys, got "
                             f"{sorted(options)}")
        if self.options.layouts == "random":
            self.core.new_world(draw_layout(self.options, self.np_random))
        elif seed is not None:
            self.core.new_world()
        t = self.core.start(self._stepping, [self.np_random], np.array([seed is not None]))
        self._last = t
        return t.observation(self.options.observation, 0), t.info(0)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One iteration of the loop (see :mod:`neffer.envs.core`): reflexes or the agent's
        action, the world step, the new observation and the reward. Never terminates."""
        if self._last is None:
            raise RuntimeError("NavigationEnv.step: call reset() first")
        u = self.options.world_actions(action, None)[None]
        t = self.core.step(u, self._stepping, [self.np_random])
        self._last = t
        return (t.observation(self.options.observation, 0), float(t.reward[0]), False, False,
                t.info(0))

    def render(self) -> np.ndarray | None:
        """``render_mode="rgb_array"``: the arena, the robot, its sensor cones and the targets
        (grey while disabled), as an (H, W, 3) uint8 array."""
        if self.render_mode is None:
            return None
        import matplotlib.pyplot as plt

        from neffer.viz.render import draw_arena, draw_robot

        world, opt = self.core.world, self.options
        reading = self.core.reading
        layout = self.core.layout
        w, h = layout.size
        fig, ax = plt.subplots(figsize=(6, 6 * h / w), dpi=64)
        try:
            enabled = world.enabled[0, : len(layout.targets)].tolist()
            draw_arena(ax, layout, opt.world, regions=False, enabled=enabled)
            if reading is not None:
                draw_robot(ax, world.poses[0].tolist(), reading.distance[0].tolist(),
                            opt.world)
            fig.canvas.draw()
            return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        finally:
            plt.close(fig)
