"""Why the fast settle uses SSP-RK3: pattern accuracy of the naive explicit Euler against it.

    .venv/bin/python benchmarks/bench_schemes.py [--n 1000]

Settles ``n`` sensor-like inputs with the default templates four ways and compares the settled
first-layer sign patterns with a float64 dopri5 reference (rtol 1e-9, atol 1e-11, t = 50):
explicit Euler (torchdiffeq, fixed step at 0.9 of its stability bound, t = 50), and the fast
settle (SSP-RK3 at 0.9 of its bound) in float32 and float64. Also prints the cost of one small
eager op, which sets the batch-1 cost of any step-by-step scheme.
"""

from __future__ import annotations

import argparse
import time

import torch
from torchdiffeq import odeint

from neffer import RDCNN, afferent_map, sensor_like
from neffer.perception import stability_bound
from neffer.perception.settle import settle


def signs(state: torch.Tensor) -> torch.Tensor:
    return state[:, 0].clamp(-1, 1).sign()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    torch.set_num_threads(1)
    x0 = afferent_map(sensor_like(args.n, torch.Generator().manual_seed(args.seed)))
    net32, net64 = RDCNN(), RDCNN().double()
    grid = torch.tensor([0.0, 50.0], dtype=torch.float64)
    with torch.no_grad():
        ref = signs(odeint(net64, x0.double(), grid, method="dopri5", rtol=1e-9,
                           atol=1e-11)[-1])
        # Euler is stable for dt < 2 / |l| on the real axis, RK3 for dt < 2.51 / |l|.
        euler_dt = 0.9 * stability_bound(net64) * 2.0 / 2.51
        rows = {
            f"explicit Euler, dt = {euler_dt:.4f} (float64)": signs(odeint(
                net64, x0.double(), grid, method="euler", options={"step_size": euler_dt})[-1]),
            "fast settle, SSP-RK3 (float64)": settle(net64, x0.double()).pattern.sign(),
            "fast settle, SSP-RK3 (float32)": settle(net32, x0).pattern.sign(),
            "dopri5 rtol 1e-5, atol 1e-7 (float32)": signs(odeint(
                net32, x0, grid.float(), method="dopri5", rtol=1e-5, atol=1e-7)[-1]),
        }
    print(f"{args.n} sensor-like inputs, default templates; reference: dopri5 float64 "
          f"rtol 1e-9\n")
    print("| scheme | patterns equal to the reference |")
    print("|---|---:|")
    for name, pat in rows.items():
        agree = (pat == ref).all(-1).all(-1).float().mean()
        print(f"| {name} | {agree:.2%} |")

    x, w = torch.rand(1, 50), torch.rand(50, 50)
    reps = 20000
    with torch.no_grad():
        t0 = time.perf_counter()
        for _ in range(reps):
            torch.addmm(x, x, w)
        op = (time.perf_counter() - t0) / reps
    print(f"\none eager torch.addmm on (1, 50) x (50, 50): {op * 1e6:.1f} us "
          f"(~{2 * 50 * 50 / op / 1e9:.2f} GFLOP/s: the cost is dispatch, not arithmetic)")


if __name__ == "__main__":
    main()
