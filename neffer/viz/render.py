"""Pictures of the world (paper Fig. 3): arena PNGs with target visibility regions and
trajectories, and GIFs of run segments with the robot and its sensor cones.

Uses matplotlib's Agg backend (no display) and pillow for GIFs.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches  # noqa: E402
from PIL import Image  # noqa: E402

from neffer.world import Layout, WorldConfig  # noqa: E402
from neffer.world.layout import robot_vertices  # noqa: E402

_OBSTACLE = dict(facecolor="0.45", edgecolor="0.15", linewidth=0.8, zorder=3)


def draw_arena(ax: plt.Axes, layout: Layout, config: WorldConfig, regions: bool = True,
                enabled: Sequence[bool] | None = None) -> None:
    """Walls, obstacles, targets and (optionally) each target's visibility regions: the disc
    where the distance/orientation sensors see it (``target_range``) and the one where the
    proximity sensor does (``proximity_range``), both clipped to the arena. Target sensors see
    through obstacles, so the regions are plain discs."""
    w, h = layout.size
    ax.set_xlim(-8, w + 8)
    ax.set_ylim(-8, h + 8)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    frame = patches.Rectangle((0, 0), w, h, fill=False, edgecolor="0.1", linewidth=3, zorder=4)
    ax.add_patch(frame)
    for o in layout.obstacles:
        if o.kind == "circle":
            x, y, r = o.circle
            ax.add_patch(patches.Circle((x, y), r, **_OBSTACLE))
        else:
            ax.add_patch(patches.Polygon(o.vertices, closed=True, **_OBSTACLE))
    for k, (tx, ty) in enumerate(layout.targets):
        on = True if enabled is None else bool(enabled[k])
        if regions:
            for rad, color, alpha in ((config.target_range, "tab:orange", 0.10),
                                      (config.proximity_range, "tab:red", 0.25)):
                disc = patches.Circle((tx, ty), rad, facecolor=color, alpha=alpha,
                                      edgecolor=color, linewidth=0.6, zorder=1)
                ax.add_patch(disc)
                disc.set_clip_path(frame)
        ax.plot(tx, ty, marker="*", markersize=12, zorder=5,
                color="tab:red" if on else "0.6", markeredgecolor="k", markeredgewidth=0.5)


def arena_png(path: str | Path, layout: Layout, config: WorldConfig | None = None,
              trajectory: np.ndarray | None = None, found: np.ndarray | None = None,
              title: str | None = None, dpi: int = 110) -> Path:
    """Write a PNG of the arena with each target's visibility regions (as Fig. 3) and an
    optional robot trajectory (N, 2 or 3) drawn over it; ``found`` (M, 2) marks where targets
    were found. Returns the path."""
    config = config or WorldConfig()
    w, h = layout.size
    fig, ax = plt.subplots(figsize=(7.5, 7.5 * h / w + 0.4))
    draw_arena(ax, layout, config)
    if trajectory is not None and len(trajectory):
        tr = np.asarray(trajectory)
        ax.plot(tr[:, 0], tr[:, 1], color="tab:blue", linewidth=0.9, alpha=0.8, zorder=6)
        ax.plot(*tr[0, :2], "o", color="tab:green", markersize=6, zorder=7, label="start")
        ax.plot(*tr[-1, :2], "s", color="tab:blue", markersize=6, zorder=7, label="end")
    if found is not None and len(found):
        f = np.asarray(found)
        ax.plot(f[:, 0], f[:, 1], "x", color="k", markersize=8, zorder=7, label="target found")
    handles = [patches.Patch(color="tab:orange", alpha=0.3, label="distance sensor region"),
               patches.Patch(color="tab:red", alpha=0.4, label="proximity sensor region")]
    ax.legend(handles=handles + ax.get_legend_handles_labels()[0], loc="upper center",
              bbox_to_anchor=(0.5, -0.01), ncol=3, fontsize=8, frameon=False)
    ax.set_title(title or f"arena '{layout.name}'", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def draw_robot(ax: plt.Axes, pose: Sequence[float], distance: Sequence[float],
                config: WorldConfig) -> None:
    x, y, heading = pose
    side = config.robot_side
    ax.add_patch(patches.Polygon(robot_vertices(x, y, heading, side), closed=True,
                                 facecolor="tab:blue", edgecolor="k", zorder=8))
    th = math.radians(heading)
    c, s = math.cos(th), math.sin(th)
    nose = (x + c * side * 0.5, y + s * side * 0.5)
    ax.plot([x, nose[0]], [y, nose[1]], color="w", linewidth=1.5, zorder=9)
    for (px, py, ang), d in zip(config.sensor_places.values(), distance, strict=True):
        ox = x + (c * px - s * py) * side / 2
        oy = y + (s * px + c * py) * side / 2
        hit = math.isfinite(d)
        reach = d if hit else config.obstacle_range
        a = heading + ang
        ax.add_patch(patches.Wedge((ox, oy), max(reach, 0.5), a - config.cone_half_angle,
                                   a + config.cone_half_angle, facecolor="tab:red" if hit
                                   else "tab:cyan", alpha=0.35 if hit else 0.15, zorder=7))


def _frame(fig: plt.Figure, dpi: int) -> Image.Image:
    """The figure as it is now, as one palette frame of a GIF."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    buf.seek(0)
    return Image.open(buf).convert("P", palette=Image.ADAPTIVE)


def _save_gif(path: str | Path, frames: list[Image.Image], fps: int) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps),
                   loop=0, optimize=False)
    return path


def run_gif(path: str | Path, layout: Layout, poses: np.ndarray, distances: np.ndarray,
            enabled: np.ndarray | None = None, config: WorldConfig | None = None,
            every: int = 1, fps: int = 12, dpi: int = 70, tail: int = 60) -> Path:
    """Write a GIF of a run segment: one frame per ``every`` iterations with the robot, its
    sensor cones (red up to the hit when the sensor sees an obstacle, cyan out to the
    range when it sees none), the recent trajectory and the targets (grey while disabled).

    ``poses`` (N, 3), ``distances`` (N, S) the obstacle readings at each pose, ``enabled``
    (N, T) the target mask. Returns the path.
    """
    config = config or WorldConfig()
    poses = np.asarray(poses)
    distances = np.asarray(distances)
    w, h = layout.size
    frames: list[Image.Image] = []
    fig, ax = plt.subplots(figsize=(6, 6 * h / w))
    for i in range(0, len(poses), max(1, every)):
        ax.clear()
        draw_arena(ax, layout, config, regions=False,
                    enabled=None if enabled is None else enabled[i])
        seg = poses[max(0, i - tail): i + 1]
        ax.plot(seg[:, 0], seg[:, 1], color="tab:blue", linewidth=0.8, alpha=0.6, zorder=6)
        draw_robot(ax, poses[i], distances[i], config)
        ax.set_title(f"iteration {i}", fontsize=9)
        frames.append(_frame(fig, dpi))
    plt.close(fig)
    return _save_gif(path, frames, fps)


def pattern_gallery(path: str | Path, patterns: Sequence, counts: Sequence[int],
                    total: int, cols: int = 8) -> Path:
    """A PNG grid of first-layer patterns (each (N, N), values in {-1, 0, 1}, row 0 at the
    robot's front), titled with how often each occurred among ``total`` inputs."""
    n = max(len(patterns), 1)
    cols = min(cols, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(1.3 * cols, 1.45 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, pat, count in zip(axes.flat, patterns, counts, strict=False):
        ax.imshow(np.asarray(pat, dtype=float), cmap="RdBu_r", vmin=-1, vmax=1)
        ax.set_title(f"{count / total:.1%}", fontsize=8)
    fig.suptitle(f"most frequent settled first-layer patterns ({total} inputs)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_ROBOT_COLOURS = {"learner": "tab:blue", "control": "tab:gray"}


def watch_gif(path: str | Path, played: Any, every: int = 2, fps: int = 12, dpi: int = 72,
              tail: int = 80) -> Path:
    """The animation of ``neffer.watch``: per frame (one per ``every`` iterations) the arena
    with the learner (blue) and its reflex-only control (grey), their last ``tail`` steps and
    their counts so far, and beside it the learner's settled first-layer pattern and its motor
    map's lattice with the winner unit marked. ``played``: a :class:`neffer.watch.Played`.
    Returns the path."""
    layout, config = played.layout, played.world
    w, h = layout.size
    rows, cols = played.lattice
    frames: list[Image.Image] = []
    fig = plt.figure(figsize=(9.6, 5.2))
    grid = fig.add_gridspec(2, 2, width_ratios=(2.2, 1.0))
    ax, ax_p, ax_m = fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[0, 1]), \
        fig.add_subplot(grid[1, 1])
    counts = np.cumsum(played.found, axis=0), np.cumsum(played.collided, axis=0)
    for i in range(0, len(played.poses), max(1, every)):
        for a in (ax, ax_p, ax_m):
            a.clear()
        draw_arena(ax, layout, config, regions=False, enabled=played.enabled[i, 0])
        for r, name in enumerate(("learner", "control")):
            seg = played.poses[max(0, i - tail): i + 1, r]
            ax.plot(seg[:, 0], seg[:, 1], color=_ROBOT_COLOURS[name], linewidth=0.9,
                    alpha=0.7, zorder=6,
                    label=f"{name}: {counts[0][i, r]} targets, {counts[1][i, r]} collisions")
            x, y, heading = played.poses[i, r]
            ax.add_patch(patches.Polygon(robot_vertices(x, y, heading, config.robot_side),
                                         closed=True, facecolor=_ROBOT_COLOURS[name],
                                         edgecolor="k", zorder=8))
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=2,
                  frameon=False)
        ax.set_title(f"{layout.name}, seed {played.seed}: iteration {i + 1}", fontsize=9)
        if played.pattern is not None:
            ax_p.imshow(played.pattern[i], cmap="gray", vmin=-1, vmax=1)
            ax_p.set_title("learner's settled pattern (layer 1)", fontsize=8)
        else:
            ax_p.text(0.5, 0.5, "this code settles no pattern", ha="center", va="center",
                      fontsize=8)
        ax_p.set_xticks([])
        ax_p.set_yticks([])
        grid_img = np.zeros((rows, cols))
        unit = int(played.winner[i])
        if unit >= 0:
            grid_img[unit // cols, unit % cols] = 1.0
        ax_m.imshow(grid_img, cmap="Blues", vmin=0, vmax=1)
        what = (f"winner unit {unit}" if unit >= 0 else
                "a reflex acts" if played.reflex[i] else "the explorative move")
        ax_m.set_title(f"motor map ({rows}x{cols}): {what}", fontsize=8)
        ax_m.set_xticks([])
        ax_m.set_yticks([])
        frames.append(_frame(fig, dpi))
    plt.close(fig)
    return _save_gif(path, frames, fps)
