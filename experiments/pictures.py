"""Pictures of a reflex-only run (paper Fig. 3 and phase 1): explore + reflexes, no learning.

    .venv/bin/python experiments/pictures.py --arena training --steps 300 --seed 0 \
        --out outputs/pictures

writes ``arena.png`` (the arena with each target's visibility regions and the trajectory) and
``run.gif`` (the first ``--gif-steps`` iterations with the robot and its sensor cones).
``--arena`` takes a name from ``conf/arena`` or ``random`` (a layout drawn from ``--seed``).
The seed also drives the escape-turn noise (``--noise`` degrees).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from neffer import Agent, Loop, Reflexes, RobotRNG, World, load_arena, random_layout
from neffer.viz.render import arena_png, run_gif


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arena", default="training")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="outputs/pictures")
    ap.add_argument("--gif-steps", type=int, default=150)
    ap.add_argument("--every", type=int, default=2, help="GIF frame every N iterations")
    ap.add_argument("--noise", type=float, default=15.0, help="escape-turn noise, degrees")
    args = ap.parse_args(argv)

    layout = random_layout(args.seed) if args.arena == "random" else load_arena(args.arena)
    world = World(layout)
    loop = Loop(world.batch, Agent(Reflexes(turn_noise=args.noise)), RobotRNG([args.seed]))
    poses, dists, enabled, found = [world.pose], [], [], []
    collisions = 0
    for _ in range(args.steps):
        enabled.append(world.enabled.numpy())
        it = loop.step()
        dists.append(it.reading.distance[0].numpy())
        collisions += int(it.result.collided[0])
        if it.result.found[0]:
            found.append(it.result.pose[0, :2].numpy())
        poses.append(world.pose)
    dists.append(world.sense().distance.numpy())
    enabled.append(world.enabled.numpy())
    out = Path(args.out)
    poses_a = np.array(poses)
    png = arena_png(out / "arena.png", layout, world.config, trajectory=poses_a,
                    found=np.array(found).reshape(-1, 2),
                    title=f"{layout.name}: reflex-only robot, {args.steps} iterations, "
                          f"{len(found)} targets found, {collisions} contact iterations")
    n = min(args.gif_steps, len(poses_a))
    gif = run_gif(out / "run.gif", layout, poses_a[:n], np.array(dists)[:n],
                  np.array(enabled)[:n], world.config, every=args.every)
    print(f"wrote {png} and {gif}: {len(found)} targets found, {collisions} contact iterations")


if __name__ == "__main__":
    main()
