"""The sensing block (paper §2.1-2.2): sensor scaling, eq. (1), and the afferent map.

The high-level sensors give the conditioned stimuli (CSs): the obstacle distances (pixels;
the paper's seven, or the sensors of a world's ``sensors``), one target distance (pixels) and
one target orientation (degrees), always last. Eq. (1) scales each reading
``out`` to ``y = exp(-gamma * out)`` in [0, 1]; a sensor that sees nothing ("none", stored as
``inf``) scales to 0. The afferent map then writes the scaled CS vector into the initial state
of the RD-CNN's first layer (Fig. 2b); every other cell, and the whole second layer, starts at 0.

Everything here is batched over leading dimensions and has no state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch

OBSTACLE_SENSORS: tuple[str, ...] = ("F", "FL", "FR", "L", "R", "BL", "BR")
"""Obstacle distance / contact sensor places on the robot (Fig. 2a), in the order used
everywhere: readings, CS vectors, RF weights."""

TARGET_SENSORS: tuple[str, ...] = ("T", "O")
"""Target distance (T) and target orientation (O) sensors."""

TARGET_WEIGHTS: tuple[str, ...] = ("target_distance", "target_orientation")
"""The names of T's and O's RF weights (``h``, ``p`` of eq. (2)) in the records; an obstacle
sensor's weight goes by the sensor's name."""

CS_NAMES: tuple[str, ...] = OBSTACLE_SENSORS + TARGET_SENSORS
"""The paper's nine conditioned stimuli: the order of the CS vector and of the RF weights of
eq. (2). A robot with other obstacle sensors has its own (``WorldConfig.cs_names``): its
obstacle sensors, then T and O."""

# Fig. 2b on the 5x5 first layer, row 0 at the robot's front, column 0 on its left: obstacle
# sensors sit where they are on the body, so the grid's mirror symmetry is the robot's. The
# target distance and orientation each set two cells "for sake of symmetry" (§2.2).
AFFERENT_CELLS: dict[str, tuple[tuple[int, int], ...]] = {
    "F": ((0, 2),),
    "FL": ((0, 0),),
    "FR": ((0, 4),),
    "L": ((2, 0),),
    "R": ((2, 4),),
    "BL": ((4, 0),),
    "BR": ((4, 4),),
    "T": ((1, 1), (1, 3)),
    "O": ((3, 1), (3, 3)),
}


def pruned_mask(names: Sequence[str], field: str = "sensing.pruned",
                cs_names: Sequence[str] = CS_NAMES) -> torch.Tensor:
    """(C,) bool, True at the CSs ``names`` (from ``cs_names``, default the paper's nine) that
    the robot does without.

    A pruned CS is gone for the robot's high-level pathway (paper §4's "pruning of the
    low-weighted high level sensors"): its sensor reads "none", so its CS is 0, its CNN cells
    stay 0 and its RF weight stays 0 (``neffer.loop.Loop``). A name that is not a CS, or a
    name given twice, is refused, naming ``field`` and the known names."""
    cs_names = tuple(cs_names)
    if isinstance(names, str):
        raise ValueError(f"{field} must be a list of CS names from {list(cs_names)}, "
                         f"got the string {names!r}")
    names = list(names)
    unknown = [n for n in names if n not in cs_names]
    if unknown:
        raise ValueError(f"{field}: unknown CS names {unknown}; known: {list(cs_names)}")
    if len(set(names)) != len(names):
        raise ValueError(f"{field}: each CS may be named once, got {names}")
    mask = torch.zeros(len(cs_names), dtype=torch.bool)
    mask[[cs_names.index(n) for n in names]] = True
    return mask


EDGE_EXPONENT = 3.0
"""Eq. (1) puts ``y = exp(-EDGE_EXPONENT)`` (0.05) at the edge of a sensor's range."""
ORIENTATION_RANGE = 90.0
"""Degrees off the target direction at which the orientation CS reaches the edge value."""


@dataclass(frozen=True)
class Scaling:
    """Slopes ``gamma`` of eq. (1), one per sensor kind.

    Defaults put ``y = exp(-3) = 0.05`` at the edge of the default sensor ranges (obstacle 80 px,
    target 200 px) and at 90 degrees off the target direction.
    """

    obstacle: float = EDGE_EXPONENT / 80.0
    target: float = EDGE_EXPONENT / 200.0
    orientation: float = EDGE_EXPONENT / ORIENTATION_RANGE

    def __post_init__(self) -> None:
        for name in ("obstacle", "target", "orientation"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Scaling.{name} (gamma of eq. (1)) must be a finite number > 0, "
                                 f"got {value!r}")
        # -gammas per (dtype, width), built once: eq. (1) scales every iteration
        object.__setattr__(self, "_neg_by_key", {})

    @classmethod
    def for_ranges(cls, obstacle_range: float, target_range: float) -> Scaling:
        """The gammas that put ``y = exp(-EDGE_EXPONENT) = 0.05`` at the edge of each sensor's
        range (and at ``ORIENTATION_RANGE`` degrees off the target direction)."""
        return cls(EDGE_EXPONENT / obstacle_range, EDGE_EXPONENT / target_range,
                   EDGE_EXPONENT / ORIENTATION_RANGE)

    def gammas(self, dtype: torch.dtype | None = None,
               n_obstacle: int = len(OBSTACLE_SENSORS)) -> torch.Tensor:
        """(n_obstacle + 2,) the gammas of the CS vector's entries: ``n_obstacle`` obstacle
        distances (default the paper's seven), the target distance, the target orientation."""
        return torch.tensor([self.obstacle] * n_obstacle + [self.target, self.orientation],
                            dtype=torch.float64).to(dtype or torch.get_default_dtype())

    def _neg_gammas(self, dtype: torch.dtype, width: int) -> torch.Tensor:
        """``-gammas(dtype, width - 2)``, cached (eq. (1) multiplies by it every iteration)."""
        neg = self._neg_by_key.get((dtype, width))
        if neg is None:
            neg = self._neg_by_key[(dtype, width)] = -self.gammas(dtype, width - 2)
        return neg


def scale(out: torch.Tensor, gamma: float) -> torch.Tensor:
    """Eq. (1): ``y = exp(-gamma * out)``; ``out = inf`` ("none") gives exactly 0.

    ``out`` is a distance in pixels (>= 0) or an orientation in degrees; orientation enters
    as its magnitude, so facing the target gives 1 and looking away gives ~0.
    """
    out = torch.as_tensor(out, dtype=torch.get_default_dtype())
    if torch.isnan(out).any():
        raise ValueError("sensor reading is NaN; 'none' must be given as inf")
    return torch.exp(-gamma * out.abs())


def cs_vector(distance: torch.Tensor, target_distance: torch.Tensor,
              target_orientation: torch.Tensor, scaling: Scaling | None = None) -> torch.Tensor:
    """The scaled CS vector of eq. (1): the obstacle distances, then T and O.

    Shapes: ``distance`` (..., S) (S obstacle sensors, the paper's seven in the order of
    ``OBSTACLE_SENSORS``), ``target_distance`` (...), ``target_orientation`` (...); returns
    (..., S + 2) in [0, 1].
    """
    scaling = scaling or _DEFAULT_SCALING
    distance = torch.as_tensor(distance, dtype=torch.get_default_dtype())
    if distance.dim() == 0 or distance.shape[-1] < 1:
        raise ValueError(f"distance must have shape (..., S) with S >= 1 obstacle sensors "
                         f"(the paper's {len(OBSTACLE_SENSORS)}), got {tuple(distance.shape)}")
    out = torch.cat([distance, torch.as_tensor(target_distance).to(distance).unsqueeze(-1),
                     torch.as_tensor(target_orientation).to(distance).unsqueeze(-1)], dim=-1)
    return scale_readings(out, scaling)


def scale_readings(out: torch.Tensor, scaling: Scaling | None = None) -> torch.Tensor:
    """Eq. (1) on all raw readings at once: ``out`` (..., S + 2) floating, the S obstacle
    distances then T and O (pixels, pixels, degrees; ``inf`` for none; the paper's order is
    ``CS_NAMES``) -> the CS vector (..., S + 2) in [0, 1] (what :func:`cs_vector` gives for
    the same readings)."""
    if out.dim() == 0 or out.shape[-1] < 3 or not out.is_floating_point():
        raise ValueError(f"out must be a floating tensor of shape (..., S + 2), S >= 1 obstacle "
                         f"distances then T and O (the paper's order {CS_NAMES}), got "
                         f"{out.dtype} {tuple(out.shape)}")
    scaling = scaling or _DEFAULT_SCALING
    y = out.abs().mul_(scaling._neg_gammas(out.dtype, out.shape[-1])).exp_()
    # y is in [0, 1] but where out is NaN: its sum is NaN exactly when a reading is
    if math.isnan((y.detach() if y.requires_grad else y).sum()):
        raise ValueError("sensor reading is NaN; 'none' must be given as inf")
    return y


_DEFAULT_SCALING = Scaling()


AFFERENT_MODES: tuple[str, ...] = ("symmetric", "sided")
"""How the afferent map writes the target's CSs: ``"symmetric"`` (§2.2: each of T and O on
both of its cells, "for sake of symmetry") or ``"sided"`` (each on the cell of the side the
target is on, both when it is straight ahead; see :func:`afferent_map`)."""


def afferent_map(cs: torch.Tensor, size: int = 5, dtype: torch.dtype | None = None,
                 side: torch.Tensor | None = None,
                 cells: Mapping[str, Sequence[tuple[int, int]]] | None = None) -> torch.Tensor:
    """The afferent layer of Fig. 2b: CS vector -> initial state of the RD-CNN.

    ``cs`` (..., C): the CS vector, in the order of ``CS_NAMES`` (C = 9) or of ``cells``;
    returns ``x0`` (..., 2, size, size) in ``dtype`` (default: cs's) with the CS values on
    their first-layer cells and zeros elsewhere. For ``size > 5`` the 5x5 places are
    stretched over the grid (corners stay corners).

    ``side`` (...) (default None, the paper's symmetric map): the sign of the target's
    orientation, e.g. ``reading.target_orientation`` (degrees, positive to the robot's left).
    Where it is > 0 the target distance and orientation CSs are written only on their left
    cells (column 1 of Fig. 2b), where it is < 0 only on their right cells (column 3), where
    it is 0 on both. The symmetric map cannot tell a target on the left from one on the right
    (the orientation CS is ``exp(-gamma |angle|)``); the sided one can.

    ``cells`` (default None: :data:`AFFERENT_CELLS`, Fig. 2b): each CS name's cells (row,
    column) on the 5x5 grid, for a robot whose sensors sit elsewhere or has more of them
    (``WorldConfig.afferent_cells``, which checks them): the obstacle CSs in the mapping's
    order, then ``T`` and ``O`` (two cells each, left then right) are the CS vector's order.
    """
    if not isinstance(cs, torch.Tensor):
        cs = torch.as_tensor(cs)
    names = CS_NAMES if cells is None else _cs_order(cells)
    layout = None if cells is None else _cells_key(cells, names)
    if cs.shape[-1:] != (len(names),):
        raise ValueError(f"cs must have shape (..., {len(names)}) in the order {names}, "
                         f"got {tuple(cs.shape)}")
    if not isinstance(size, int) or size < 5:
        raise ValueError(f"size must be an int >= 5 to hold the afferent cells, got {size!r}")
    dtype = cs.dtype if dtype is None else dtype
    cs = cs.to(dtype)
    if side is None:
        # one gather from the CS vector padded with a 0: every cell names its CS or the 0
        x0 = torch.constant_pad_nd(cs, (0, 1)).index_select(
            -1, _afferent_index(size, cs.device, layout=layout))
        return x0.view(cs.shape[:-1] + (2, size, size))
    if not isinstance(side, torch.Tensor):
        side = torch.as_tensor(side)
    if side.shape != cs.shape[:-1]:
        raise ValueError(f"side must have the batch shape {tuple(cs.shape[:-1])} of cs, got "
                         f"{tuple(side.shape)}")
    # the CS vector, a 0, then T and O on the left, T and O on the right
    left = (side >= 0).to(dtype).unsqueeze(-1)
    right = (side <= 0).to(dtype).unsqueeze(-1)
    target = cs[..., -len(TARGET_SENSORS):]
    ext = torch.cat([torch.constant_pad_nd(cs, (0, 1)), target * left, target * right], dim=-1)
    x0 = ext.index_select(-1, _afferent_index(size, cs.device, sided=True, layout=layout))
    return x0.view(cs.shape[:-1] + (2, size, size))




def _cs_order(cells: Mapping[str, Sequence[tuple[int, int]]]) -> tuple[str, ...]:
    """The CS vector's order for ``cells``: its obstacle CSs in the mapping's order, T, O."""
    missing = [n for n in TARGET_SENSORS if n not in cells]
    if missing:
        raise ValueError(f"cells must give the cells of the target's CSs {list(TARGET_SENSORS)}"
                         f" too; missing {missing}")
    return tuple(n for n in cells if n not in TARGET_SENSORS) + TARGET_SENSORS


def _cells_key(cells: Mapping[str, Sequence[tuple[int, int]]], names: tuple[str, ...]) -> tuple:
    """``cells`` as a hashable key, the CSs in the order ``names`` (:func:`_cs_order`)."""
    for name in TARGET_SENSORS:
        if len(cells[name]) != 2:
            raise ValueError(f"cells[{name!r}] must be two cells (left, right), got "
                             f"{cells[name]!r}")
    return tuple(tuple((int(r), int(c)) for r, c in cells[n]) for n in names)


def _afferent_cells(size: int, sided: bool = False, layout: tuple | None = None) -> list[int]:
    """For a ``size`` grid: (2 * size * size,) for each cell of the state its CS index, or
    C (the number of CSs; no CS: the cell starts at 0). ``sided``: the target cells index the
    sided entries of :func:`afferent_map`'s extended vector instead (T left, O left, T right,
    O right after the 0). ``layout``: :func:`_cells_key` of the cells (None: Fig. 2b's)."""
    if layout is None:
        layout = tuple(AFFERENT_CELLS[n] for n in CS_NAMES)
    n_cs = len(layout)
    cells = [n_cs] * (2 * size * size)
    n_obs = n_cs - len(TARGET_SENSORS)
    for i, where in enumerate(layout):
        for k, flat in enumerate(_flat_cells(where, size)):
            index = i
            if sided and i >= n_obs:  # cell k = 0 is the left one, k = 1 the right one
                index = n_cs + 1 + 2 * k + (i - n_obs)
            cells[flat] = index
    return cells


def _flat_cells(where: Sequence[tuple[int, int]], size: int) -> list[int]:
    """The first-layer cells (row, column) of Fig. 2b's 5x5 places on a ``size`` grid, as flat
    indices ``row * size + column``: stretched for ``size > 5`` (corners stay corners)."""
    stretch = (size - 1) / 4
    return [round(r * stretch) * size + round(c * stretch) for r, c in where]


def afferent_positions(size: int = 5,
                       cells: Mapping[str, Sequence[tuple[int, int]]] | None = None
                       ) -> dict[str, list[int]]:
    """Where :func:`afferent_map` writes each CS on the first layer of a ``size`` grid: CS name
    (in the CS vector's order) -> its cells as flat indices ``row * size + column``, in the
    order of ``cells`` (T and O: left, then right). ``cells``: as :func:`afferent_map`'s
    (None: :data:`AFFERENT_CELLS`)."""
    names = CS_NAMES if cells is None else _cs_order(cells)
    where = AFFERENT_CELLS if cells is None else cells
    return {n: _flat_cells(where[n], size) for n in names}


def _afferent_index(size: int, device: torch.device, sided: bool = False,
                    layout: tuple | None = None) -> torch.Tensor:
    """:func:`_afferent_cells` as a tensor on ``device``, for the gather of
    :func:`afferent_map`. Built at each call: a cache of it bought under 5% of a loop
    iteration (``benchmarks/bench_paths.py``, docs/performance.md)."""
    with torch.inference_mode(False):  # a normal tensor: autograd saves it for backward
        return torch.tensor(_afferent_cells(size, sided, layout), device=device)


def sensor_like(n: int, generator: torch.Generator | None = None, p_none: float = 0.5,
                scaling: Scaling | None = None, obstacle_range: float = 80.0,
                target_range: float = 200.0, n_obstacle: int = len(OBSTACLE_SENSORS)
                ) -> torch.Tensor:
    """Random CS vectors (n, n_obstacle + 2) shaped like what the robot senses, for studies
    and tests (default the paper's nine CSs).

    Each obstacle sensor and the target pair independently see nothing with probability
    ``p_none`` (scaled 0); otherwise the distance is uniform in its range and the orientation
    uniform in [-180, 180) degrees, then scaled by eq. (1).
    """
    if not 0.0 <= p_none <= 1.0:
        raise ValueError(f"p_none must be in [0, 1], got {p_none}")
    scaling = scaling or Scaling()
    u = torch.rand(n, n_obstacle, generator=generator) * obstacle_range
    dist = torch.where(torch.rand(n, n_obstacle, generator=generator) < p_none, math.inf, u)
    seen = torch.rand(n, generator=generator) >= p_none
    td = torch.where(seen, torch.rand(n, generator=generator) * target_range, math.inf)
    to = torch.where(seen, torch.rand(n, generator=generator) * 360.0 - 180.0, math.inf)
    return cs_vector(dist, td, to, scaling)
