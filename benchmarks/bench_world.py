"""Benchmark of the world block: iterations per second (sense + reflex + step) for 1 and 64
worlds, and the obstacle distance sensors by the compiled ray cast (numba, what ``sense()``
uses) against its plain references in ``tests/_world_reference.py`` (the vectorised numpy
cast, and one pymunk ``segment_query_first`` per ray), at 1 and 64 worlds in the same run.

    .venv/bin/python benchmarks/bench_world.py [--iters 2000] [--rounds 9] [--arena training]
                                               [--solver-only]

One *iteration* is what the robot loop does per action with the reflexes alone (phase 1):
``world.sense()``, the reflex action (``neffer.reflexes.Reflexes`` with the experiment's escape
noise), ``world.step(u)``; "step only" replays the actions of such a run from its start state.
Each case is timed in rounds, the rounds of all cases taking turns
so that a slow spell of a shared machine falls on all of them, and reports its best round.
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from _world_reference import NumpyCast, PymunkCast, sense_numpy  # noqa: E402

from neffer import load_arena  # noqa: E402
from neffer.reflexes import Reflexes  # noqa: E402
from neffer.world import WorldBatch  # noqa: E402

REPLAYED = {1: 300, 64: 60}  # iterations of the run the physics-only case replays


class _Case:
    """A timed case: ``fn`` called ``calls`` times per round; keeps the best round."""

    def __init__(self, fn, calls: int) -> None:
        self.fn, self.calls, self.best = fn, calls, float("inf")

    def round(self) -> None:
        fn = self.fn
        t0 = time.perf_counter()
        for _ in range(self.calls):
            fn()
        self.best = min(self.best, (time.perf_counter() - t0) / self.calls)


class _Robots:
    """B reflex-driven robots: :meth:`iteration` is one sense + reflex + step; counts the
    worlds whose move went through the solver (a move that meets nothing does not)."""

    def __init__(self, arena: str, batch: int, seed: int, solver_only: bool = False) -> None:
        self.world = WorldBatch(load_arena(arena), batch_size=batch)
        if solver_only:  # every move through pymunk (the same bits, for comparison)
            self.world._physics.free_reach = math.inf
        self.reflexes = Reflexes(turn_noise=30.0)
        self.gen = torch.Generator().manual_seed(seed)
        for _ in range(100):  # warm-up (compilation), and leave the start poses
            self.iteration()

    def iteration(self) -> None:
        reading = self.world.sense()
        self.world.step(self.reflexes(reading, self.gen).action)

    def replay(self, n: int):
        """A case that steps the world through the actions of ``n`` recorded iterations, from
        the state they started at (a world's run is a function of its state and actions, so
        each round repeats the same run): the physics alone."""
        start = self.world.state_dict()
        actions = []
        for _ in range(n):
            reading = self.world.sense()
            actions.append(self.reflexes(reading, self.gen).action)
            self.world.step(actions[-1])

        def run() -> None:
            self.world.load_state_dict(start)
            for u in actions:
                self.world.step(u)

        return run

    def solver_share(self, n: int) -> float:
        """Share of the world-actions of ``n`` iterations that went through pymunk."""
        physics = self.world._physics
        before = physics.solver_moves
        for _ in range(n):
            self.iteration()
        return (physics.solver_moves - before) / (n * self.world.batch_size)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=2000, help="iterations for one world")
    ap.add_argument("--rounds", type=int, default=9, help="rounds of every case, best kept")
    ap.add_argument("--arena", default="training")
    ap.add_argument("--solver-only", action="store_true",
                    help="send every move through pymunk, also those that meet nothing")
    args = ap.parse_args()
    torch.set_num_threads(1)
    n1 = max(args.iters // args.rounds, 10)
    n64 = max(n1 // 20, 5)

    robots = {b: _Robots(args.arena, b, seed=b, solver_only=args.solver_only) for b in (1, 64)}
    cases: dict[str, _Case] = {}
    for b, n in ((1, n1), (64, n64)):
        r = robots[b]
        cases[f"iter{b}"] = _Case(r.iteration, n)
        cases[f"sense{b}"] = _Case(r.world.sense, n)
        cases[f"step{b}"] = _Case(r.replay(REPLAYED[b]), 1)
        sensors, w = r.world._sensors, r.world
        cases[f"compiled{b}"] = _Case(
            lambda s=sensors, w=w: s.measure(w._pos, w._angle, w._enabled), n)
        cast = NumpyCast(w.layouts)
        cases[f"numpy{b}"] = _Case(lambda w=w, c=cast: sense_numpy(w, c), max(n // 10, 3))
        pm = PymunkCast(w.layouts)
        cases[f"pymunk{b}"] = _Case(lambda w=w, p=pm: p.distances(w), max(n // 20, 2))
    for _ in range(args.rounds):
        for case in cases.values():
            case.round()
    share = {1: robots[1].solver_share(1000), 64: robots[64].solver_share(50)}

    t = {k: c.best for k, c in cases.items()}
    print(f"# bench_world: arena '{args.arena}', {platform.processor() or platform.machine()}, "
          f"torch {torch.__version__}, 1 torch thread, best of {args.rounds} rounds"
          f"{', every move through the solver' if args.solver_only else ''}")
    print()
    print("| case | us / iteration | iterations / s | robot-iterations / s | moves through "
          "the solver |")
    print("|---|---:|---:|---:|---:|")
    for b in (1, 64):
        name = "1 world" if b == 1 else f"{b} worlds"
        it, se = t[f"iter{b}"], t[f"sense{b}"]
        st = t[f"step{b}"] / REPLAYED[b]
        print(f"| {name}: sense + reflex + step | {it * 1e6:,.1f} | {1 / it:,.0f} | "
              f"{b / it:,.0f} | {share[b]:.0%} |")
        print(f"| {name}: sense only (Reading) | {se * 1e6:,.1f} | {1 / se:,.0f} | "
              f"{b / se:,.0f} | |")
        print(f"| {name}: step only (the physics, a reflex run's actions replayed) | "
              f"{st * 1e6:,.1f} | {1 / st:,.0f} | {b / st:,.0f} | |")
    print()
    n_rays = 7 * robots[1].world.config.rays_per_cone
    print(f"| float sensors ({n_rays} rays per world, and the target sensors) | 1 world: "
          "us / call | vs compiled | 64 worlds: us / call | vs compiled |")
    print("|---|---:|---:|---:|---:|")
    names = {"compiled": "compiled ray cast, numba (what sense() calls)",
             "numpy": "reference: vectorised numpy ray cast, one matmul",
             "pymunk": "reference: pymunk segment_query_first per ray (distances only)"}
    for key, name in names.items():
        t1, t64 = t[f"{key}1"], t[f"{key}64"]
        print(f"| {name} | {t1 * 1e6:,.1f} | {t1 / t['compiled1']:.1f}x | {t64 * 1e6:,.1f} | "
              f"{t64 / t['compiled64']:.1f}x |")
    w64 = robots[64].world
    got, ref = w64._sensors.measure(w64._pos, w64._angle, w64._enabled)[0], sense_numpy(w64)
    both = np.isfinite(got) & np.isfinite(ref)
    print()
    print(f"compiled vs numpy reference at 64 worlds: the same readings 'none' "
          f"({np.array_equal(np.isinf(got), np.isinf(ref))}), largest difference of the others "
          f"{np.abs(np.where(both, got, 0.0) - np.where(both, ref, 0.0)).max():.1e} px or "
          "degrees")

if __name__ == "__main__":
    main()
