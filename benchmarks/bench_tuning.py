"""Benchmark of gradient tuning (``cnn=tuned``): the cost of one tuning step against the forward
settle of the same replay batch, per gradient mode, and the share of tuning in a tuned run.

    .venv/bin/python benchmarks/bench_tuning.py [--batch 256] [--phase2 20000] [--reps 5]
        [--guard-study]

Table 1: a replay batch of ``--batch`` entries gathered by a real tuned run (phase 2 of a short
experiment), settled without autograd (the loop's forward settle) and as one tuning step
(differentiable settle, objective, backward, Adam) in each gradient mode; their ratio.
Table 2: the default experiment (``--phase2`` phase-2 iterations) run hand-set on the tuned
arm's feature (``cnn.feature=tanh``) and tuned (``cnn=tuned``), same seed: wall times, the
time inside tuning steps, and the tuned/hand-set ratio. Target: at most 1.5x.
Table 3 (``--guard-study``): the tuned arm with the settle guard off, half on, and on.
Timings on one torch thread; the machine is shared, so compare the ratios.
"""

from __future__ import annotations

import argparse
import platform
import time
import warnings

import torch
from bench_settle import median_s

from neffer.config import build, compose_config
from neffer.perception.settle import settle
from neffer.protocol import Experiment


def _experiment(*overrides: str) -> Experiment:
    parts = build(compose_config(*overrides))
    return Experiment(make_agent=parts.make_agent, world_config=parts.world,
                      layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=parts.seeds,
                      protocol=parts.protocol)


def _timed_steps(exp: Experiment) -> list[float]:
    """Wrap the experiment's tuner so that each step's wall time is recorded."""
    tuner, spent = exp.agent.tuner, []
    step = tuner.step

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return step(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - t0)
    tuner.step = timed
    return spent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=256, help="replay batch of one step")
    ap.add_argument("--phase2", type=int, default=20000, help="phase-2 iterations of table 2")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--guard-study", action="store_true",
                    help="add table 3: the tuned arm with and without the settle guard")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"# bench_tuning: {platform.processor() or platform.machine()}, "
          f"torch {torch.__version__}, 1 torch thread")

    # a real replay buffer: a short tuned run's phase 2
    exp = _experiment("cnn=tuned", "protocol.phase2_iterations=3000", "protocol.eval_arenas=[]",
                      "protocol.eval_iterations=1", "protocol.control=false")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unsettled patterns are counted, not printed
        exp.run(progress_bar=False)
    tuner = exp.agent.tuner
    x0, _, _ = tuner.replay.sample(args.batch, torch.Generator().manual_seed(0))
    net, mm = tuner.net, exp.agent.motor_map
    print(f"\nTable 1: one tuning step on a replay batch of {x0.shape[0]} (from a tuned "
          f"run's phase 2, {len(tuner.replay)} entries) against its forward settle")
    print()
    print("| gradient mode | forward settle ms | tuning step ms | step / settle |")
    print("|---|---:|---:|---:|")
    with torch.no_grad():
        settle(net, x0, **tuner.settle_kwargs)
        fwd = median_s(lambda: settle(net, x0, **tuner.settle_kwargs), args.reps)
    state = tuner.checkpoint()
    for grad in ("implicit", "unrolled", "adjoint"):
        tuner.settle_kwargs["grad"] = grad

        def one() -> None:
            tuner.restore(state)  # every repetition steps from the same templates
            tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
        one()
        reps = args.reps if grad == "implicit" else max(2, args.reps // 2)
        t = median_s(one, reps)
        print(f"| {grad} | {fwd * 1e3:.1f} | {t * 1e3:.1f} | {t / fwd:.1f}x |")

    print(f"\nTable 2: the default experiment, {args.phase2} phase-2 iterations, seed 0")
    print()
    print("| arm | wall s | in tuning steps s | steps | vs hand-set |")
    print("|---|---:|---:|---:|---:|")
    common = (f"protocol.phase2_iterations={args.phase2}",)
    t0 = time.perf_counter()
    _experiment("cnn.feature=tanh", *common).run(progress_bar=False)
    hand = time.perf_counter() - t0
    print(f"| hand-set (cnn.feature=tanh) | {hand:.1f} | 0 | 0 | 1.00x |")
    exp = _experiment("cnn=tuned", *common)
    spent = _timed_steps(exp)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp.run(progress_bar=False)
    tuned = time.perf_counter() - t0
    print(f"| tuned (cnn=tuned, implicit) | {tuned:.1f} | {sum(spent):.1f} | {len(spent)} | "
          f"{tuned / hand:.2f}x |")
    print(f"\ntuning share of the tuned run: {sum(spent) / tuned:.1%}; tuned / hand-set "
          f"{tuned / hand:.2f}x (target <= 1.5x)")
    if args.guard_study:
        guard_study(args.phase2 // 2)


def guard_study(phase2: int) -> None:
    """Table 3: what the settle guard's defaults rest on: the tuned arm with the guard off,
    with its settled-fraction test only, and with both tests (the default)."""
    print(f"\nTable 3: the settle guard, tuned arm, {phase2} phase-2 iterations, seed 0")
    print()
    print("| guard | phase-2 settle time (mean) | unsettled phase-2 patterns | "
          "steps undone | last step: samples used / drawn | wall s |")
    print("|---|---:|---:|---:|---:|---:|")
    common = (f"protocol.phase2_iterations={phase2}", "protocol.eval_arenas=[]",
              "protocol.eval_iterations=1")
    for name, guard in (("off", ("cnn.tuning.guard_samples=0",)),
                        ("settled fraction only", ("cnn.tuning.max_settle_growth=inf",)),
                        ("settled fraction and settle time (default)", ())):
        exp = _experiment("cnn=tuned", *common, *guard)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the unsettled patterns are counted below
            (s,) = exp.run(progress_bar=False)
        wall = time.perf_counter() - t0
        tuner, p2 = exp.agent.tuner, s["phase_2"]
        last = tuner.log[-1]
        print(f"| {name} | {p2['settle_time_mean']:.1f} | {p2['unsettled']} of "
              f"{p2['iterations']} | {tuner.totals['undone']} | {last['used']} / "
              f"{last['samples']} | {wall:.1f} |")


if __name__ == "__main__":
    main()
