"""Benchmark of the whole sensing-perception-action loop (neffer.loop) in phase-2 mode (motor
map acting and learning, RF learning): iterations per second at 1 robot and at 64 robots in
lockstep, against the naive way to run 64 robots (64 separate batch-1 loops, one after the
other), the batched settle per pattern, and the share of an iteration spent in each block.

    .venv/bin/python benchmarks/bench_loop.py [--rounds 7] [--batch 64] [--navigation paper]
    .venv/bin/python benchmarks/bench_loop.py --baseline <git revision>

``--navigation`` (``paper``, the default, or ``target``) picks the checkout's ``navigation``
config: with ``paper`` the motor map acts wherever no US is sensed, on every robot of the
phase-2 loop, the work per iteration of a tree without the option (such a tree runs its only
navigation, the paper's).

``--baseline`` runs the same cases on the code of another revision (checked out in a
temporary git worktree) side by side: each tree runs in its own process, the two take turns
round by round (so that a slow spell of the shared machine falls on both), and the table
gives both trees' medians and their ratios. Only public API is timed (``Loop.step``,
``settle(net, x0)``); the block shares of the checkout are taken by wrapping the blocks' public
methods on their instances.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
_CASES = ("one", "lockstep", "naive", "settle")
_BUCKETS = ("settle", "sensing", "physics", "reflexes", "motor-map action",
            "learning (RF, motor map)", "other")


# ------------------------------------------------------------------------------ the worker
def _make(parts, batch: int, seeds):
    """A loop of ``batch`` robots (public API only) and its phase-2 modes."""
    from neffer import Loop, Modes, RobotRNG, WorldBatch
    from neffer.sensing import CS_NAMES

    agent = parts.make_agent(batch)
    rng = RobotRNG(seeds)
    agent.reward.reset_parameters(uniform=rng.uniform(len(CS_NAMES)))
    mm = agent.motor_map
    mm.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
    world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
    return Loop(world, agent, rng), Modes.fill(batch, learn_rf=True, policy=0,
                                               learn_mm=True, explore_mm=True)


def _per_iteration(loop, modes, iters: int) -> float:
    t0 = time.perf_counter()
    for _ in range(iters):
        loop.step(modes)
    return (time.perf_counter() - t0) / iters


class _TimedReflexes:
    """The reflexes, their calls timed (a frozen dataclass: its ``__call__`` cannot be set on
    the instance)."""

    def __init__(self, reflexes, totals) -> None:
        self._r, self._totals = reflexes, totals

    def __getattr__(self, name):
        return getattr(self._r, name)

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self._r(*args, **kwargs)
        finally:
            self._totals["reflexes"] += time.perf_counter() - t0


def _timed_loop(parts, batch: int):
    """A loop whose blocks' public methods add their seconds to ``totals``."""
    loop, modes = _make(parts, batch, list(range(batch)))
    totals: dict[str, float] = defaultdict(float)
    agent, world = loop.agent, loop.world
    learning = _BUCKETS[5]
    for obj, name, bucket in ((world, "sense", "sensing"), (world, "step", "physics"),
                              (agent.reward, "step", learning),
                              (agent.motor_map, "learn", learning),
                              (agent.motor_map, "act", "motor-map action")):
        fn = getattr(obj, name)

        def timed(*args, _fn=fn, _bucket=bucket, **kwargs):
            t0 = time.perf_counter()
            try:
                return _fn(*args, **kwargs)
            finally:
                totals[_bucket] += time.perf_counter() - t0
        object.__setattr__(obj, name, timed)
    _time_settle(agent.net, totals)
    agent.reflexes = _TimedReflexes(agent.reflexes, totals)
    return loop, modes, totals


def _time_settle(net, totals: dict[str, float]) -> None:
    """Time the settles of ``net`` into ``totals["settle"]``: the loop calls the function
    ``settle(net, x0)`` of its module (a tree whose ``RDCNN`` has a ``settle`` method is timed
    on the instance), so the module's name is wrapped, counting only this net's calls."""
    import neffer.loop as loop_module

    if hasattr(net, "settle"):
        fn = net.settle

        def timed_method(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                totals["settle"] += time.perf_counter() - t0
        object.__setattr__(net, "settle", timed_method)
        return
    fn = loop_module.settle

    def timed(first, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(first, *args, **kwargs)
        finally:
            if first is net:
                totals["settle"] += time.perf_counter() - t0
    loop_module.settle = timed


def _worker(args) -> None:
    """Answer each line ``round`` on stdin with one JSON line of this tree's times."""
    import torch

    from neffer.config import build, compose_config
    from neffer.perception import RDCNN
    from neffer.perception.settle import settle
    from neffer.sensing import afferent_map, sensor_like

    torch.set_num_threads(1)
    has_navigation = (Path.cwd() / "conf" / "navigation").is_dir()
    parts = build(compose_config(*([f"navigation={args.navigation}"] if has_navigation
                                   else [])))
    b = args.batch
    one = _make(parts, 1, [0])
    lockstep = _make(parts, b, list(range(b)))
    naive = [_make(parts, 1, [s]) for s in range(b)]
    net = RDCNN()
    x0 = afferent_map(sensor_like(b, torch.Generator().manual_seed(0)), dtype=net.A.dtype)
    blocks = {n: _timed_loop(parts, n) for n in (1, b)} if args.blocks else {}
    for lp, md in [one, lockstep, *naive, *((t[0], t[1]) for t in blocks.values())]:
        _per_iteration(lp, md, 50)  # warm-up (and the first compile)
    settle(net, x0)
    print("ready", flush=True)
    n_one, n_lock, n_naive = args.iters, max(args.iters // 5, 10), max(args.iters // 20, 3)
    for line in sys.stdin:
        if line.strip() != "round":
            break
        out = {"one": _per_iteration(*one, n_one),
               "lockstep": _per_iteration(*lockstep, n_lock)}
        t0 = time.perf_counter()
        for _ in range(n_naive):
            for lp, md in naive:
                lp.step(md)
        out["naive"] = (time.perf_counter() - t0) / n_naive
        t0 = time.perf_counter()
        for _ in range(20):
            settle(net, x0)
        out["settle"] = (time.perf_counter() - t0) / 20 / b
        for n, (lp, md, totals) in blocks.items():
            totals.clear()
            per = _per_iteration(lp, md, n_one if n == 1 else n_lock)
            iters = n_one if n == 1 else n_lock
            row = {k: totals.get(k, 0.0) / iters for k in _BUCKETS[:-1]}
            row["other"] = per - sum(row.values())
            row["total"] = per
            out[f"blocks_{n}"] = row
        print(json.dumps(out), flush=True)


# -------------------------------------------------------------------------------- the main
def _start(tree: Path, args, blocks: bool) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--batch",
           str(args.batch), "--iters", str(args.iters), "--navigation", args.navigation] + (
        ["--blocks"] if blocks else [])
    proc = subprocess.Popen(cmd, env=env, cwd=tree, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"bench_loop: the worker in {tree} did not start")
    return proc


def _round(proc: subprocess.Popen) -> dict:
    proc.stdin.write("round\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=300, help="iterations per round at batch 1")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=7,
                    help="rounds of the cases in turn; each case's time is its median")
    ap.add_argument("--baseline", default=None,
                    help="a git revision whose code runs the same cases side by side")
    ap.add_argument("--navigation", default="paper", choices=("paper", "target"),
                    help="the checkout's navigation config (a tree without one: the paper's)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--blocks", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(args)
        return

    trees = {"this checkout": _ROOT}
    tmp = None
    if args.baseline:
        tmp = tempfile.mkdtemp(prefix="neffer-baseline-")
        subprocess.run(["git", "-C", str(_ROOT), "worktree", "add", "--detach", tmp,
                        args.baseline], check=True, capture_output=True)
        trees = {f"baseline {args.baseline}": Path(tmp), **trees}
    try:
        procs = {name: _start(tree, args, blocks=tree == _ROOT) for name, tree in trees.items()}
        runs: dict[str, list[dict]] = defaultdict(list)
        for _ in range(args.rounds):
            for name, proc in procs.items():
                runs[name].append(_round(proc))
        for proc in procs.values():
            proc.stdin.close()
            proc.wait()
    finally:
        if tmp is not None:
            subprocess.run(["git", "-C", str(_ROOT), "worktree", "remove", "--force", tmp],
                           check=False, capture_output=True)
    _report(args, runs)


def _report(args, runs: dict[str, list[dict]]) -> None:
    import torch

    b = args.batch
    med = {name: {k: statistics.median(r[k] for r in rs) for k in _CASES}
           for name, rs in runs.items()}
    print(f"# bench_loop: arena 'training', phase-2 modes, navigation={args.navigation}, "
          f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"1 torch thread, {args.rounds} rounds (medians)")
    print()
    print("| code | 1 robot ms / iteration | 64 in lockstep ms / iteration | lockstep "
          "robot-iterations / s | lockstep vs 1 robot | naive 64 batch-1 loops ms | "
          "batched settle ms / pattern |".replace("64", str(b)))
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, m in med.items():
        print(f"| {name} | {m['one'] * 1e3:.3f} | {m['lockstep'] * 1e3:.2f} | "
              f"{b / m['lockstep']:,.0f} | {b * m['one'] / m['lockstep']:.1f}x | "
              f"{m['naive'] * 1e3:.2f} | {m['settle'] * 1e3:.4f} |")
    if len(med) == 2:
        (old_name, old), (_, new) = med.items()
        rounds = list(zip(*runs.values(), strict=True))

        def spread(key):
            rs = [n[key] / o[key] for o, n in rounds]
            return f"{statistics.median(rs):.2f}x ({min(rs):.2f}x to {max(rs):.2f}x)"
        print()
        print(f"Against {old_name} (new / old, median of the rounds' own ratios and their "
              f"range):")
        print()
        print("| case | time per iteration, new / old |")
        print("|---|---:|")
        print(f"| 1 robot | {spread('one')} |")
        print(f"| {b} robots in lockstep | {spread('lockstep')} |")
        print(f"| batched settle per pattern | {spread('settle')} |")
        print()
        print(f"robot-iterations / s at {b} in lockstep: {b / new['lockstep']:,.0f} new, "
              f"{b / old['lockstep']:,.0f} old ({old['lockstep'] / new['lockstep']:.2f}x)")
    rs = runs["this checkout"]
    if "blocks_1" in rs[0]:
        print()
        print("Share of an iteration per block (this checkout; the blocks' public methods "
              "timed by wrappers, whose own cost falls partly in 'other'):")
        print()
        print(f"| block | 1 robot: us / iteration | share | {b} robots: us / iteration | "
              f"share |")
        print("|---|---:|---:|---:|---:|")
        for k in _BUCKETS:
            cells = []
            for n in (1, b):
                rows = [r[f"blocks_{n}"] for r in rs]
                cells += [f"{statistics.median(r[k] for r in rows) * 1e6:,.0f}",
                          f"{statistics.median(r[k] / r['total'] for r in rows):.1%}"]
            print(f"| {k} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
