"""Settle benchmark: the project's fast settle against torchdiffeq dopri5, and the gradient modes.

    .venv/bin/python benchmarks/bench_settle.py [--batches 1 64 4096] [--grad-batch 64]

Table 1, per batch size: ms per pattern of ``settle(RDCNN(), x0)`` (no autograd; its default
``FastSettle(kernel="auto")``, and each of its two inner loops forced) and of
``torchdiffeq.odeint(net, x0, [0, 50], method="dopri5", rtol=1e-5, atol=1e-7)`` on the same
sensor-like inputs in the same run, their ratio, and the agreement of the settled first-layer
patterns (signs of the output). Table 2: for each gradient mode, the cost of the backward pass
(and of forward + backward) relative to the no-autograd forward settle, and the largest
difference of its template gradient from the implicit one. ``--odeint-adjoint`` adds
``torchdiffeq.odeint_adjoint`` through the whole trajectory, to show why it is not a mode.

Timings are medians of repeated runs on one thread (``torch.set_num_threads(1)``, the setting
of one robot per core), so ratios are comparable on a shared, noisy machine.
"""

from __future__ import annotations

import argparse
import time

import torch
from torchdiffeq import odeint, odeint_adjoint

from neffer import RDCNN, FastSettle, afferent_map, sensor_like
from neffer.perception import stability_bound
from neffer.perception.settle import settle


def median_s(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def dopri5(net: RDCNN, x0: torch.Tensor) -> torch.Tensor:
    grid = torch.tensor([0.0, 50.0], dtype=x0.dtype)
    return odeint(net, x0, grid, method="dopri5", rtol=1e-5, atol=1e-7)[-1]


def settle_table(net: RDCNN, batches: list[int], seed: int) -> None:
    print("Settle: fast (SSP-RK3 + certificate) vs torchdiffeq dopri5 (rtol 1e-5, atol 1e-7, "
          "t = 50)")
    print("| batch | fast ms/pattern | (torch loop) | (numba loop) | dopri5 ms/pattern | "
          "speed-up | pattern agreement | settled |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    gen = torch.Generator().manual_seed(seed)
    for b in batches:
        x0 = afferent_map(sensor_like(b, gen))
        with torch.no_grad():
            reps_fast = 3 if b >= 1024 else 15 if b > 1 else 41
            pool = afferent_map(sensor_like(reps_fast, gen)) if b == 1 else None
            timed = {}
            for kernel in ("auto", "torch", "numba"):
                solver = FastSettle(kernel=kernel)
                settle(net, x0, solver=solver)  # compile / warm up, at the batch timed
                if b == 1:  # a different input each repetition, as in the robot loop
                    it = iter(range(10**9))
                    timed[kernel] = median_s(lambda: settle(net,
                        pool[next(it) % reps_fast:][:1], solver=solver), reps_fast)
                else:
                    timed[kernel] = median_s(lambda: settle(net, x0, solver=solver), reps_fast)
            fast = timed["auto"]
            res = settle(net, x0)
            reps_ref = 1 if b >= 1024 else 3
            ref_state = None

            def run_ref():
                nonlocal ref_state
                ref_state = dopri5(net, x0)

            ref = median_s(run_ref, reps_ref)
        agree = (res.pattern.sign() == ref_state[:, 0].clamp(-1, 1).sign()).all(-1).all(-1)
        print(f"| {b} | {fast / b * 1e3:.3f} | {timed['torch'] / b * 1e3:.3f} | "
              f"{timed['numba'] / b * 1e3:.3f} | {ref / b * 1e3:.2f} | {ref / fast:.0f}x | "
              f"{agree.float().mean():.2%} | {res.converged.float().mean():.2%} |", flush=True)


def grad_table(batch: int, seed: int, with_odeint_adjoint: bool) -> None:
    x0 = afferent_map(sensor_like(batch, torch.Generator().manual_seed(seed + 1)))
    weights = torch.linspace(-1.0, 1.0, 50).view(1, 2, 5, 5)
    base = RDCNN()
    with torch.no_grad():
        fwd = median_s(lambda: settle(base, x0), 7)
    print(f"\nGradients of a loss on the settled state, batch {batch} "
          f"(forward settle without autograd: {fwd * 1e3:.1f} ms)")
    print("| mode | forward+backward / forward | backward / forward | max diff of dL/dA from "
          "implicit, relative to max dL/dA |")
    print("|---|---:|---:|---:|")
    ref_grad = None
    for mode in ("implicit", "unrolled", "adjoint"):
        net = RDCNN()
        parts: dict[str, float] = {}

        def run():
            net.zero_grad()
            t0 = time.perf_counter()
            loss = (settle(net, x0, grad=mode).state * weights).sum()
            t1 = time.perf_counter()
            loss.backward()
            parts["fwd"], parts["bwd"] = t1 - t0, time.perf_counter() - t1

        reps = 5 if mode != "adjoint" else 3
        samples = []
        for _ in range(reps):
            run()
            samples.append((parts["fwd"] + parts["bwd"], parts["bwd"]))
        total, bwd = sorted(samples)[reps // 2]
        grad = net.A.grad.clone()
        ref_grad = grad if ref_grad is None else ref_grad
        rel = (grad - ref_grad).abs().max() / ref_grad.abs().max()
        print(f"| {mode} | {total / fwd:.2f} | {bwd / fwd:.2f} | {rel:.1e} |", flush=True)
    if with_odeint_adjoint:
        net = RDCNN()
        res = settle(net, x0[:4])
        t_end = float(res.time.max()) + 10.0
        t0 = time.perf_counter()
        x_t = odeint_adjoint(net, x0[:4], torch.tensor([0.0, t_end]), method="dopri5",
                             rtol=1e-7, atol=1e-9)[-1]
        (x_t * weights).sum().backward()
        spent = time.perf_counter() - t0
        exact = RDCNN()
        (settle(exact, x0[:4]).state * weights).sum().backward()
        rel = (net.A.grad - exact.A.grad).abs().max() / exact.A.grad.abs().max()
        print(f"| torchdiffeq.odeint_adjoint through t = 0..{t_end:.0f} (batch 4) | "
              f"{spent / fwd:.0f} | | {rel:.1e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 4096])
    ap.add_argument("--grad-batch", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--odeint-adjoint", action="store_true",
                    help="also time torchdiffeq.odeint_adjoint through the whole trajectory")
    args = ap.parse_args()
    torch.set_num_threads(1)
    net = RDCNN()
    print(f"templates: RDCNN() defaults, stability bound {stability_bound(net):.4f}, "
          f"torch {torch.__version__}, 1 thread\n")
    settle_table(net, args.batches, args.seed)
    grad_table(args.grad_batch, args.seed, args.odeint_adjoint)


if __name__ == "__main__":
    main()
