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
import torch

from neffer._render import arena_png, run_gif
from neffer.reflexes import Reflexes
from neffer.world import World, load_arena, random_layout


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
    reflexes = Reflexes(turn_noise=args.noise)
    gen = torch.Generator().manual_seed(args.seed)
    poses, dists, enabled, found = [world.pose], [], [], []
    collisions = 0
    for _ in range(args.steps):
        reading = world.sense()
        dists.append(reading.distance.numpy())
        enabled.append(world.enabled.numpy())
        action, _us = reflexes(reading, gen)
        res = world.step(action)
        collisions += int(res.collided)
        if res.found:
            found.append(res.pose[:2].numpy())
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
