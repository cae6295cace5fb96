"""Plots of an experiment run: the RF weights (the Fig. 4 analogue) and the trajectory."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from neffer.sensing import TARGET_WEIGHTS  # noqa: E402
from neffer.viz.render import draw_arena  # noqa: E402

# Fig. 4's caption: F red, FR violet, FL cyan, R black, L blue, BR green, BL yellow; target
# distance yellow, orientation blue. Order of the RF weights (neffer.protocol.RF_KEYS).
WEIGHT_COLOURS = {"F": "red", "FL": "cyan", "FR": "darkviolet", "L": "blue", "R": "black",
                  "BL": "gold", "BR": "green", "target_distance": "gold",
                  "target_orientation": "blue"}
_EXTRA_COLOURS = ("tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:gray", "tab:purple")
"""Colours of extra obstacle sensors' weights, in their order."""


def rf_weights_png(path: str | Path, history: np.ndarray, keys: Sequence[str],
                   switches: Sequence[int], seeds: Sequence[int], title: str = "") -> Path:
    """Fig. 4 analogue: (a) the obstacle weights k_i, (b) the target weights h and p, against
    the iteration, one line per weight and seed (all seeds in one figure, as Fig. 4 shows one
    run); a dotted vertical line marks each seed's switch to phase 2.

    ``history`` (K, n, 1 + C): iteration and the C weights (named ``keys``, the obstacle
    sensors' then the target's two) of each of the n learners."""
    obstacle = [k for k in keys if k not in TARGET_WEIGHTS]
    extra = iter(_EXTRA_COLOURS * len(obstacle))
    colours = {k: WEIGHT_COLOURS.get(k) or next(extra) for k in keys}
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    alpha = 1.0 if len(seeds) == 1 else max(0.35, 1.0 / len(seeds) ** 0.5)
    t = history[:, 0, 0] if len(history) else np.zeros(0)
    for panel, names in ((0, obstacle), (1, TARGET_WEIGHTS)):
        ax = axes[panel]
        for name in names:
            j = 1 + list(keys).index(name)
            for r in range(len(seeds)):
                ax.plot(t, history[:, r, j], color=colours[name], linewidth=0.9,
                        alpha=alpha, label=name if r == 0 else None)
        for s in switches:
            if s >= 0:
                ax.axvline(s, color="0.4", linestyle=":", linewidth=1)
        ax.axhline(0, color="0.7", linewidth=0.6)
        ax.legend(fontsize=7, ncol=4 if panel == 0 else 2, loc="best")
        ax.set_ylabel("RF weight")
    axes[0].set_title("(a) obstacle distance sensors k_i" + (f" - {title}" if title else ""),
                      fontsize=9)
    axes[1].set_title("(b) target distance h, target orientation p (dotted: phase 2 starts)",
                      fontsize=9)
    axes[1].set_xlabel("iteration")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def trajectory_png(path: str | Path, layout, config, trajectory: np.ndarray,
                   title: str = "") -> Path:
    """The arena with one learner's training path, one panel per phase (phase 1, phase 2)
    so that the long phase 2 does not hide phase 1: each path coloured by its iteration (a
    colourbar per panel), collisions (x) and found targets (stars) marked, the legend below
    the arenas.

    ``trajectory`` (T, 5): x, y, phase, collision, found after each iteration."""
    w, h = layout.size
    tr = np.asarray(trajectory, dtype=np.float64)
    phases = [p for p in (1, 2) if len(tr) and (tr[:, 2] == p).any()] or [1]
    fig, axes = plt.subplots(1, len(phases), figsize=(6.4 * len(phases), 5.2 * h / w + 0.9),
                             squeeze=False)
    t = np.arange(1, len(tr) + 1)
    for ax, phase in zip(axes[0], phases, strict=True):
        draw_arena(ax, layout, config)
        sel = tr[:, 2] == phase if len(tr) else np.zeros(0, dtype=bool)
        part, when = tr[sel], t[sel]
        if len(part) > 1:
            pts = part[:, None, :2]
            segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
            lines = LineCollection(segs, cmap="viridis", linewidths=0.5, alpha=0.8, zorder=6)
            lines.set_array(when[1:].astype(float))
            ax.add_collection(lines)
            bar = fig.colorbar(lines, ax=ax, fraction=0.04, pad=0.02)
            bar.set_label("iteration", fontsize=8)
            bar.ax.tick_params(labelsize=7)
        hits, found = part[part[:, 3] > 0], part[part[:, 4] > 0]
        ax.plot(hits[:, 0], hits[:, 1], "x", color="crimson", markersize=3, alpha=0.5,
                zorder=7, label=f"collision ({len(hits)})")
        ax.plot(found[:, 0], found[:, 1], "*", color="k", markersize=7, zorder=8,
                label=f"target found ({len(found)})")
        span = f"iterations {when[0]}..{when[-1]}" if len(when) else "no iterations"
        ax.set_title(f"phase {phase}: {span}", fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2,
                  frameon=False)
    fig.suptitle(title or f"arena '{layout.name}'", fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _path_panel(ax, layout, config, tr: np.ndarray) -> tuple[int, int]:
    """One robot's path on its arena: coloured by time, collisions marked (x), targets found
    (*); returns (targets, collisions). ``tr`` (T, 4): x, y, collision, target found."""
    draw_arena(ax, layout, config)
    tr = np.asarray(tr, dtype=np.float64)
    if len(tr) > 1:
        pts = tr[:, None, :2]
        segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
        colours = plt.get_cmap("viridis")(np.linspace(0.0, 1.0, len(segs)))
        ax.add_collection(LineCollection(segs, colors=colours, linewidths=0.6, zorder=6))
        hits = tr[tr[:, 2] > 0]
        ax.plot(hits[:, 0], hits[:, 1], "x", color="crimson", markersize=3, alpha=0.5,
                zorder=7)
        found = tr[tr[:, 3] > 0]
        ax.plot(found[:, 0], found[:, 1], "*", color="k", markersize=7, zorder=8)
    if not len(tr):
        return 0, 0
    return int((tr[:, 3] > 0).sum()), int((tr[:, 2] > 0).sum())


def eval_trajectories_png(path: str | Path, layout, config, paths: dict[str, np.ndarray],
                          title: str = "") -> Path:
    """One evaluation arena, one panel per robot (learner, reflex-only control, designed
    controller), side by side: each path coloured by time, collisions marked (x).

    ``paths`` role -> (T, 4): x, y, collision, target found after each iteration."""
    w, h = layout.size
    fig, axes = plt.subplots(1, len(paths), figsize=(4.2 * len(paths), 4.2 * h / w + 0.6),
                             squeeze=False)
    for ax, (role, tr) in zip(axes[0], paths.items(), strict=True):
        found, hits = _path_panel(ax, layout, config, tr)
        ax.set_title(f"{role}: {found} targets, {hits} collisions", fontsize=8)
    fig.suptitle(title or f"arena '{layout.name}'", fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def episodes_png(path: str | Path, rows: list[tuple[Any, dict[str, np.ndarray], str]],
                 config) -> Path:
    """Several evaluation episodes, one row each, one panel per robot: each row is
    ``(layout, {role: (T, 4) x, y, collision, found}, title)``; paths coloured by time,
    collisions marked (x), targets found (*)."""
    n_cols = max(len(p) for _, p, _ in rows)
    fig, axes = plt.subplots(len(rows), n_cols, figsize=(3.6 * n_cols, 3.0 * len(rows) + 0.4),
                             squeeze=False)
    for r, (layout, paths, title) in enumerate(rows):
        panels = list(paths.items())
        for c in range(n_cols):
            ax = axes[r][c]
            if c >= len(panels):
                ax.axis("off")
                continue
            role, tr = panels[c]
            found, hits = _path_panel(ax, layout, config, tr)
            ax.set_title(f"{title}\n{role}: {found} targets, {hits} collisions", fontsize=7)
    fig.suptitle("evaluation episodes (path colour: time, dark to light)", fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return path


def learning_curves(metrics_csv: str | Path, window: int = 1000) -> dict[str, np.ndarray]:
    """The training's learning curves from a run's ``metrics.csv`` (rows every ``log_every``
    iterations with the collisions and targets since the last row): per robot group
    (``learner``, ``control``, ``designed``) an array (seeds, windows, 2) of targets and
    collisions per 1000 iterations in windows of ``window`` iterations, and ``"start"``, the
    windows' first iterations."""
    import csv

    rows: dict[tuple[str, int], list[tuple[int, int, int]]] = {}
    with Path(metrics_csv).open() as fh:
        for r in csv.DictReader(fh):
            if r["stage"] != "train":
                continue
            rows.setdefault((r["robot"], int(r["seed"])), []).append(
                (int(r["iteration"]), int(r["targets"]), int(r["collisions"])))
    if not rows:
        return {}
    last = max(it for v in rows.values() for it, _, _ in v)
    n_win = max(1, -(-last // window))
    out: dict[str, np.ndarray] = {}
    for group in dict.fromkeys(g for g, _ in rows):
        seeds = sorted(s for g, s in rows if g == group)
        arr = np.full((len(seeds), n_win, 2), np.nan)
        for k, seed in enumerate(seeds):
            v = np.array(rows[(group, seed)], dtype=np.float64)
            idx = np.minimum(((v[:, 0] - 1) // window).astype(int), n_win - 1)
            mine = int(v[:, 0].max())  # this seed's last logged iteration
            for w in range(n_win):
                sel = idx == w
                if sel.any():
                    span = min(window, mine - w * window)
                    arr[k, w] = 1000.0 * v[sel, 1:].sum(axis=0) / span
        out[group] = arr
    out["start"] = np.arange(n_win) * window
    return out


def learning_curves_png(path: str | Path, curves: dict[str, np.ndarray],
                        switch: Sequence[int] = (), title: str = "") -> Path | None:
    """Targets and collisions per 1000 training iterations over the run, per robot group the
    mean over seeds with a band from the lowest to the highest seed; ``switch``: the seeds'
    phase-2 starts (a dashed line at their median). None where there is nothing to plot."""
    groups = [g for g in curves if g != "start"]
    if not groups:
        return None
    x = curves["start"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    colours = {"learner": "tab:blue", "control": "tab:gray", "designed": "tab:green"}
    for col, label in enumerate(("targets / 1000", "collisions / 1000")):
        ax = axes[col]
        for g in groups:
            y = curves[g][:, :, col]
            with np.errstate(all="ignore"):
                mean, lo, hi = np.nanmean(y, 0), np.nanmin(y, 0), np.nanmax(y, 0)
            c = colours.get(g, None)
            ax.plot(x, mean, color=c, label=f"{g} ({y.shape[0]} seeds)")
            if y.shape[0] > 1:
                ax.fill_between(x, lo, hi, color=c, alpha=0.2, linewidth=0)
        if len(switch):
            ax.axvline(float(np.median(switch)), color="k", linestyle="--", linewidth=0.8,
                       label="phase 2 starts (median)")
        ax.set_xlabel("training iteration (window start)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title or "learning curves (mean over seeds, band: lowest to highest seed)",
                 fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def sweep_curves_png(path: str | Path, arms: dict[str, dict[str, np.ndarray]],
                     title: str = "") -> Path | None:
    """A sweep's learning curves: per arm (name -> :func:`learning_curves` of its jobs, seeds
    stacked) the learner's mean over seeds, with a band from the lowest to the highest seed.
    None where no arm has a curve."""
    arms = {k: v for k, v in arms.items() if "learner" in v}
    if not arms:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    cmap = plt.get_cmap("tab10")
    for col, label in enumerate(("targets / 1000", "collisions / 1000")):
        ax = axes[col]
        for k, (name, curves) in enumerate(arms.items()):
            y, x = curves["learner"][:, :, col], curves["start"]
            with np.errstate(all="ignore"):
                mean, lo, hi = np.nanmean(y, 0), np.nanmin(y, 0), np.nanmax(y, 0)
            ax.plot(x, mean, color=cmap(k % 10), label=f"{name} ({y.shape[0]} seeds)")
            if y.shape[0] > 1:
                ax.fill_between(x, lo, hi, color=cmap(k % 10), alpha=0.15, linewidth=0)
        ax.set_xlabel("training iteration (window start)")
        ax.set_ylabel(f"learner {label}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title or "the sweep's learning curves per arm", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
