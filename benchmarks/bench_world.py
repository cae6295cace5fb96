"""Benchmark of the world block: iterations per second (sense + act + physics) for 1 and 64
worlds; the obstacle distance sensors by the compiled ray cast (numba, what ``sense()`` uses)
against the vectorised numpy ray cast and one pymunk ``segment_query_first`` per ray, at 1 and
64 worlds in the same run; and the ratio of one single-robot iteration to one batch-1 settle of
the perception core.

    .venv/bin/python benchmarks/bench_world.py [--iters 2000] [--arena training]

One *iteration* is what the agent loop does per action: ``world.sense()``, the reflex action
(explore + URs, ``neffer.reflexes``), ``world.step(u)``. Prints a markdown table (the one in
``docs/performance.md``). Target: for one robot, sensing plus physics cost at most a third of
one batch-1 settle.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

from neffer import Agent, Loop, Reflexes, RobotRNG
from neffer.sensing import afferent_map
from neffer.world import World, WorldBatch


def _timeit(fn, iters: int, repeats: int = 3) -> float:
    """Best-of-``repeats`` seconds per call (the best run is the least disturbed by the OS)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(iters):
            fn()
        best = min(best, (time.perf_counter() - t0) / iters)
    return best


def _loop(world: WorldBatch, reflexes: Reflexes, seed: int | None = None):
    """One iteration of the reflex-only robot (phase 1), through the agent loop."""
    rng = None if seed is None else RobotRNG(range(seed, seed + world.batch_size))
    return Loop(world, Agent(reflexes), rng).step


_RAY_CAST_NAMES = {
    "compiled": "compiled ray cast, numba (WorldBatch.distance_compiled, as sense() does it)",
    "numpy": "vectorised numpy ray cast, one matmul (WorldBatch.distance_numpy)",
    "pymunk": "naive: pymunk segment_query_first per ray (WorldBatch.distance_pymunk)",
}


def _ray_cast_times(batch: WorldBatch, iters: int) -> dict[str, float]:
    """Seconds per call of the three obstacle distance implementations on ``batch`` as it
    stands (the pymunk one, ~20x slower, for a tenth of the calls); the compiled one warmed up
    first (its first call compiles, or loads numba's on-disk cache)."""
    batch.distance_compiled()
    return {"compiled": _timeit(batch.distance_compiled, iters),
            "numpy": _timeit(batch.distance_numpy, iters),
            "pymunk": _timeit(batch.distance_pymunk, max(iters // 10, 10))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=2000, help="iterations for one world")
    ap.add_argument("--arena", default="training")
    ap.add_argument("--trajectory", type=int, default=400,
                    help="iterations of the recorded run behind the settle comparison")
    args = ap.parse_args()
    torch.set_num_threads(1)
    reflexes = Reflexes(turn_noise=15.0)
    rows = []

    world = World(args.arena)
    warm = _loop(world.batch, reflexes, seed=0)
    for _ in range(50):  # warm-up, and leave the start pose
        warm()
    t_iter1 = _timeit(_loop(world.batch, Reflexes()), args.iters)
    t_sense1 = _timeit(world.sense, args.iters)
    rays1 = _ray_cast_times(world.batch, args.iters)
    rows.append(("1 world: sense + reflex + step", t_iter1, 1))
    rows.append(("1 world: sense only (Reading)", t_sense1, 1))

    batch = WorldBatch(args.arena, batch_size=64)
    warm = _loop(batch, reflexes, seed=0)
    for _ in range(20):
        warm()
    t_iter64 = _timeit(_loop(batch, Reflexes()), max(args.iters // 20, 20))
    t_sense64 = _timeit(batch.sense, max(args.iters // 10, 20))
    rays64 = _ray_cast_times(batch, max(args.iters // 20, 20))
    rows.append(("64 worlds: sense + reflex + step", t_iter64, 64))
    rows.append(("64 worlds: sense only (Reading)", t_sense64, 64))

    print(f"# bench_world: arena '{args.arena}', {platform.processor() or platform.machine()}, "
          f"torch {torch.__version__}, 1 torch thread")
    print()
    print("| case | us / iteration | iterations / s | robot-iterations / s |")
    print("|---|---:|---:|---:|")
    for name, t, b in rows:
        print(f"| {name} | {t * 1e6:,.1f} | {1 / t:,.0f} | {b / t:,.0f} |")
    print()
    n_rays = 7 * world.config.rays_per_cone
    print(f"| obstacle distance sensors ({n_rays} rays per world) | 1 world: us / call | "
          "vs compiled | 64 worlds: us / call | vs compiled |")
    print("|---|---:|---:|---:|---:|")
    for key, name in _RAY_CAST_NAMES.items():
        t1, t64 = rays1[key], rays64[key]
        print(f"| {name} | {t1 * 1e6:,.1f} | {t1 / rays1['compiled']:.1f}x | {t64 * 1e6:,.1f} "
              f"| {t64 / rays64['compiled']:.1f}x |")
    print()
    # The target compares sensing + physics with a batch-1 settle of what the robot senses:
    # record a reflex-driven run, replay its actions on a fresh world (sense + step only), and
    # settle each of its readings alone.
    from neffer.perception import RDCNN

    record = _loop(World(args.arena).batch, reflexes, seed=1)
    actions, readings = [], []
    for _ in range(args.trajectory):
        it = record()
        actions.append(it.action[0])
        readings.append(it.reading.cs[0])
    best = float("inf")
    for _ in range(3):
        replay = World(args.arena)
        t0 = time.perf_counter()
        for u in actions:
            replay.sense()
            replay.step(u)
        best = min(best, (time.perf_counter() - t0) / len(actions))
    t_world = best
    net = RDCNN()
    x0 = afferent_map(torch.stack(readings))
    with torch.no_grad():
        net.settle(x0[:1])  # warm-up (compilation, caches)
        times = []
        for i in range(len(x0)):
            t0 = time.perf_counter()
            net.settle(x0[i:i + 1])
            times.append(time.perf_counter() - t0)
    t_settle = sorted(times)[len(times) // 2]
    ratio = t_world / t_settle
    print(f"Along a {len(actions)}-iteration reflex run (readings and actions replayed):")
    print()
    print("| per iteration, one robot | us |")
    print("|---|---:|")
    print(f"| sensing + physics (world.sense() + world.step(u)) | {t_world * 1e6:,.1f} |")
    print(f"| batch-1 settle of the same readings (median, RDCNN()) | {t_settle * 1e6:,.1f} |")
    print(f"| sensing + physics / settle | {ratio:.3f} (target <= 0.333: "
          f"{'met' if ratio <= 1 / 3 else 'NOT met'}) |")
    print(f"| with the reflexes too (sense + reflex + step) / settle | {t_iter1 / t_settle:.3f} |")


if __name__ == "__main__":
    main()
