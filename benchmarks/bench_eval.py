"""Benchmark of the evaluation on a suite (neffer.evaluation) and of the protocol's cost per
robot-iteration, with the thread count on an idle and on a busy machine.

    .venv/bin/python benchmarks/bench_eval.py [--seeds 7] [--iters 150] [--rounds 3]
        [--alone 12] [--protocol-seeds 21] [--protocol-iters 600] [--threads 1,2]

Cases, each timed ``--rounds`` times (medians; the rounds take turns, so a slow spell of the
shared machine falls on every case):

1. **suite in lockstep**: the learner, control and designed robot of ``--seeds`` seeds (a short
   trained run) on the light suite's 14 episodes, in one ``run_suite`` call, ``--iters``
   iterations (the learners in one batch, the references, whose policies read no pattern, in
   a batch that settles nothing); and the same with every robot in one batch that settles
   (``settle_all=True``); robot-iterations per second;
2. **one by one** (the naive baseline): the same robots and episodes, each run alone (a
   batch of one), on ``--alone`` of them; robot-iterations per second;
3. **protocol vs the bare loop**: the experiment (``neffer.protocol.Experiment``, its records,
   logging and phase bookkeeping) of ``--protocol-seeds`` seeds (3 robots each) against the
   bare ``Loop.step`` of as many robots in the same modes (``bench_loop``'s case), each built
   and run whole for ``--protocol-iters`` iterations: seconds per robot-iteration, and their
   ratio;
4. **threads**: the suite in lockstep at each ``--threads`` count, on the idle machine and with
   a busy-loop process on one core (as in a ``--jobs 2`` sweep, where the other job holds the
   other core).

Prints one table per case; the ratios are what to compare across runs.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import time


def _busy(stop) -> None:  # pragma: no cover - runs in a child process
    x = 0
    while not stop.is_set():
        for _ in range(100000):
            x += 1


def _trained(seeds: int):
    from neffer import Experiment
    from neffer.config import build, compose_config
    from neffer.evaluation.trained import suite_episodes

    seed_list = ",".join(map(str, range(seeds)))
    parts = build(compose_config("protocol.phase1_rf_updates=20",
                                 "protocol.phase2_iterations=300", "protocol.eval_iterations=0",
                                 f"seed=[{seed_list}]"))
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world, layout=parts.layout,
                     eval_layouts={}, seeds=parts.seeds, protocol=parts.protocol)
    exp.run(progress_bar=False)
    return parts, exp, suite_episodes(parts)


def _suite_rate(parts, exp, episodes, entrants, iters: int, settle_all: bool = False) -> float:
    """Robot-iterations per second of one run_suite of ``entrants`` x ``episodes``
    (``settle_all``: every robot in the one batch that settles, also those whose policy
    reads no pattern)."""
    from dataclasses import replace

    from neffer.evaluation import run_suite
    from neffer.evaluation.trained import frozen_agents

    eps = [replace(e, iterations=iters) for e in episodes]
    make = frozen_agents(parts, exp.agent.net)
    t0 = time.perf_counter()
    run_suite(make, entrants, eps, parts.world, trained=exp.agent, pruned=exp.progress.pruned,
              settle_all=settle_all)
    return len(entrants) * len(eps) * iters / (time.perf_counter() - t0)


def _alone_rate(parts, exp, episodes, entrants, iters: int, n: int) -> float:
    from dataclasses import replace

    from neffer.evaluation import run_suite
    from neffer.evaluation.trained import frozen_agents

    make = frozen_agents(parts, exp.agent.net)
    pairs = [(en, ep) for en in entrants for ep in episodes][:: max(1, len(entrants)
                                                                   * len(episodes) // n)][:n]
    t0 = time.perf_counter()
    for en, ep in pairs:
        run_suite(make, [en], [replace(ep, iterations=iters)], parts.world, trained=exp.agent,
                  pruned=exp.progress.pruned)
    return len(pairs) * iters / (time.perf_counter() - t0)


def _protocol_vs_loop(seeds: int, iters: int) -> tuple[float, float]:
    """Seconds per robot-iteration, each run built and run whole: the experiment's phase 2
    (all learners in it from the start: phase1_rf_updates=0; its records, logging and phase
    bookkeeping), against the bare loop of as many robots in its modes (its world and agent
    built the same way)."""
    import torch

    from neffer import Experiment, Loop, Modes, RobotRNG, WorldBatch
    from neffer.config import build, compose_config

    seed_list = list(range(seeds))
    parts = build(compose_config("protocol.phase1_rf_updates=0",
                                 f"protocol.phase2_iterations={iters}",
                                 "protocol.eval_iterations=0",
                                 f"seed=[{','.join(map(str, seed_list))}]"))
    t0 = time.perf_counter()
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts={}, seeds=parts.seeds,
                     protocol=parts.protocol)
    exp.run(progress_bar=False)
    b = exp.batch_size
    protocol = (time.perf_counter() - t0) / (b * iters)
    n = seeds
    lr = torch.tensor([True] * n + [False] * 2 * n)
    modes = Modes(learn_rf=torch.tensor([True] * 2 * n + [False] * n),
                  policy=torch.tensor([0] * n + [-1] * n + [1] * n), learn_mm=lr,
                  explore_mm=lr)
    t0 = time.perf_counter()
    agent = parts.make_agent(b)
    rng = RobotRNG(seed_list * 3)
    agent.reward.reset_parameters(uniform=rng.uniform(len(parts.world.cs_names)))
    mm = agent.motor_map
    mm.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
    loop = Loop(WorldBatch(parts.layout, batch_size=b, config=parts.world), agent, rng)
    for _ in range(iters):
        loop.step(modes)
    bare = (time.perf_counter() - t0) / (b * iters)
    return protocol, bare


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=7, help="seeds of the evaluated run")
    p.add_argument("--iters", type=int, default=150, help="iterations of each episode")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--alone", type=int, default=12, help="robot-episodes run one by one")
    p.add_argument("--protocol-seeds", type=int, default=21)
    p.add_argument("--protocol-iters", type=int, default=600)
    p.add_argument("--threads", default="1,2")
    args = p.parse_args()
    import torch

    from neffer.evaluation.trained import experiment_entrants

    torch.set_num_threads(1)
    parts, exp, episodes = _trained(args.seeds)
    entrants = experiment_entrants(exp.seeds, exp.groups)
    _suite_rate(parts, exp, episodes[:2], entrants[:2], 5)  # warm-up (kernels from the cache)
    lock, every, alone = [], [], []
    for _ in range(args.rounds):
        lock.append(_suite_rate(parts, exp, episodes, entrants, args.iters))
        every.append(_suite_rate(parts, exp, episodes, entrants, args.iters, settle_all=True))
        alone.append(_alone_rate(parts, exp, episodes, entrants, args.iters, args.alone))
    b = len(entrants) * len(episodes)
    print(f"\nsuite: {len(episodes)} episodes x {len(entrants)} robots = {b} in lockstep, "
          f"{args.iters} iterations, torch threads 1, {args.rounds} rounds (medians)")
    print("| case | robot-iterations / s | vs one by one |\n|---|---:|---:|")
    m_lock, m_alone = statistics.median(lock), statistics.median(alone)
    m_every = statistics.median(every)
    print(f"| suite in lockstep ({b} robots; the references' batch settles nothing) | "
          f"{m_lock:,.0f} | {m_lock / m_alone:.1f}x |")
    print(f"| the same, every robot settling (`settle_all=True`) | {m_every:,.0f} | "
          f"{m_every / m_alone:.1f}x |")
    print(f"| one by one ({args.alone} robot-episodes) | {m_alone:,.0f} | 1.0x |")

    prot, bare = zip(*[_protocol_vs_loop(args.protocol_seeds, args.protocol_iters)
                       for _ in range(args.rounds)], strict=True)
    mp, mb = statistics.median(prot), statistics.median(bare)
    print(f"\nprotocol vs the bare loop: {args.protocol_seeds} seeds = "
          f"{3 * args.protocol_seeds} robots, phase 2, {args.protocol_iters} iterations")
    print("| case | us / robot-iteration | ratio |\n|---|---:|---:|")
    print(f"| Experiment (records, logging, phases) | {mp * 1e6:.1f} | {mp / mb:.2f}x |")
    print(f"| bare Loop.step, same modes | {mb * 1e6:.1f} | 1.00x |")

    counts = [int(t) for t in args.threads.split(",")]
    rows = []
    for busy in (False, True):
        stop = multiprocessing.Event()
        hog = multiprocessing.Process(target=_busy, args=(stop,)) if busy else None
        if hog is not None:
            hog.start()
        try:
            for n in counts:
                torch.set_num_threads(n)
                rates = [_suite_rate(parts, exp, episodes, entrants, args.iters)
                         for _ in range(args.rounds)]
                rows.append((busy, n, statistics.median(rates)))
        finally:
            if hog is not None:
                stop.set()
                hog.join()
    torch.set_num_threads(1)
    print(f"\nthreads: the suite in lockstep ({b} robots), idle and with one core busy")
    print("| machine | torch threads | robot-iterations / s | vs 1 thread |\n|---|---:|---:|---:|")
    for busy, n, rate in rows:
        one = next(r for bz, k, r in rows if bz == busy and k == counts[0])
        print(f"| {'one core busy' if busy else 'idle'} | {n} | {rate:,.0f} | "
              f"{rate / one:.2f}x |")


if __name__ == "__main__":
    main()
