"""A Turing-pattern layer inside a network: learn the hand-designed controller's turn from the
nine CSs with ``Linear -> TuringLayer(input="control") -> Linear``, against an MLP with the same
number of parameters (``docs/layer.md``).

    .venv/bin/python experiments/layer_example.py [--seeds 3] [--epochs 15] [--doc docs/layer.md]

1. **Data** (this project's own): robots on a random walk (turns uniform in +-30 degrees, the
   explore step forward) in the world of the experiment; at every step, the CS vector of eq. (1)
   (the input, 9 numbers in [0, 1]) and the turn the hand-designed controller
   (``neffer.DesignedController``, no wander) would make from the same reading, divided by its
   largest turn (the target, in [-1, 1]). Training data from the training arena, test data from
   the two held-out arenas, which no model sees while it learns.
2. **Models**: ``Linear(9, 25) -> Unflatten -> TuringLayer(input="control", feature="tanh") ->
   Linear(50, 1)``: the 25 numbers set the RD-CNN's first layer and drive it through the control
   template ``B``, the settled state (tanh) is read out; the layer's templates either free
   (``templates="free"``: all 36 entries of ``A`` and the 2 biases trained) or through the map
   of the Turing region (``templates="region"``: 5 numbers, every value a Turing template);
   and ``Linear(9, h) -> Tanh -> Linear(h, 1)`` with ``h`` chosen so that it has the free
   Turing network's number of parameters.
3. **Training**: Adam, mean squared error, minibatches, the same data order per seed for all;
   the samples of each training batch that did not settle by ``t_max`` are counted
   (``TuringLayer.unsettled``).
4. **Report**: test error per arena, mean ± sd over seeds, unsettled training samples;
   learning curves.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from neffer import DesignedController, TuringLayer, WorldBatch, load_arena

ARENAS = ("training", "heldout_easy", "heldout_hard")


# ---------------------------------------------------------------------------- arguments
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--seeds", type=int, default=3, help="seeds, run as 0..N-1")
    p.add_argument("--robots", type=int, default=32, help="robots per arena")
    p.add_argument("--steps", type=int, default=200, help="random-walk steps per robot")
    p.add_argument("--epochs", type=int, default=15)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--lr", type=float, default=1e-2)
    p.add_argument("--doc", type=Path, default=None, help="write the table and figure here")
    args = p.parse_args(argv)
    for name in ("seeds", "robots", "steps", "epochs", "batch_size"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    return args


# ---------------------------------------------------------------------------- data
def collect(arena: str, robots: int, steps: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(CS (n, 9) float32, designed turn / max turn (n, 1) float32) along random walks."""
    world = WorldBatch(load_arena(arena), batch_size=robots)
    controller = DesignedController()
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for _ in range(steps):
        reading = world.sense()
        xs.append(reading.cs.to(torch.float32))
        ys.append((controller(reading)[:, :1] / controller.max_turn).to(torch.float32))
        turn = rng.uniform(-30.0, 30.0, robots)
        world.step(np.stack([turn, np.full(robots, 8.0)], axis=1))
    return torch.cat(xs), torch.cat(ys)


# ---------------------------------------------------------------------------- models
def turing_net(templates: str = "free") -> nn.Module:
    return nn.Sequential(nn.Linear(9, 25), nn.Unflatten(1, (5, 5)),
                         TuringLayer(input="control", feature="tanh", templates=templates,
                                     on_unsettled="ignore"),
                         nn.Linear(50, 1))


MODELS = {"TuringLayer (free templates)": "free", "TuringLayer (Turing region)": "region"}
"""The Turing networks, by the ``templates`` of their layer."""


def n_params(model: nn.Module) -> int:
    """The trained parameters (a region layer's bias is held at 0)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def mlp(budget: int) -> nn.Module:
    """``Linear(9, h) -> Tanh -> Linear(h, 1)`` with the h whose size is nearest ``budget``."""
    h = max(1, round((budget - 1) / 11))  # 9h + h + h + 1 parameters
    return nn.Sequential(nn.Linear(9, h), nn.Tanh(), nn.Linear(h, 1))


def train(model: nn.Module, data: dict, args: argparse.Namespace, seed: int) -> dict:
    """Adam on the training arena's data; test error per arena after every epoch."""
    x, y = data["training"]
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    curve, tests = [], []
    layers = [m for m in model.modules() if isinstance(m, TuringLayer)]
    unsettled, seen = 0, 0
    start = time.perf_counter()
    for _ in range(args.epochs):
        order = torch.randperm(len(x), generator=gen)
        for k in range(0, len(x), args.batch_size):
            idx = order[k:k + args.batch_size]
            opt.zero_grad()
            loss = nn.functional.mse_loss(model(x[idx]), y[idx])
            loss.backward()
            opt.step()
            curve.append(loss.item())
            unsettled += sum(layer.unsettled for layer in layers)
            seen += len(idx) * len(layers)
        with torch.no_grad():
            tests.append({a: float(nn.functional.mse_loss(model(xa), ya))
                          for a, (xa, ya) in data.items()})
    return {"curve": curve, "tests": tests, "wall_s": time.perf_counter() - start,
            "unsettled": unsettled, "seen": seen}


# ---------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(1)

    # 1. data: training arena to learn on, held-out arenas to test on
    data = {a: collect(a, args.robots, args.steps, seed=k) for k, a in enumerate(ARENAS)}
    print({a: len(x) for a, (x, _) in data.items()}, "samples")

    # 2.-3. both models, every seed
    results: dict[str, list[dict]] = {**{name: [] for name in MODELS}, "MLP": []}
    for seed in range(args.seeds):
        models = {}
        for name, templates in MODELS.items():
            torch.manual_seed(seed)  # the same Linear layers around either layer
            models[name] = turing_net(templates)
        torch.manual_seed(seed)
        models["MLP"] = mlp(n_params(models["TuringLayer (free templates)"]))
        for name, model in models.items():
            r = train(model, data, args, seed)
            r["params"] = n_params(model)
            results[name].append(r)
            print(f"seed {seed} {name} ({r['params']} parameters): "
                  + ", ".join(f"{a} {v:.4f}" for a, v in r["tests"][-1].items())
                  + f" ({r['wall_s']:.0f} s)", flush=True)

    # 4. report
    lines = table(results, data)
    print("\n".join(lines))
    if args.doc is not None:
        write_doc(args, results, data, lines)
    return results


def table(results: dict, data: dict) -> list[str]:
    base = {a: float(y.pow(2).mean()) for a, (_, y) in data.items()}  # predicting 0
    names = {"training": "training arena (learned on): MSE", "heldout_easy":
             "held-out easy: test MSE", "heldout_hard": "held-out hard: test MSE"}
    lines = ["| model | parameters | " + " | ".join(names[a] for a in ARENAS)
             + " | training samples unsettled | training time (s) |",
             "|---|---:|" + "---:|" * (len(ARENAS) + 2),
             "| predict 0 (explore straight on) | 0 | "
             + " | ".join(f"{base[a]:.4f}" for a in ARENAS) + " | | |"]
    for name, runs in results.items():
        cells = []
        for a in ARENAS:
            v = np.array([r["tests"][-1][a] for r in runs])
            cells.append(f"{v.mean():.4f} ± {v.std(ddof=1) if len(v) > 1 else 0:.4f}")
        wall = np.mean([r["wall_s"] for r in runs])
        seen = sum(r["seen"] for r in runs)
        bad = f"{sum(r['unsettled'] for r in runs)} of {seen}" if seen else ""
        lines.append(f"| {name} | {runs[0]['params']} | " + " | ".join(cells)
                     + f" | {bad} | {wall:.0f} |")
    return lines


def write_doc(args: argparse.Namespace, results: dict, data: dict, lines: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = args.doc.parent / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, runs in results.items():
        c = np.array([r["curve"] for r in runs])
        axes[0].plot(c.mean(0), label=name)
        t = np.array([[r["tests"][e]["heldout_easy"] for e in range(args.epochs)] for r in runs])
        axes[1].plot(np.arange(1, args.epochs + 1), t.mean(0), marker="o", label=name)
    axes[0].set(title="training loss (MSE, mean over seeds)", xlabel="step", yscale="log")
    axes[1].set(title="test MSE, held-out easy arena", xlabel="epoch", yscale="log")
    for ax in axes:
        ax.legend()
    fig.tight_layout()
    fig.savefig(fig_dir / "layer_curves.png", dpi=90)
    plt.close(fig)
    n = {a: len(x) for a, (x, _) in data.items()}
    cmd = (f"python experiments/layer_example.py --seeds {args.seeds} --epochs {args.epochs} "
           f"--doc {args.doc}")
    head = [f"Generated by `{cmd}`: {n['training']} training samples (training arena), "
            f"{n['heldout_easy']} and {n['heldout_hard']} test samples (held-out arenas), "
            f"{args.seeds} seeds, {args.epochs} epochs of minibatches of {args.batch_size}, "
            f"Adam at lr {args.lr}, one thread.", ""]
    from _stats import write_doc_keeping_discussion

    write_doc_keeping_discussion(args.doc, [
        "# The RD-CNN as a layer: an example", "",
        "`neffer.TuringLayer` (`neffer/perception/layer.py`) inside a network, learning the "
        "hand-designed controller's turn from the nine CSs (`experiments/layer_example.py`, "
        "whose docstring says how the data and the models are made).", "", *head,
        *lines, "", "![learning curves](figures/layer_curves.png)", ""])


if __name__ == "__main__":
    main()
