"""Watch a trained robot: ``python -m neffer.watch RUN_DIR [arena=NAME] [options]``.

Plays the frozen learner of a finished run (``neffer.load_run``) beside its reflex-only
control, on the same arena from the same start with the same random stream, and writes an
animation (GIF): the arena with both robots and their recent paths, and beside it what the
learner perceives and does, the first layer of its settled pattern (the RD-CNN's state the
motor map reads, §2.2) and its motor map's lattice with the winner unit marked (§2.3), or
"reflex" / "explore" where no unit acts.

    python -m neffer.watch outputs/RUN [arena=heldout_easy] [--seed 1000] [--iterations 300]
        [--every 2] [--fps 12] [--out outputs/RUN/watch_heldout_easy_seed1000.gif]

The run's own arena is the default; ``arena=`` takes any arena of the ``arena`` group (or a
YAML file). Nothing learns: the learner acts by its greedy motor map (or the policy it trained
by), as in the evaluation suite.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neffer.config.arenas import load_arena
from neffer.evaluation.runner import _replicate
from neffer.evaluation.trained import frozen_agents, load_run
from neffer.loop import Loop, Modes
from neffer.policies import NO_POLICY
from neffer.reflexes import US_NONE
from neffer.world import WorldBatch

__all__ = ["Played", "main", "play", "watch"]

ROBOTS = ("learner", "control")


@dataclass
class Played:
    """What :func:`play` recorded, per iteration ``t`` of ``T`` and robot (``ROBOTS``)."""

    layout: Any
    world: Any
    """The run's ``WorldConfig``."""
    seed: int
    poses: np.ndarray
    """(T, 2, 3) x, y, heading after each action."""
    distances: np.ndarray
    """(T, 2, S) the obstacle readings before each action."""
    enabled: np.ndarray
    """(T, 2, K) which targets were enabled before each action."""
    collided: np.ndarray
    """(T, 2) bool."""
    found: np.ndarray
    """(T, 2) bool."""
    pattern: np.ndarray | None
    """(T, N, N) the learner's settled first-layer pattern (None: its code settles none)."""
    winner: np.ndarray
    """(T,) the learner's winner unit, -1 where no unit acted."""
    reflex: np.ndarray
    """(T,) bool: a reflex chose the learner's action."""
    lattice: tuple[int, int]
    """The motor map's (rows, cols)."""


def play(run_dir: str | Path, arena: str | None = None, seed: int | None = None,
         iterations: int = 300) -> Played:
    """Run the frozen learner of seed ``seed`` (default the run's first) of the finished run
    in ``run_dir`` and a reflex-only control side by side for ``iterations`` on ``arena``
    (default the run's training arena), both from the arena's start with that seed's stream;
    returns what they did and what the learner perceived."""
    from neffer import RobotRNG

    run = load_run(run_dir)
    if iterations < 1:
        raise ValueError(f"watch: iterations must be >= 1, got {iterations}")
    seed = run.seeds[0] if seed is None else int(seed)
    if seed not in run.seeds:
        raise ValueError(f"watch: seed {seed} is not one of the run's seeds {run.seeds}")
    parts, n = run.parts, len(run.seeds)
    layout = parts.layout if arena is None else load_arena(arena,
                                                           robot_side=parts.world.robot_side)
    row = run.groups.index("learner") * n + run.seeds.index(seed)
    # the control reads no learned state: any row serves it
    agent = _replicate(frozen_agents(parts, run.agent.net), run.agent, torch.tensor([row, row]))
    world = WorldBatch(layout, batch_size=2, config=parts.world)
    pruned = None if run.pruned is None else run.pruned[[row, row]].clone()
    if pruned is not None:
        pruned[1] = False  # the control senses everything, as in the suite
    loop = Loop(world, agent, RobotRNG([seed, seed]), pruned)
    off = torch.zeros(2, dtype=torch.bool)
    modes = Modes(learn_rf=off, policy=torch.tensor([agent.policy_index(agent.learner_policy),
                                                     NO_POLICY]),
                  learn_mm=off, explore_mm=off)
    rec: dict[str, list] = {k: [] for k in ("poses", "distances", "enabled", "collided",
                                            "found", "pattern", "winner", "reflex")}
    for _ in range(iterations):
        enabled = world.enabled.numpy().copy()
        it = loop.step(modes)
        rec["poses"].append(it.result.pose.numpy().copy())
        rec["distances"].append(it.reading.distance.numpy().copy())
        rec["enabled"].append(enabled)
        rec["collided"].append(it.result.collided.numpy().copy())
        rec["found"].append(it.result.found.numpy().copy())
        rec["pattern"].append(None if it.pattern is None else
                              it.pattern[0].detach().float().numpy().copy())
        rec["winner"].append(int(it.winner[0]))
        rec["reflex"].append(int(it.us[0]) != US_NONE)
    mm = agent.motor_map
    pattern = None if rec["pattern"][0] is None else np.stack(rec["pattern"])
    return Played(layout, parts.world, seed, np.stack(rec["poses"]), np.stack(rec["distances"]),
                  np.stack(rec["enabled"]), np.stack(rec["collided"]), np.stack(rec["found"]),
                  pattern, np.array(rec["winner"]), np.array(rec["reflex"]),
                  (mm.rows, mm.cols) if mm is not None else (1, 1))


def watch(run_dir: str | Path, arena: str | None = None, seed: int | None = None,
          iterations: int = 300, every: int = 2, fps: int = 12,
          out: str | Path | None = None) -> Path:
    """:func:`play`, then the animation (a GIF, one frame per ``every`` iterations at
    ``fps``) into ``out`` (default ``RUN_DIR/watch_<arena>_seed<seed>.gif``); returns it."""
    from neffer.viz.render import watch_gif

    played = play(run_dir, arena, seed, iterations)
    if out is None:
        out = Path(run_dir) / f"watch_{played.layout.name}_seed{played.seed}.gif"
    return watch_gif(out, played, every=every, fps=fps)


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(prog="python -m neffer.watch", description=__doc__.split(
        "\n\n")[0])
    ap.add_argument("run_dir", help="a finished run of python -m neffer")
    ap.add_argument("arena", nargs="?", default=None,
                    help="arena=NAME: an arena of the arena group or a YAML file (default: "
                         "the run's own)")
    ap.add_argument("--seed", type=int, default=None, help="which of the run's seeds")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--every", type=int, default=2, help="iterations per frame")
    ap.add_argument("--fps", type=int, default=12)
    ap.add_argument("--out", default=None, help="the GIF (default in the run directory)")
    args = ap.parse_args(argv)
    arena = args.arena
    if arena is not None:
        if not arena.startswith("arena="):
            ap.error(f"the second argument is arena=NAME, got {arena!r}")
        arena = arena[len("arena="):]
    if args.every < 1 or args.fps < 1:
        ap.error("--every and --fps must be >= 1")
    try:
        path = watch(args.run_dir, arena, args.seed, args.iterations, args.every, args.fps,
                     args.out)
    except (FileNotFoundError, ValueError) as exc:
        print(f"neffer.watch: {exc}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main()
