"""Pictures of a run: the arena, the robot and its sensor cones, run GIFs and the pattern
gallery (``render``), and the RF weight history and trajectory plots of the summary
(``plots``). matplotlib draws them off-screen (the Agg backend)."""

from neffer.viz.plots import eval_trajectories_png, rf_weights_png, trajectory_png
from neffer.viz.render import arena_png, draw_arena, draw_robot, pattern_gallery, run_gif

__all__ = ["arena_png", "draw_arena", "draw_robot", "eval_trajectories_png", "pattern_gallery",
           "rf_weights_png", "run_gif", "trajectory_png"]
