"""Benchmark of the whole sensing-perception-action loop (neffer.loop) in phase-2 mode (motor
map acting and learning, RF learning): iterations per second at 1 robot and at 64 robots in
lockstep, against the naive way to run 64 robots (64 separate batch-1 loops, one after the
other) in the same run, and the share of an iteration spent in each block (the choice,
reflexes then motor map, is one compiled call; a second table times its two blocks apart in
loops that call their entry points). The cases run in turn over several rounds, and each
reports its median.

    .venv/bin/python benchmarks/bench_loop.py [--iters 1500] [--batch 64]

Targets (issue 6): at 1 robot, everything but settle, sensing and physics under 20% of an
iteration; 64 robots in lockstep at least 10x the robot-iterations per second of one robot.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections import defaultdict

import torch

from neffer import Loop, Modes, RobotRNG, WorldBatch
from neffer.config import build, compose_config
from neffer.sensing import CS_NAMES

_BUCKETS = ("settle", "sensing", "physics", "choice (reflexes, motor-map action)",
            "learning (RF, motor map)", "other")
_SPLIT = ("reflexes", "motor-map action")
"""The choice's two blocks, timed apart in loops whose choice calls their entry points."""


def _timed(fn, totals, bucket):
    """``fn`` that adds its time to ``totals[bucket]``."""
    clock = time.perf_counter

    def timed(*args, **kwargs):
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[bucket] += clock() - t0
    return timed


def _make(parts, batch: int, seeds, timed=None, blocks: str = "all"):
    """A loop of ``batch`` robots and its phase-2 modes; with ``timed`` (a dict), wrappers
    that add the blocks' times to it: ``blocks`` "all" (every block, the choice as one),
    "split" (every block, the choice calling the reflexes' and the motor map's entry points,
    timed apart) or "core" (settle, sensing and physics only: the least instrumentation for
    the share outside them)."""
    agent = parts.make_agent(batch)
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(len(CS_NAMES)))
    mm = agent.motor_map
    agent.motor_map.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1]
                                                         * (mm.w_in.shape[2] + 2)))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    loop = Loop(world, agent, rng)
    if timed is not None:
        # the timed methods are set on the instances (no proxy: other attributes are read
        # as fast as in an untimed loop); the loop calls the learners by their array-level
        # entry points, and makes its choice (reflexes, then the motor map) in _choose
        learning = _BUCKETS[4]
        wrapped = [(world, "_sense_arrays", "sensing"), (world, "_step_arrays", "physics"),
                   (agent.net, "settle", "settle")]
        if blocks != "core":
            wrapped += [(agent.reward, "_step_arrays", learning),
                        (agent.motor_map, "_learn_arrays", learning)]
        if blocks == "all":
            wrapped.append((loop, "_choose", _BUCKETS[3]))
        elif blocks == "split":
            loop._compiled_choice = False
            wrapped += [(agent.reflexes, "_decide", _SPLIT[0]),
                        (agent.motor_map, "_act_arrays", _SPLIT[1])]
        for obj, name, bucket in wrapped:
            object.__setattr__(obj, name, _timed(getattr(obj, name), timed, bucket))
    return loop, Modes.fill(batch, learn_rf=True, use_mm=True, learn_mm=True,
                            explore_mm=True)


def _per_iteration(loop, modes, iters: int) -> float:
    t0 = time.perf_counter()
    for _ in range(iters):
        loop.step(modes)
    return (time.perf_counter() - t0) / iters


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=1500, help="iterations at batch 1")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=11,
                    help="rounds of the cases in turn; each case's time is its median")
    args = ap.parse_args()
    torch.set_num_threads(1)
    parts = build(compose_config())
    n_big = max(args.iters // 5, 50)

    # 1 robot; B robots in lockstep; the naive baseline, B batch-1 loops in turn; and the
    # time per block, at 1 robot and at B, through the timing wrappers (in loops of their
    # own). The cases take turns, round by round, so that a slow spell of the (shared)
    # machine falls on all of them; the medians over the rounds are reported.
    one = _make(parts, 1, [0])
    lockstep = _make(parts, args.batch, list(range(args.batch)))
    loops = [_make(parts, 1, [s]) for s in range(args.batch)]
    timed = {b: _Timed(parts, b) for b in (1, args.batch)}
    split = {b: _Timed(parts, b, "split") for b in (1, args.batch)}
    core = _Timed(parts, 1, "core")
    for lp, md in [one, lockstep, *loops, *((t.loop, t.modes) for t in
                                            (*timed.values(), *split.values(), core))]:
        for _ in range(50):  # warm-up
            lp.step(md)
    n_one, n_lock = max(args.iters // args.rounds, 50), max(n_big // args.rounds, 10)
    n_naive = max(n_big // 4 // args.rounds, 3)
    times: dict[str, list[float]] = defaultdict(list)
    for _ in range(args.rounds):
        times["one"].append(_per_iteration(*one, n_one))
        times["lockstep"].append(_per_iteration(*lockstep, n_lock))
        t0 = time.perf_counter()
        for _ in range(n_naive):
            for lp, md in loops:
                lp.step(md)
        times["naive"].append((time.perf_counter() - t0) / n_naive)
        for t in (timed, split):
            t[1].round(n_one)
            t[args.batch].round(n_lock)
        core.round(n_one)
    t1, tb, t_naive = (statistics.median(times[k]) for k in ("one", "lockstep", "naive"))
    shares = {b: t.medians() for b, t in timed.items()}
    ratios = [args.batch * a / b for a, b in zip(times["one"], times["lockstep"], strict=True)]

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
    print("Share of an iteration per block (timed by wrappers of the blocks' methods, which add "
          "to 'other' part of their own cost; medians over the rounds):")
    _print_shares(shares, _BUCKETS, "{:,.0f}")
    print()
    print("The choice's two blocks timed apart, in loops whose choice calls their entry points "
          "(Reflexes._decide, MotorMap._act_arrays) instead of the one compiled call:")
    _print_shares({b: t.medians() for b, t in split.items()}, _SPLIT, "{:,.1f}")
    # the target's share: in a loop that times settle, sensing and physics only (a wrapper's
    # own cost falls partly outside the block it times); the table's loop gives it too
    rests, table = core.rests(), timed[1].rests()
    print()
    print(f"at 1 robot, everything but settle, sensing and physics: "
          f"{statistics.median(rests):.1%} (target < 20%; {min(rests):.1%} to {max(rests):.1%} "
          f"over the rounds, in a loop with those three blocks timed; "
          f"{statistics.median(table):.1%} with every block timed); lockstep speed-up at "
          f"{args.batch}: {(args.batch / tb) * t1:.1f}x (target >= 10x; {min(ratios):.1f}x to "
          f"{max(ratios):.1f}x over the {args.rounds} rounds, median of the rounds' own ratios "
          f"{statistics.median(ratios):.1f}x)")


def _print_shares(shares, names, fmt: str) -> None:
    """The table of ``names``' us per iteration and shares, a column pair per batch size
    (``shares``: batch -> ``_Timed.medians()``)."""
    print()
    print("| block | " + " | ".join(f"{b} robot(s): us / iteration | share" for b in shares)
          + " |")
    print("|---|" + "---:|---:|" * len(shares))
    for name in names:
        cells = []
        for per_block, share in shares.values():
            cells += [fmt.format(per_block[name] * 1e6), f"{share[name]:.1%}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


class _Timed:
    """A loop of ``batch`` robots whose blocks add their times to per-round totals."""

    def __init__(self, parts, batch: int, blocks: str = "all") -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.loop, self.modes = _make(parts, batch, list(range(batch)), timed=self.totals,
                                      blocks=blocks)
        self.buckets = {"all": _BUCKETS, "split": (*_BUCKETS[:3], *_SPLIT, *_BUCKETS[4:]),
                        "core": (*_BUCKETS[:3], "other")}[blocks]
        self.rounds: list[dict[str, float]] = []

    def round(self, iters: int) -> None:
        """Run ``iters`` iterations; keep each block's seconds per iteration ("other": the
        rest of the iteration) and the whole ("total")."""
        self.totals.clear()
        per = _per_iteration(self.loop, self.modes, iters)
        out = {k: self.totals.get(k, 0.0) / iters for k in self.buckets}
        out["other"] = per - sum(v for k, v in out.items() if k != "other")
        out["total"] = per
        self.rounds.append(out)

    def rests(self) -> list[float]:
        """Per round: the share of the iteration outside settle, sensing and physics."""
        return [1 - sum(r[k] for k in _BUCKETS[:3]) / r["total"] for r in self.rounds]

    def medians(self) -> tuple[dict[str, float], dict[str, float]]:
        """Per block: the median seconds per iteration, and the median share."""
        return ({k: statistics.median(r[k] for r in self.rounds) for k in self.buckets},
                {k: statistics.median(r[k] / r["total"] for r in self.rounds)
                 for k in self.buckets})

if __name__ == "__main__":
    main()
