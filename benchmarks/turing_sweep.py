"""How the default Turing templates were chosen: one command, one table.

    .venv/bin/python benchmarks/turing_sweep.py [--n 2000]

For each candidate (mu, eps, s, D1, D2) that passes the Turing conditions, settle ``n``
sensor-like inputs (``neffer.sensing.sensor_like``) and report the fraction settled, the number
of distinct first-layer patterns (signs of the settled first-layer output), the mean settle
time, the batch-1 cost of the fast settle, and its ratio to torchdiffeq dopri5 (rtol 1e-5,
atol 1e-7, to t = 50) on the same input. The requirement is >= 100 patterns with >= 99% settled;
among the sets that meet it the default trades batch-1 latency against the ratio to dopri5.
"""

from __future__ import annotations

import argparse
import time

import torch
from torchdiffeq import odeint

from neffer.perception import RDCNN, turing_analysis
from neffer.perception.settle import settle
from neffer.sensing import afferent_map, sensor_like

CANDIDATES = [  # (mu, eps, s, D2), D1 = 0.1; the first row is the default, the last "highgain"
    (-0.1, 1.1, 1.2, 3.0), (-0.1, 1.1, 1.2, 10.0), (-0.1, 2.0, 2.1, 2.0), (-0.1, 3.0, 3.1, 1.0),
    (-0.1, 3.0, 3.1, 3.0), (-0.1, 4.0, 4.1, 2.0), (-0.1, 4.0, 4.1, 4.0), (-0.1, 6.0, 6.1, 6.0),
]


def _median_ms(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2] * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="sensor-like inputs per candidate")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    x0 = afferent_map(sensor_like(args.n, torch.Generator().manual_seed(args.seed)))
    print(f"{'mu':>5} {'eps':>4} {'s':>6} {'D1':>4} {'D2':>4} | {'settled':>7} {'patterns':>8} "
          f"{'t mean':>6} {'fast b1 ms':>10} {'dopri5 b1 ms':>12} {'ratio':>6}")
    for mu, eps, s, d2 in CANDIDATES:
        d1 = 0.1
        if not turing_analysis(mu, eps, s, d1, d2).ok:
            print(f"{mu:5} {eps:4} {s:6} {d1:4} {d2:4} | fails the Turing conditions")
            continue
        net = RDCNN.from_turing(mu, eps, s, d1, d2)
        with torch.no_grad():
            res = settle(net, x0, on_unsettled="ignore")
            patterns = len(set(map(tuple, res.pattern.sign().reshape(args.n, -1).tolist())))
            fast = _median_ms(lambda: settle(net, x0[:1]), 21)
            grid = torch.tensor([0.0, 50.0])
            ref = _median_ms(lambda: odeint(net, x0[:1], grid, method="dopri5", rtol=1e-5,
                                            atol=1e-7), 3)
        print(f"{mu:5} {eps:4} {s:6} {d1:4} {d2:4} | {res.converged.float().mean():7.2%} "
              f"{patterns:8d} {res.time.mean():6.2f} {fast:10.2f} {ref:12.0f} {ref / fast:6.0f}",
              flush=True)


if __name__ == "__main__":
    main()
