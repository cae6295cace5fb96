"""Where the Turing region's box comes from: one command, one table.

    .venv/bin/python benchmarks/turing_region.py [--n 128]

Every template that meets the Turing conditions 1-4 is a point of the region
(``neffer.perception.turing.region_scalars``), but not every one settles. For each box about the
hand-set templates (the lowest and highest factor of each coordinate of
``REGION_COORDINATES``; the activator's gain ``a11 = mu + eps`` with its own lower factor), the
templates on a grid of 3 values per coordinate (its low end, the geometric middle, its high
end: 243 templates) each settle ``n`` sensor-like inputs (``neffer.sensing.sensor_like``) to
``t_max = 60``; the table counts the templates that leave any input unsettled, how many of
those have ``a11`` at the box's low end with D1 raised above the hand-set value, and the worst
mean settle time. The default box (``REGION_FACTORS``) is the first row.
"""

from __future__ import annotations

import argparse
import itertools
import math

import torch

from neffer.perception import DEFAULT_TURING, RDCNN
from neffer.perception.settle import settle
from neffer.perception.turing import (
    REGION_FACTORS,
    _coordinates,
    _scalars,
    turing_analysis,
)
from neffer.sensing import afferent_map, sensor_like

BOXES = {  # name -> (factor of every coordinate, lower factor of a11)
    "1/1.5 to 1.5, a11 0.95 to 1.5 (default)": (1.5, 0.95),
    "1/1.5 to 1.5, a11 1 to 1.5": (1.5, 1.0),
    "1/1.5 to 1.5, a11 1/1.5 to 1.5": (1.5, 1 / 1.5),
    "1/1.3 to 1.3, a11 1/1.3 to 1.3": (1.3, 1 / 1.3),
    "1/2 to 2, a11 1 to 2": (2.0, 1.0),
}


def grid(factor: float, a11_low: float) -> list[list[float]]:
    """The scalars of the 3^5 templates of the box about the hand-set templates."""
    hand = DEFAULT_TURING.tensor()
    q0 = _coordinates(hand)
    levels = [[1 / factor, 1.0, factor]] * 5
    levels[1] = [a11_low, math.sqrt(a11_low * factor), factor]
    out = []
    for idx in itertools.product(range(3), repeat=5):
        q = q0 * torch.tensor([levels[k][i] for k, i in enumerate(idx)], dtype=torch.float64)
        out.append((idx, _scalars(q).tolist()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=128, help="sensor-like inputs per template")
    args = ap.parse_args()
    torch.set_num_threads(1)
    x0 = afferent_map(sensor_like(args.n, torch.Generator().manual_seed(0))).double()
    assert BOXES[next(iter(BOXES))] == (REGION_FACTORS[0][1], REGION_FACTORS[1][0])
    print(f"{'box about the hand-set templates':44} {'templates':>9} {'unsettled':>9} "
          f"{'a11 low, D1 up':>14} {'Turing 1-5':>10} {'worst mean settle':>17}")
    for name, (factor, a11_low) in BOXES.items():
        points = grid(factor, a11_low)
        bad = low_d1 = turing = 0
        worst = 0.0
        for idx, scalars in points:
            res = settle(RDCNN.from_turing(*scalars).double(), x0, on_unsettled="ignore")
            turing += turing_analysis(*scalars).ok
            worst = max(worst, float(res.time.mean()))
            if not bool(res.converged.all()):
                bad += 1
                low_d1 += idx[1] == 0 and idx[3] == 2
        print(f"{name:44} {len(points):>9} {bad:>9} {low_d1:>14} {turing:>10} {worst:>17.1f}")


if __name__ == "__main__":
    main()
