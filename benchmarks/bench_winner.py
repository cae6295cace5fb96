"""Benchmark of the motor map's winner search (``MotorMap.winner``, paper §2.3) against the
naive broadcast form it replaced, at several batch sizes.

    .venv/bin/python benchmarks/bench_winner.py [--batches 1,8,64,512] [--threads 1]

Both compute ``argmin_r ||v - w_in_r||`` over N = 64 units of D = 25 inputs in float64 for B
robots: the broadcast form ``(v[:, None] - w_in).square().sum(-1).argmin(-1)``, and
``MotorMap.winner`` (``torch.cdist`` in its direct mode). Times are
``torch.utils.benchmark`` medians per call, the two cases measured in turns.
"""

from __future__ import annotations

import argparse

import torch
from torch.utils import benchmark


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batches", default="1,8,64,512")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    from neffer import MotorMap

    print(f"\nwinner search, N = 64 units, D = 25, float64, {args.threads} thread(s), "
          f"{args.rounds} rounds (medians of the rounds' medians)")
    print("| B | broadcast (us) | MotorMap.winner (us) | speed-up |\n|---:|---:|---:|---:|")
    for b in (int(x) for x in args.batches.split(",")):
        mm = MotorMap(batch_size=b)
        v = torch.rand(b, 25, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
        w = mm.w_in
        assert torch.equal(mm.winner(v), (v[:, None] - w).square().sum(-1).argmin(-1))
        old, new = [], []
        for _ in range(args.rounds):
            old.append(benchmark.Timer("(v[:, None] - w).square().sum(-1).argmin(-1)",
                                       globals={"v": v, "w": w}).blocked_autorange().median)
            new.append(benchmark.Timer("mm.winner(v)", globals={"mm": mm, "v": v})
                       .blocked_autorange().median)
        o, n = sorted(old)[len(old) // 2], sorted(new)[len(new) // 2]
        print(f"| {b} | {o * 1e6:,.1f} | {n * 1e6:,.1f} | {o / n:.2f}x |")


if __name__ == "__main__":
    main()
