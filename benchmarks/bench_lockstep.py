"""Benchmark of the comparison's runs (``make compare``): an arm's S seeds, each tuning or
drawing templates of its own, as one lockstep run (``python -m neffer seed=[...]``: a
``neffer.tuning.TunerBank`` of a tuner per seed, or a ``TemplateBank`` of each seed's random
templates) against the same seeds one process each (``seed=<s>``, as the comparison ran them
before), each the whole app: start-up, training, the suite.

    .venv/bin/python benchmarks/bench_lockstep.py [--arms tuned,blackbox,random_turing]
        [--seeds 4] [--phase2 2000] [--suite light]

Both ways run the learners alone (``protocol.control=false protocol.designed=false``, as the
comparison's non-hand-set arms do) on a shortened phase 2, one torch thread, one process at a
time. Prints per arm the wall time both ways, their ratio, and the seeds' training iterations
per second; checks that every seed's summary record (less its wall times) and its episode
counts on the suite are the same both ways, bit for bit. The machine is shared: compare the
ratios.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from neffer.app import strip_timing

COMMON = ("protocol.control=false", "protocol.designed=false", "cnn.feature=tanh",
          "protocol.eval_iterations=0", "figures=false", "threads=1")


def _run(arm: str, seeds: list[int], run_dir: Path, phase2: int, suite: str) -> float:
    """One ``python -m neffer`` run of ``seeds``; its wall time in seconds."""
    seed = str(seeds[0]) if len(seeds) == 1 else f"[{','.join(map(str, seeds))}]"
    cmd = [sys.executable, "-m", "neffer", f"cnn={arm}", f"seed={seed}", *COMMON,
           f"eval={suite}", f"protocol.phase2_iterations={phase2}", f"hydra.run.dir={run_dir}"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _counts(run_dir: Path, seed: int) -> list[tuple]:
    records = json.loads((run_dir / "evaluation.json").read_text())["records"]
    return [(r["agent"], r["layout"], r["start"], r["targets"], r["collisions"])
            for r in records if r["seed"] == seed]


def _same(lock: Path, alone: dict[int, Path]) -> bool:
    """Every seed's record and suite counts are the lockstep run's."""
    runs = json.loads((lock / "summary.json").read_text())["runs"]
    for i, (seed, path) in enumerate(alone.items()):
        mine = strip_timing({k: v for k, v in runs[i].items() if k not in ("templates",
                                                                            "tuning")})
        solo = strip_timing(json.loads((path / "summary.json").read_text())["runs"][0])
        if mine != solo or _counts(lock, seed) != _counts(path, seed):
            return False
    return True


def _iterations(run_dir: Path) -> int:
    """The seeds' training iterations (phases 1 and 2)."""
    runs = json.loads((run_dir / "summary.json").read_text())["runs"]
    return sum(r["phase_1"]["iterations"] + r["phase_2"]["iterations"] for r in runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", default="tuned,blackbox,random_turing")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--phase2", type=int, default=2000, help="phase-2 iterations per seed")
    ap.add_argument("--suite", default="light")
    args = ap.parse_args()
    seeds = list(range(1000, 1000 + args.seeds))
    print(f"lockstep runs of {args.seeds} seeds against one process per seed; phase 2 of "
          f"{args.phase2} iterations, eval={args.suite}; torch {torch.__version__}, "
          f"{platform.processor() or platform.machine()}, one thread\n")
    print("| arm | one lockstep run (s) | one process per seed (s) | ratio | "
          "training its/s, lockstep | per seed | same records |")
    print("|---|---:|---:|---:|---:|---:|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for arm in args.arms.split(","):
            lock = Path(tmp) / arm / "lockstep"
            t_lock = _run(arm, seeds, lock, args.phase2, args.suite)
            alone = {s: Path(tmp) / arm / f"seed{s}" for s in seeds}
            t_alone = sum(_run(arm, [s], path, args.phase2, args.suite)
                          for s, path in alone.items())
            its = _iterations(lock)
            print(f"| {arm} | {t_lock:.1f} | {t_alone:.1f} | {t_alone / t_lock:.2f}x | "
                  f"{its / t_lock:,.0f} | {its / t_alone:,.0f} | "
                  f"{'yes' if _same(lock, alone) else 'NO'} |", flush=True)
    print("\nthe wall times are whole runs (start-up, training, the suite); its/s counts the "
          "training iterations of all seeds over that wall time")


if __name__ == "__main__":
    main()
