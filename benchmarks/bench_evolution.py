"""Benchmark of the ``cnn=evolved`` search: one CMA-ES generation of P candidates x S seeds as
one lockstep batch (``neffer.evolution.Evolution.score_generation``: the candidates' robots
learn side by side, their RD-CNN a ``TemplateBank``, then one frozen suite of the training and
validation layouts), against the same candidates run one process each (``python
benchmarks/bench_evolution.py --one K``: candidate K's S robots and its own suite, one
process after the other, each with its start-up), on the same shortened protocol.

    .venv/bin/python benchmarks/bench_evolution.py [--popsize 8] [--seeds 2] [--phase2 2000]

Prints the candidates' robot iterations per second both ways (their training and their
frozen episodes: the same work both ways; each process also runs its own reference robots,
which the lockstep generation runs once) and their ratio, and checks that both gave every
candidate the same fitness (the lockstep batch changes no robot's run). Then the cost of the
bank itself: one loop iteration (learning, exploring) of the generation's robots when they
perceive with their candidates' templates (a ``TemplateBank`` of P + 1 nets) against the
same robots on one shared net. One torch thread; the machine is shared, so compare the
ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import subprocess
import sys
import time

import numpy as np
import torch

from neffer import Loop, Modes, RobotRNG, TemplateBank, WorldBatch
from neffer.config import build, compose_config
from neffer.evolution import Evolution
from neffer.perception import region_scalars


def _search(popsize: int, seeds: int, phase2: int) -> Evolution:
    parts = build(compose_config("cnn=evolved", f"cnn.evolution.popsize={popsize}",
                                 f"cnn.evolution.seeds={seeds}",
                                 f"protocol.phase2_iterations={phase2}", "eval=none"))
    return Evolution(parts, parts.evolution, seed=0)


def _candidates(search: Evolution, popsize: int) -> list[np.ndarray]:
    """The first generation CMA-ES asks (the search's own seed)."""
    cma = search.config.require_cmaes().CMA(
        mean=np.zeros(5), sigma=search.config.sigma, seed=0, population_size=popsize)
    return [cma.ask() for _ in range(popsize)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--phase2", type=int, default=2000, help="phase-2 iterations per robot")
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(1)
    search = _search(args.popsize, args.seeds, args.phase2)
    thetas = _candidates(search, args.popsize)
    if args.one is not None:  # one candidate in this process: the naive way's unit
        records, its = search.score_generation([thetas[args.one]], g=1)
        print(json.dumps({"fitness": records[0]["fitness"], "robot_iterations": its}))
        return

    episodes = search.episodes["training"] + search.episodes["validation"]
    references = 2 * args.seeds * sum(ep.iterations for ep in episodes)  # per suite run
    t0 = time.perf_counter()
    records, its_lock = search.score_generation(thetas, g=1)
    wall_lock = time.perf_counter() - t0
    work = its_lock - references  # the candidates' robot iterations
    wall_one, work_one, fit_one = 0.0, 0, []
    for k in range(args.popsize):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, __file__, "--one", str(k), "--popsize",
                              str(args.popsize), "--seeds", str(args.seeds), "--phase2",
                              str(args.phase2)], check=True, capture_output=True, text=True)
        wall_one += time.perf_counter() - t0
        got = json.loads(out.stdout.strip().splitlines()[-1])
        work_one += got["robot_iterations"] - references
        fit_one.append(got["fitness"])
    same = all(a["fitness"] == b for a, b in zip(records, fit_one, strict=True))
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread; "
          f"{args.popsize} candidates x {args.seeds} seeds, phase 2 {args.phase2} iterations, "
          f"{len(search.episodes['training'])} + {len(search.episodes['validation'])} "
          f"frozen episodes of {search.config.iterations} iterations; {work:,} robot "
          f"iterations of the candidates ({work_one:,} the other way)")
    print()
    print("| way | wall s | candidates' robot iterations / s | vs one process each |")
    print("|---|---:|---:|---:|")
    print(f"| one process per candidate, one after the other | {wall_one:.1f} | "
          f"{work_one / wall_one:,.0f} | 1.0x |")
    print(f"| one lockstep generation (`Evolution.score_generation`) | {wall_lock:.1f} | "
          f"{work / wall_lock:,.0f} | {(work / wall_lock) / (work_one / wall_one):.1f}x |")
    print()
    print(f"every candidate's fitness the same both ways, bit for bit: {same}")
    print()
    _bank_table(search, thetas, args.seeds)


def _bank_table(search: Evolution, thetas: list[np.ndarray], seeds: int, n: int = 300) -> None:
    """ms per loop iteration of (P + 1) x seeds robots, on a bank of their templates and on
    one shared net."""
    nets = [search.net(region_scalars(torch.as_tensor(t), search.reference).tolist())
            for t in thetas] + [search.parts.net]
    b = len(nets) * seeds
    bank = TemplateBank(nets, torch.arange(len(nets)).repeat_interleave(seeds))
    rows = []
    for name, net in (("one shared net", search.parts.net),
                      (f"a TemplateBank of {len(nets)} template sets", bank)):
        parts = dataclasses.replace(search.parts, net=net)
        agent = parts.make_agent(b)
        loop = Loop(WorldBatch(parts.layout, batch_size=b, config=parts.world), agent,
                    RobotRNG(list(range(b))))
        modes = Modes.fill(b, learn_rf=True, policy=agent.policy_index("motor_map"),
                           learn_mm=True, explore_mm=True)
        for _ in range(20):
            loop.step(modes)
        t0 = time.perf_counter()
        for _ in range(n):
            loop.step(modes)
        rows.append((name, (time.perf_counter() - t0) / n * 1e3))
    print(f"| {b} robots learning, exploring | ms / iteration | vs one net |")
    print("|---|---:|---:|")
    for name, ms in rows:
        print(f"| {name} | {ms:.2f} | {ms / rows[0][1]:.2f}x |")


if __name__ == "__main__":
    main()
