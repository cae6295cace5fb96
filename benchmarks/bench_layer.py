"""Layer benchmark: ``TuringLayer`` against a torchdeq DEQ of the same field and against
``torchdiffeq.odeint`` + autograd, forward and forward + backward, per batch.

    .venv/bin/python benchmarks/bench_layer.py [--batches 1 64 1024] [--deq-iters 40 400]
        [--odeint-max-batch 64]

All three solve the same problem: the settled state of the driven RD-CNN field
``f(x) = -x + A * y + B * u + z`` from the initial state ``u`` (sensor-like inputs through the
afferent map, ``neffer.sensing``), with gradients of a loss on it (the sum of the settled state)
with respect to the templates ``A``, ``B``, ``z`` and the input ``u``:

- ``TuringLayer(input="control", feature="state")``: the project's settle (SSP-RK3 with the
  settle certificate) and the implicit gradient of the equilibrium;
- torchdeq (``get_deq``: its default solver, ``fixed_point_iter``, forward and backward, and its
  implicit-function-theorem gradient) on the fixed point ``x = x + h f(x)`` (the equilibria of
  the field are its fixed points; ``h`` = 0.9 of the RK3 stability bound halved, the Euler
  stability bound), from the same initial state, with its default 40 iterations and with more
  (``--deq-iters``);
- ``torchdiffeq.odeint`` (dopri5, rtol 1e-5, atol 1e-7, to t = 50) and autograd through the
  solver's steps (batches up to ``--odeint-max-batch``: beyond, a call takes minutes).

Times are medians of repeated runs on one thread (``torch.set_num_threads(1)``); the table gives
ms per batch and the ratio to ``TuringLayer`` in the same run, and the agreement of the settled
patterns: the fraction of samples whose first-layer output signs equal ``TuringLayer``'s.
"""

from __future__ import annotations

import argparse

import torch
from bench_settle import median_s
from torchdiffeq import odeint

from neffer import TuringLayer, afferent_map, sensor_like
from neffer.perception import stability_bound


def signs(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x[:, 0].clamp(-1, 1).round(decimals=6)).reshape(x.shape[0], -1)


class Field(torch.nn.Module):
    """The layer's driven field as a module of ``x`` (B, 2, N, N) for torchdiffeq and torchdeq,
    sharing the layer's parameters."""

    def __init__(self, layer: TuringLayer, u: torch.Tensor) -> None:
        super().__init__()
        self.layer, self.u = layer, u

    def forward(self, t, x: torch.Tensor) -> torch.Tensor:
        return self.layer.cnn(t, x) + self.layer.drive(self.u)


def cases(layer: TuringLayer, deq_iters: list[int]) -> dict:
    """Name -> function of ``u`` (B, 2, N, N) giving the settled state (B, 2, N, N)."""
    from torchdeq import get_deq

    h = 0.9 * stability_bound(layer.cnn) / 2

    def turing(u):
        return layer(u).reshape(u.shape)

    def dopri5(u):
        f = Field(layer, u)
        grid = torch.tensor([0.0, 50.0], dtype=u.dtype)
        return odeint(f, u, grid, method="dopri5", rtol=1e-5, atol=1e-7)[-1]

    out = {"TuringLayer (implicit)": turing}
    for iters in deq_iters:
        deq = get_deq(f_max_iter=iters, b_max_iter=iters)

        def run(u, deq=deq):
            f = Field(layer, u)
            z, _ = deq(lambda x: x + h * f(0.0, x), u)
            return z[-1]

        label = "torchdeq fixed_point_iter" + (" (default 40 it.)" if iters == 40 else
                                              f" ({iters} it.)")
        out[label] = run
    out["torchdiffeq dopri5 + autograd"] = dopri5
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--deq-iters", type=int, nargs="+", default=[40, 400],
                    help="torchdeq's forward and backward iterations (40: its default)")
    ap.add_argument("--odeint-max-batch", type=int, default=64,
                    help="largest batch timed with torchdiffeq (seconds per call beyond)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    layer = TuringLayer(input="control", feature="state", on_unsettled="ignore")
    fns = cases(layer, args.deq_iters)
    gen = torch.Generator().manual_seed(args.seed)
    print("Layer: the settled state of the driven RD-CNN field, forward and forward + backward "
          "(loss: sum of the state; gradients to A, B, z and u), one thread")
    print("| batch | solver | forward ms | vs TuringLayer | forward + backward ms | "
          "vs TuringLayer | pattern agreement |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for b in args.batches:
        u = afferent_map(sensor_like(b, gen))
        reps = 3 if b >= 1024 else 7 if b >= 64 else 21
        ref = None
        base: dict[str, float] = {}
        for name, fn in fns.items():
            if name.startswith("torchdiffeq") and b > args.odeint_max_batch:
                continue
            with torch.no_grad():
                x = fn(u)  # warm up (compile, caches) and the pattern
                fwd = median_s(lambda fn=fn: fn(u), reps)
            uu = u.clone().requires_grad_()

            def both(fn=fn, uu=uu):
                layer.zero_grad()
                uu.grad = None
                fn(uu).sum().backward()

            both()
            fb = median_s(both, reps)
            s = signs(x)
            if ref is None:
                ref, base = s, {"f": fwd, "fb": fb}
            agree = float((s == ref).all(1).double().mean())
            print(f"| {b} | {name} | {fwd * 1e3:.3g} | {fwd / base['f']:.2f}x | "
                  f"{fb * 1e3:.3g} | {fb / base['fb']:.2f}x | {agree:.3f} |", flush=True)


if __name__ == "__main__":
    main()
