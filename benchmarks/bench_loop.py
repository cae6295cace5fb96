"""Benchmark of the whole sensing-perception-action loop (neffer.loop) in phase-2 mode (motor
map acting and learning, RF learning): iterations per second at 1 robot and at 64 robots in
lockstep, against the naive way to run 64 robots (64 separate batch-1 loops, one after the
other) in the same run, and the share of an iteration spent in each block.

    .venv/bin/python benchmarks/bench_loop.py [--iters 1500] [--batch 64]

Targets (issue 6): at 1 robot, everything but settle, sensing and physics under 20% of an
iteration; 64 robots in lockstep at least 10x the robot-iterations per second of one robot.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections import defaultdict

import torch

from neffer import Loop, Modes, RobotRNG, WorldBatch
from neffer.config import build, compose_config
from neffer.sensing import CS_NAMES

_BUCKETS = ("settle", "sensing", "physics", "reflexes", "learning (RF + MM)", "other")


class _Timed:
    """A proxy that adds the time spent in the wrapped object's methods to a bucket."""

    def __init__(self, obj, totals, bucket_of):
        self._obj, self._totals, self._bucket_of = obj, totals, bucket_of

    def __getattr__(self, name):
        attr = getattr(self._obj, name)
        bucket = self._bucket_of(name)
        if bucket is None or not callable(attr):
            return attr

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                self._totals[bucket] += time.perf_counter() - t0
        return timed

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self._obj(*args, **kwargs)
        finally:
            self._totals[self._bucket_of("__call__")] += time.perf_counter() - t0


def _make(parts, batch: int, seeds, timed=None):
    agent = parts.make_agent(batch)
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(len(CS_NAMES)))
    mm = agent.motor_map
    agent.motor_map.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1]
                                                         * (mm.w_in.shape[2] + 2)))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    if timed is not None:
        world = _Timed(world, timed, {"sense": "sensing", "step": "physics"}.get)
        world.batch_size = batch
        agent.net = _Timed(agent.net, timed, {"settle": "settle"}.get)
        agent.reflexes = _Timed(agent.reflexes, timed, lambda n: "reflexes")
        agent.reward = _Timed(agent.reward, timed, lambda n: "learning (RF + MM)"
                              if n in ("step", "value", "delta", "observe", "learn") else None)
        agent.motor_map = _Timed(agent.motor_map, timed, lambda n: "learning (RF + MM)"
                                 if n in ("act", "learn") else None)
    return Loop(world, agent, rng), Modes.fill(batch, learn_rf=True, use_mm=True,
                                               learn_mm=True, explore_mm=True)


def _per_iteration(loop, modes, iters: int, warmup: int = 50) -> float:
    for _ in range(warmup):
        loop.step(modes)
    t0 = time.perf_counter()
    for _ in range(iters):
        loop.step(modes)
    return (time.perf_counter() - t0) / iters


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=1500, help="iterations at batch 1")
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args()
    torch.set_num_threads(1)
    parts = build(compose_config())
    n_big = max(args.iters // 10, 50)

    # the time per block, at 1 robot and at B, through timing proxies
    shares = {1: _shares(parts, 1, args.iters), args.batch: _shares(parts, args.batch, n_big)}
    # the same without the timing proxies
    t1 = _per_iteration(*_make(parts, 1, [0]), args.iters)
    # B robots in lockstep, and the naive baseline: B batch-1 loops in turn
    tb = _per_iteration(*_make(parts, args.batch, list(range(args.batch))), n_big)
    loops = [_make(parts, 1, [s]) for s in range(args.batch)]
    for lp, md in loops:
        for _ in range(20):
            lp.step(md)
    t0 = time.perf_counter()
    for _ in range(max(n_big // 4, 10)):
        for lp, md in loops:
            lp.step(md)
    t_naive = (time.perf_counter() - t0) / max(n_big // 4, 10)

    print(f"# bench_loop: arena '{parts.layout.name}', phase-2 modes, "
          f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"1 torch thread")
    print()
    print("| case | ms / iteration | robot-iterations / s | vs 1 robot |")
    print("|---|---:|---:|---:|")
    print(f"| 1 robot | {t1 * 1e3:.3f} | {1 / t1:,.0f} | 1.0x |")
    print(f"| {args.batch} robots, naive: {args.batch} batch-1 loops in turn | "
          f"{t_naive * 1e3:.2f} | {args.batch / t_naive:,.0f} | "
          f"{(args.batch / t_naive) * t1:.1f}x |")
    print(f"| {args.batch} robots in lockstep (one batched settle) | {tb * 1e3:.2f} | "
          f"{args.batch / tb:,.0f} | {(args.batch / tb) * t1:.1f}x |")
    print()
    print("Share of an iteration per block (through timing proxies, which add a little):")
    print()
    print("| block | " + " | ".join(f"{b} robot(s): us / iteration | share" for b in shares)
          + " |")
    print("|---|" + "---:|---:|" * len(shares))
    for name in _BUCKETS:
        cells = []
        for totals, per in shares.values():
            cells += [f"{totals[name] * 1e6:,.0f}", f"{totals[name] / per:.1%}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    totals, per = shares[1]
    rest = sum(totals[k] for k in ("reflexes", "learning (RF + MM)", "other")) / per
    print()
    print(f"at 1 robot, everything but settle, sensing and physics: {rest:.1%} (target < 20%); "
          f"lockstep speed-up at {args.batch}: {(args.batch / tb) * t1:.1f}x (target >= 10x)")


def _shares(parts, batch: int, iters: int) -> tuple[dict[str, float], float]:
    """Seconds per iteration in each block, and the whole iteration, for ``batch`` robots."""
    totals: dict[str, float] = defaultdict(float)
    loop, modes = _make(parts, batch, list(range(batch)), timed=totals)
    for _ in range(50):
        loop.step(modes)
    totals.clear()
    t0 = time.perf_counter()
    for _ in range(iters):
        loop.step(modes)
    per = (time.perf_counter() - t0) / iters
    out = {k: totals.get(k, 0.0) / iters for k in _BUCKETS}
    out["other"] = per - sum(v for k, v in out.items() if k != "other")
    return out, per

if __name__ == "__main__":
    main()
