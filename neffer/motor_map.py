"""The motor map (MM) of paper §2.3: the action selection block, in the classic Ritter-Schulten
form (Ritter, Martinetz & Schulten 1992; design notes §4).

A lattice of ``N = rows * cols`` units; unit ``r`` has an input weight ``w_in_r`` (pattern
space, ``input_dim`` = the 25 first-layer outputs of the settled RD-CNN), an output weight
``w_out_r`` (action space, ``(turn_deg, forward_px)``), an exploration amplitude ``amp_r`` and a
running baseline ``b_r``. One iteration:

1. winner ``s = argmin_r ||v - w_in_r||`` (:meth:`MotorMap.winner`);
2. action ``u = w_out_s + amp_s * xi``, ``xi`` uniform in [-1, 1) per component, clipped to
   ``[action_low, action_high]`` (:meth:`MotorMap.act`; "a small random noise", §2.3);
3. after the action, the RF gives ``DRF`` (eq. (7)); if the gate passes (``DRF > 0``, the
   paper; or ``DRF > b_s``, the classic form) the winner and its lattice neighbours move toward
   ``(v, u)`` (:meth:`MotorMap.learn`)::

       w_in_r  += eps(t)     h_rs  (v - w_in_r),   h_rs  = exp(-|r - s|^2 / (2 sigma(t)^2))
       w_out_r += eps_out(t) h'_rs (u - w_out_r),  h'_rs = exp(-|r - s|^2 / (2 sigma_out(t)^2))

   (the paper writes ``Δw = w + ε h (v − w)``; the evident intent, ``w += ε h (v − w)``, is
   implemented), and the winner's amplitude shrinks, ``amp_s *= noise_decay``, to a floor.

Rates and widths anneal geometrically in the robot's own count ``t`` of applied updates,
``x(t) = x_i (x_f / x_i) ^ (min(t, t_max) / t_max)``.

Everything is batched over ``B`` robots (one map each); all state lives in registered buffers,
so ``state_dict()`` / ``load_state_dict()`` checkpoint and restore a map exactly. Randomness
comes only from caller-given uniform draws or generators, never the global RNG.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import torch
from torch import nn

from neffer import _motor_map_kernel as _kernel
from neffer._checks import FLOAT_DTYPES, check_float, check_int, check_pair, count, uniform_draws

_RATES: tuple[str, ...] = ("eps", "eps_out", "sigma", "sigma_out")
_TABLE_MAX_T = 1 << 16
"""Largest ``t_max`` whose whole rate schedule is tabulated (6 values per step)."""
GATES: tuple[str, ...] = ("positive", "baseline")
"""Values of ``MotorMap.gate``: learn when ``DRF > 0`` (paper) or ``DRF > b_s`` (classic)."""
_KERNELS: tuple[str, ...] = ("auto", "numba", "torch")
"""Values of ``MotorMap._kernel``: the compiled code for CPU float64 buffers, else torch
(``"auto"``); the compiled code (an error on other buffers); the torch code."""
_VIEWED: tuple[str, ...] = ("w_in", "w_out", "amp", "b", "t", "wins", "_low", "_high")
"""The buffers the compiled code reads and writes through numpy views (in this order)."""
_NO_NOISE = np.zeros((0, 2))
"""The noise the compiled ``act`` is given when it does not explore (it reads none)."""
_GAINS_MAX = 1 << 22
"""Most entries (float64) of the table of gains ``eps h`` of the compiled learning step
(``t_max + 1`` rows of 2 x the distinct lattice distances; 1.4M for the defaults); above, the
gains are computed for each step."""


@functools.cache
def _sum_lanes() -> int:
    """The float64 vector width of torch's CPU ``sum`` here, as the compiled winner search
    needs it to add the squared distances in torch's order: found by summing probes both ways.

    4 on the AVX512 CPU of the tests with torch 2.13 (its sum kernel runs the AVX2 build); 4
    if no width reproduces the probes (a near tie, distances equal but for the last bit, may
    then go to another unit than in the torch code)."""
    g = torch.Generator().manual_seed(0)
    probes = []
    for d in (3, 7, 50, 300, 2100):
        v = torch.rand(d, generator=g, dtype=torch.float64) * 2 - 1
        scale = 10.0 ** (16 * torch.rand(16, d, generator=g, dtype=torch.float64) - 8)
        w = (torch.rand(16, d, generator=g, dtype=torch.float64) * 2 - 1) * scale
        probes.append((v.numpy(), w.numpy(), (v - w).square_().sum(-1).numpy()))
    for lanes in (4, 8, 2, 16):
        if all(np.array_equal(_kernel.dist2(v, w, lanes), ref) for v, w, ref in probes):
            return lanes
    return 4


@functools.cache
def _compiled() -> tuple[int, Callable[..., None], Callable[..., None]]:
    """``(lanes, winners, act)``: the vector width of :func:`_sum_lanes` and the compiled
    winner search and action for it (``_motor_map_kernel.kernels``)."""
    lanes = _sum_lanes()
    return (lanes, *_kernel.kernels(lanes))


def _np(x: torch.Tensor) -> np.ndarray:
    """The numpy view of a CPU tensor (detached)."""
    return (x.detach() if x.requires_grad else x).numpy()


def _same_device(x: torch.Tensor, y: torch.Tensor) -> bool:
    """Whether two tensors are on the same device (the CPU test first: it costs less)."""
    return (x.is_cpu and y.is_cpu) or x.device == y.device


class _GainTable:
    """The gains of the compiled learning step for one lattice and schedule (``key``, of
    ``grid``, kept so that its id is not reused): the distinct ``-|r - s|^2`` ``d2`` (C,) (a
    tensor like ``grid``) and the class of each pair of units ``classes`` (N, N) int64; the
    table ``full`` (t_max + 1, 2, C) (None until first filled) and its first ``filled`` rows
    ``view``, unless the gains are computed per robot on each call (``per_robot``). See
    ``MotorMap._gains``."""

    __slots__ = ("classes", "d2", "filled", "full", "grid", "key", "per_robot", "view")

    def __init__(self, key: tuple[Any, ...], grid: torch.Tensor, neg_d2: torch.Tensor,
                 t_max: int) -> None:
        self.key, self.grid = key, grid
        self.d2, classes = torch.unique(neg_d2, return_inverse=True)
        self.classes = classes.numpy()
        self.per_robot = t_max > _TABLE_MAX_T or (t_max + 1) * 2 * self.d2.numel() > _GAINS_MAX
        self.full: np.ndarray | None = None
        self.filled = 0
        self.view = np.empty((0, 2, self.d2.numel()))


class MotorMap(nn.Module):
    """A batch of ``batch_size`` Ritter-Schulten motor maps (§2.3), one per robot.

    Args (keyword only):
        batch_size: number of robots ``B``, int >= 1.
        input_dim: length of the pattern vector ``v`` (25: the 5x5 first layer).
        rows, cols: lattice shape; ``N = rows * cols`` units, unit ``r = i * cols + j`` at
            lattice position ``(i, j)`` (unit spacing).
        action_low, action_high: limits of the action ``(turn_deg, forward_px)``; both
            components are learned, so the map can slow down or back off, not only steer.
        eps, eps_out: (initial, final) learning rates of ``w_in`` / ``w_out``, in (0, 1].
        sigma, sigma_out: (initial, final) neighbourhood widths of ``h`` / ``h'``, lattice
            units, > 0.
        t_max: annealing horizon, in learning steps (applied updates) of the robot.
        noise_init: initial exploration amplitude, fraction of each component's half range
            ``(action_high - action_low) / 2``, in [0, 1].
        noise_floor: smallest amplitude, same units, in [0, noise_init].
        noise_decay: factor applied to the winner's amplitude on every applied update.
        gate: ``"positive"`` (learn when DRF > 0, the paper) or ``"baseline"`` (learn when
            DRF > b_s, with ``b_s += baseline_rate * (DRF - b_s)`` on every evaluation).
        baseline_rate: the rate of the running baseline, in (0, 1].
        dtype: floating dtype of the weights (default float64). The buffers are built on the
            CPU; ``.to(device)`` moves them (e.g. to CUDA).

    Buffers: ``w_in`` (B, N, input_dim); ``w_out`` (B, N, 2); ``amp`` (B, N, 2) exploration
    amplitude in action units; ``b`` (B, N) baselines; ``t`` (B,) int64 updates applied;
    ``wins`` (B, N) int64 updates applied with that unit as the winner; ``grid`` (N, 2) the
    lattice positions (constant).

    On CPU float64 buffers (the default) :meth:`winner`, :meth:`act` and :meth:`learn` run
    compiled (``neffer._motor_map_kernel``: one call each instead of tens of small torch ops),
    with the torch code's results bit for bit; elsewhere the torch code runs. The private
    ``_kernel`` (class or instance attribute) picks: ``"auto"``, ``"numba"`` (an error unless
    the buffers are CPU float64) or ``"torch"``.
    """

    w_in: torch.Tensor
    w_out: torch.Tensor
    amp: torch.Tensor
    b: torch.Tensor
    t: torch.Tensor
    wins: torch.Tensor
    grid: torch.Tensor
    _kernel: str = "auto"

    def __init__(self, *, batch_size: int, input_dim: int = 25, rows: int = 8, cols: int = 8,
                 action_low: tuple[float, float] = (-90.0, -4.0),
                 action_high: tuple[float, float] = (90.0, 10.0),
                 eps: tuple[float, float] = (0.5, 0.01),
                 eps_out: tuple[float, float] = (0.5, 0.05),
                 sigma: tuple[float, float] = (2.0, 0.5),
                 sigma_out: tuple[float, float] = (2.0, 0.5),
                 t_max: int = 20000, noise_init: float = 0.5, noise_floor: float = 0.05,
                 noise_decay: float = 0.99, gate: str = "positive",
                 baseline_rate: float = 0.1, dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        own = type(self).__name__
        self.batch_size = check_int(own, "batch_size", batch_size, 1)
        self.input_dim = check_int(own, "input_dim", input_dim, 1)
        self.rows = check_int(own, "rows", rows, 1)
        self.cols = check_int(own, "cols", cols, 1)
        self.action_low = check_pair(own, "action_low", action_low,
                                      what="(turn_deg, forward_px)")
        self.action_high = check_pair(own, "action_high", action_high,
                                       what="(turn_deg, forward_px)")
        if not all(lo < hi for lo, hi in zip(self.action_low, self.action_high, strict=True)):
            raise ValueError(f"{own}.action_high must be > action_low in both components, "
                             f"got action_low={action_low!r}, action_high={action_high!r}")
        self.eps = check_pair(own, "eps", eps, 0.0, 1.0, lo_open=True)
        self.eps_out = check_pair(own, "eps_out", eps_out, 0.0, 1.0, lo_open=True)
        self.sigma = check_pair(own, "sigma", sigma, 0.0, lo_open=True)
        self.sigma_out = check_pair(own, "sigma_out", sigma_out, 0.0, lo_open=True)
        self.t_max = check_int(own, "t_max", t_max, 1)
        self.noise_init = check_float(own, "noise_init", noise_init, 0.0, 1.0)
        self.noise_floor = check_float(own, "noise_floor", noise_floor, 0.0, self.noise_init)
        self.noise_decay = check_float(own, "noise_decay", noise_decay, 0.0, 1.0,
                                        lo_open=True)
        if gate not in GATES:
            raise ValueError(f"{own}.gate must be one of {GATES}, got {gate!r}")
        self.gate = gate
        self.baseline_rate = check_float(own, "baseline_rate", baseline_rate, 0.0, 1.0,
                                          lo_open=True)
        if dtype not in FLOAT_DTYPES:
            raise ValueError(f"{own}.dtype must be a floating torch.dtype (one of "
                             f"{', '.join(map(str, FLOAT_DTYPES))}), got {dtype!r}")
        b, n, d = self.batch_size, self.n_units, self.input_dim
        kw: dict[str, Any] = {"dtype": dtype}
        self.register_buffer("w_in", torch.zeros(b, n, d, **kw))
        self.register_buffer("w_out", torch.zeros(b, n, 2, **kw))
        self.register_buffer("amp", torch.zeros(b, n, 2, **kw))
        self.register_buffer("b", torch.zeros(b, n, **kw))
        self.register_buffer("t", torch.zeros(b, dtype=torch.int64))
        self.register_buffer("wins", torch.zeros(b, n, dtype=torch.int64))
        ii, jj = torch.meshgrid(torch.arange(self.rows), torch.arange(self.cols), indexing="ij")
        self.register_buffer("grid", torch.stack([ii.reshape(-1), jj.reshape(-1)], -1).to(**kw))
        # constants of the action space; not state, so not in the state_dict
        self.register_buffer("_low", torch.tensor(self.action_low, **kw), persistent=False)
        self.register_buffer("_high", torch.tensor(self.action_high, **kw), persistent=False)
        # constants of the learning step built once per device and dtype (lattice distances,
        # the rate schedule, ...): learn and act run every iteration of the robot loop
        self._cache: dict[tuple[Any, ...], Any] = {}
        self.reset_parameters()

    def __getstate__(self) -> dict[str, Any]:
        # the cache is rebuilt on use: keep it out of pickles and deep copies
        return {**self.__dict__, "_cache": {}}

    @property
    def n_units(self) -> int:
        """Number of lattice units ``N = rows * cols``."""
        return self.rows * self.cols

    @property
    def half_range(self) -> torch.Tensor:
        """(2,) half the action range per component, ``(action_high - action_low) / 2``."""
        return (self._high - self._low) / 2

    def extra_repr(self) -> str:
        return (f"batch_size={self.batch_size}, input_dim={self.input_dim}, "
                f"lattice={self.rows}x{self.cols}, action_low={self.action_low}, "
                f"action_high={self.action_high}, eps={self.eps}, eps_out={self.eps_out}, "
                f"sigma={self.sigma}, sigma_out={self.sigma_out}, t_max={self.t_max}, "
                f"noise=({self.noise_init:g} -> {self.noise_floor:g}, x{self.noise_decay:g}), "
                f"gate={self.gate!r}")

    # ------------------------------------------------------------------ setup
    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None,
                         uniform: torch.Tensor | None = None) -> None:
        """Random association (§2.3): ``w_in`` uniform in [-1, 1], ``w_out`` uniform in
        ``[action_low, action_high]``; amplitudes to ``noise_init``, baselines, ``t`` and
        ``wins`` to 0.

        ``uniform`` (B, N * (input_dim + 2)): caller-drawn values in [0, 1) (e.g. one
        generator per robot), used as ``N * input_dim`` values for ``w_in`` (unit-major) then
        ``N * 2`` for ``w_out``; else drawn from ``generator``; with neither, from a fresh
        generator seeded 0 (deterministic; the global RNG is never used).
        """
        b, n, d = self.batch_size, self.n_units, self.input_dim
        shape = (b, n * (d + 2))
        uniform = uniform_draws(shape, generator, uniform)
        u = uniform.to(device=self.w_in.device, dtype=self.w_in.dtype)
        self.w_in.copy_((2 * u[:, :n * d] - 1).reshape(b, n, d))
        self.w_out.copy_(self._low + (self._high - self._low) * u[:, n * d:].reshape(b, n, 2))
        self.amp.copy_((self.noise_init * self.half_range).expand(b, n, 2))
        self.b.zero_()
        self.t.zero_()
        self.wins.zero_()

    # ------------------------------------------------------------------ schedules
    @staticmethod
    def anneal(start_end: tuple[float, float], t: torch.Tensor, t_max: int) -> torch.Tensor:
        """``x(t) = x_i (x_f / x_i) ^ (min(t, t_max) / t_max)``, elementwise in ``t``."""
        x_i, x_f = start_end
        frac = t.clamp(max=t_max).to(torch.float64) / t_max
        return x_i * torch.pow(torch.as_tensor(x_f / x_i, dtype=torch.float64,
                                               device=t.device), frac)

    def rates(self) -> dict[str, torch.Tensor]:
        """The annealed ``eps``, ``eps_out``, ``sigma``, ``sigma_out`` at each robot's ``t``:
        a dict of (B,) tensors in the weights' dtype."""
        r = self._rates_at(self.t)[:, :len(_RATES)].T.contiguous()
        return dict(zip(_RATES, r.unbind(0), strict=True))

    def _schedule(self, ts: Iterable[int]) -> torch.Tensor:
        """(len(ts), 4) float64: ``eps, eps_out, sigma, sigma_out`` at the counts ``ts``.

        Scalar ``math.pow``, i.e. the values :meth:`anneal` gives for one robot, whatever the
        batch (a vectorised ``torch.pow`` may differ from it in the last bit)."""
        t_max = self.t_max
        pairs = [getattr(self, name) for name in _RATES]
        return torch.tensor([[x_i * math.pow(x_f / x_i, min(t, t_max) / t_max)
                              for x_i, x_f in pairs] for t in ts], dtype=torch.float64)

    def _with_denominators(self, r: torch.Tensor) -> torch.Tensor:
        """(K, 4) float64 rates -> (K, 6) in the weights' dtype: the rates, then the
        denominators ``2 sigma^2``, ``2 sigma_out^2`` of ``h`` and ``h'``."""
        r = r.to(device=self.w_in.device, dtype=self.w_in.dtype)
        return torch.cat([r, 2 * r[:, 2:] ** 2], dim=1)

    def _rates_at(self, t: torch.Tensor) -> torch.Tensor:
        """(K, 6) rows of :meth:`_with_denominators` at the counts ``t`` (K,) int64.

        Up to ``t_max = 2**16`` the whole schedule is tabulated once (per device and dtype), so
        a learning step costs one lookup instead of four ``pow`` chains."""
        table = self._rate_table()
        if table is None:
            return self._with_denominators(self._schedule(t.tolist()))
        return table.index_select(0, t.clamp(max=self.t_max))

    def _rate_table(self) -> torch.Tensor | None:
        """The tabulated schedule, (t_max + 1, 6) rows of :meth:`_with_denominators` (None
        above ``t_max = 2**16``)."""
        if self.t_max > _TABLE_MAX_T:
            return None
        w = self._buffers["w_in"]
        key = ("rates", w.device, w.dtype)
        params = (self.t_max, *(getattr(self, name) for name in _RATES))
        hit = self._cache.get(key)
        if hit is None or hit[0] != params:
            table = self._with_denominators(self._schedule(range(self.t_max + 1)))
            hit = self._cache[key] = (params, table)
        return hit[1]

    # ------------------------------------------------------------------ helpers
    # The buffers are read through ``self._buffers``: ``self.w_in`` goes through
    # ``nn.Module.__getattr__``, which costs more than many of the small ops here.
    def _vec(self, x: Any, width: int, name: str, like: torch.Tensor | None = None
             ) -> torch.Tensor:
        like = self._buffers["w_in"] if like is None else like
        if not (isinstance(x, torch.Tensor) and x.dtype == like.dtype and _same_device(x, like)):
            x = torch.as_tensor(x, device=like.device, dtype=like.dtype)
        if x.shape != (self.batch_size, width):
            raise ValueError(f"{name} must have shape ({self.batch_size}, {width}), "
                             f"got {tuple(x.shape)}")
        return x

    def _per_robot(self, x: Any, name: str, dtype: torch.dtype,
                   like: torch.Tensor | None = None) -> torch.Tensor:
        like = self._buffers["w_in"] if like is None else like
        if not (isinstance(x, torch.Tensor) and _same_device(x, like)):
            x = torch.as_tensor(x, device=like.device)
        if x.shape != (self.batch_size,):
            raise ValueError(f"{name} must have shape ({self.batch_size},), "
                             f"got {tuple(x.shape)}")
        return x if x.dtype == dtype else x.to(dtype)

    def _flat(self, s: torch.Tensor) -> torch.Tensor:
        """(B,) index of each robot's unit ``s`` in the (B * N, ...) view of a buffer."""
        if self.batch_size == 1:
            return s
        key = ("offsets", s.device)
        offsets = self._cache.get(key)
        if offsets is None:
            offsets = self._cache[key] = torch.arange(self.batch_size,
                                                      device=s.device) * self.n_units
        return s + offsets

    @staticmethod
    def _at_winner(buf: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """(B, k) each robot's row of ``buf`` (B, N, k) at its winner, ``index`` the (B,)
        flat index of :meth:`_flat`."""
        return buf.view(-1, buf.shape[-1]).index_select(0, index)

    def _neg_d2(self) -> torch.Tensor:
        """(N, N) ``-|r - s|^2`` on the lattice, row ``s``, column ``r`` (cached)."""
        g = self._buffers["grid"]
        key = ("neg_d2", g.device, g.dtype, g._version)
        nd2 = self._cache.get(key)
        if nd2 is None:
            nd2 = self._cache[key] = -(g[None, :, :] - g[:, None, :]).square().sum(-1)
        return nd2

    def _amp_floor(self) -> torch.Tensor:
        """(2,) ``noise_floor * half_range`` (cached)."""
        low = self._buffers["_low"]
        key = ("amp_floor", low.device, low.dtype, self.noise_floor)
        floor = self._cache.get(key)
        if floor is None:
            floor = self._cache[key] = self.noise_floor * self.half_range
        return floor

    # ------------------------------------------------------------------ compiled path
    def _views(self) -> tuple[np.ndarray, ...] | None:
        """Numpy views of the buffers ``_VIEWED``, sharing their memory, when the compiled
        code runs on them (``_kernel`` and the buffers: contiguous CPU float64, int64 counts),
        else None. Cached while the buffers are the same tensors on the same memory (a
        ``.to()`` or ``load_state_dict(assign=True)`` makes new ones, ``share_memory_()``
        moves one)."""
        mode = self._kernel
        if mode == "torch":
            return None
        # the cache holds the tensors it was made of, so no new buffer can be allocated where
        # one of them lies: the same data pointers are the same tensors' memory
        tensors = tuple(map(self._buffers.__getitem__, _VIEWED))
        key = (mode, *map(torch.Tensor.data_ptr, tensors))
        hit = self._cache.get("views")
        if hit is not None and hit[0] == key:
            return hit[2]
        if mode not in _KERNELS:
            raise ValueError(f"MotorMap._kernel must be one of {_KERNELS}, got {mode!r}")
        ok = all(x.device.type == "cpu" and x.is_contiguous() and not x.requires_grad
                 and x.dtype == (torch.int64 if name in ("t", "wins") else torch.float64)
                 for name, x in zip(_VIEWED, tensors, strict=True))
        if not ok and mode == "numba":
            w_in = tensors[0]
            raise ValueError("MotorMap._kernel='numba' needs contiguous CPU float64 buffers, "
                             f"got w_in {w_in.dtype} on {w_in.device}")
        views = tuple(x.numpy() for x in tensors) if ok else None
        self._cache["views"] = (key, tensors, views)
        return views

    def _gains(self, need: int = -1) -> tuple[np.ndarray, np.ndarray, bool]:
        """The gains of the compiled learning step: ``(gains (K, 2, C), classes (N, N) int64,
        per_robot)``: ``gains[k, :, c]`` = ``eps, eps_out`` times ``h, h'`` at the c-th of the
        C distinct lattice distances, ``classes[s, r]`` the one of units s and r, computed
        by the torch code's own operations (``exp`` included), so they are its values.

        Row k is the schedule at ``t = k``, the table filled on demand (rows up to ``need``
        at least; from t_max + 1 entries of 2 C: 1.4M for the defaults); where it would hold
        more than ``_GAINS_MAX`` entries, or the schedule is not tabulated, row k is robot
        k's at its own count ``t`` (``per_robot``, K = B, computed on every call)."""
        g = self._buffers["grid"]
        key = (id(g), g._version, self.t_max, self.eps, self.eps_out, self.sigma,
               self.sigma_out)
        table = self._cache.get("gains")
        if table is None or table.key != key:
            table = self._cache["gains"] = _GainTable(key, g, self._neg_d2(), self.t_max)
        d2 = table.d2
        if table.per_robot:
            r = self._rates_at(self._buffers["t"])
            return (d2 / r[:, 4:, None]).exp_().mul_(r[:, :2, None]).numpy(), table.classes, True
        if table.filled and need < table.filled:
            return table.view, table.classes, False
        rates = self._rate_table()
        assert rates is not None  # tabulated up to t_max = _TABLE_MAX_T
        if table.full is None:  # memory is only taken as rows are filled
            table.full = np.empty((self.t_max + 1, 2, d2.numel()))
        lo = table.filled
        hi = min(self.t_max + 1, max(need + 1, 2 * lo, 256))
        r = rates[lo:hi]
        # the torch code's (-d2 / (2 sigma^2)).exp_().mul_(eps), on the distinct d2
        table.full[lo:hi] = (d2 / r[:, 4:, None]).exp_().mul_(r[:, :2, None]).numpy()
        table.filled, table.view = hi, table.full[:hi]
        return table.view, table.classes, False

    # ------------------------------------------------------------------ the map
    def winner(self, v: torch.Tensor) -> torch.Tensor:
        """The best-matching unit ``s = argmin_r ||v - w_in_r||`` (ties: the lowest index).

        ``v`` (B, input_dim); returns (B,) int64.
        """
        w_in = self._buffers["w_in"]
        v = self._vec(v, self.input_dim, "v", w_in)
        views = self._views()
        if views is not None:
            lanes, winners, _ = _compiled()
            s = np.empty(self.batch_size, np.int64)
            winners(_np(v), views[0], lanes, s)
            return torch.from_numpy(s)
        # (B, N); at B = 1, v (1, D) broadcasts as (1, 1, D) by itself
        dist2 = ((v if self.batch_size == 1 else v[:, None, :]) - w_in).square_().sum(-1)
        return dist2.argmin(dim=-1)

    def act(self, v: torch.Tensor, noise: torch.Tensor | None = None, explore: bool = True,
            generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The action ``u = w_out_s + amp_s * xi``, ``xi = 2 * noise - 1``, clipped to the limits.

        ``v`` (B, input_dim); ``noise`` (B, 2) uniform in [0, 1) drawn by the caller (else
        drawn from ``generator``; one of them is needed when ``explore``). ``explore=False``
        (frozen evaluation): the greedy ``w_out_s``. Returns ``(action (B, 2), winner (B,))``.
        """
        w_in = self._buffers["w_in"]
        v = self._vec(v, self.input_dim, "v", w_in)
        if explore:
            if noise is None:
                if generator is None:
                    raise ValueError("MotorMap.act(explore=True) needs noise (B, 2) uniform in "
                                     "[0, 1) or a torch.Generator")
                noise = torch.rand((self.batch_size, 2), generator=generator,
                                   dtype=torch.float64, device=generator.device)
            noise = self._vec(noise, 2, "noise", w_in)
        views = self._views()
        if views is None:
            return self._act_torch(v, noise if explore else None)
        u, s = self._act_arrays(_np(v), _np(noise) if explore else None, views)
        return torch.from_numpy(u), torch.from_numpy(s)

    def _act_arrays(self, v: np.ndarray, noise: np.ndarray | None,
                    views: tuple[np.ndarray, ...] | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`act` on numpy arrays, unchecked (the loop's entry point): ``v`` (B,
        input_dim) float64, ``noise`` (B, 2) float64 or None (greedy); ``views`` those of
        :meth:`_views` where the caller has them. Returns (action (B, 2), winner (B,)): the
        compiled call where :meth:`act` takes it, else the torch code."""
        views = self._views() if views is None else views
        if views is None:
            like = self._buffers["w_in"]
            u, s = self._act_torch(torch.from_numpy(v).to(like),
                                   None if noise is None else torch.from_numpy(noise).to(like))
            return u.cpu().numpy(), s.cpu().numpy()
        w_in, w_out, amp, low, high, lanes = self._act_operands(views)
        u, s = np.empty((self.batch_size, 2)), np.empty(self.batch_size, np.int64)
        _compiled()[2](v, w_in, w_out, amp, _NO_NOISE if noise is None else noise,
                       noise is not None, low, high, lanes, u, s)
        return u, s

    @staticmethod
    def _act_operands(views: tuple[np.ndarray, ...]) -> tuple[Any, ...]:
        """What the compiled action reads of the buffers' ``views`` (:meth:`_views`):
        ``(w_in, w_out, amp, low, high, lanes)``, with the vector width of its winner search
        (the ``lanes`` of ``_compiled``)."""
        return views[0], views[1], views[2], views[6], views[7], _sum_lanes()

    @torch.no_grad()
    def _act_torch(self, v: torch.Tensor, noise: torch.Tensor | None
                   ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`act` in torch ops (``noise`` None: greedy), the inputs checked."""
        bufs = self._buffers
        s = self.winner(v)
        index = self._flat(s)
        u = self._at_winner(bufs["w_out"], index)
        if noise is not None:
            u = u + self._at_winner(bufs["amp"], index) * noise.mul(2).sub_(1)
        return torch.maximum(torch.minimum(u, bufs["_high"]), bufs["_low"]), s

    def learn(self, v: torch.Tensor, u: torch.Tensor, winner: torch.Tensor,
              drf: torch.Tensor, active: torch.Tensor | None = None) -> torch.Tensor:
        """One MM learning step (§2.3) for the robots whose gate passes.

        ``v`` (B, input_dim) the pattern the action was chosen on; ``u`` (B, 2) the action
        performed (from :meth:`act`); ``winner`` (B,) int64 from :meth:`act`; ``drf`` (B,) the
        DRF (eq. (7)) the action earned; ``active`` (B,) bool (default all; inactive robots do
        not change).

        Gate: ``drf > 0`` (``gate="positive"``) or ``drf > b_s`` (``"baseline"``, which then
        updates ``b_s += baseline_rate * (drf - b_s)`` for every active robot, after the
        comparison). Where it passes, for every unit r (``h_rs = exp(-|r - s|^2 /
        (2 sigma(t)^2))`` on the lattice):

            w_in_r  += eps(t)     h_rs  (v - w_in_r)
            w_out_r += eps_out(t) h'_rs (u - w_out_r)

        (the paper's "Δw = w + ε h (v − w)" read as the evident ``w += ε h (v − w)``); the
        winner's ``amp *= noise_decay``, floored at ``noise_floor * half_range``; ``t += 1``;
        ``wins[s] += 1``. A negative winner counts from the end, as an index does (the loop
        passes -1 for the robots that did not act, which are inactive here). Returns (B,)
        bool: where the update was applied.
        """
        w_in = self._buffers["w_in"]
        v = self._vec(v, self.input_dim, "v", w_in)
        u = self._vec(u, 2, "u", w_in)
        s = self._per_robot(winner, "winner", torch.int64, w_in)
        drf = self._per_robot(drf, "drf", w_in.dtype, w_in)
        act = None if active is None else self._per_robot(active, "active", torch.bool, w_in)
        views = self._views()
        if views is None:
            return self._learn_torch(v, u, s, drf, act)
        return torch.from_numpy(self._learn_arrays(_np(v), _np(u), _np(s), _np(drf),
                                                   None if act is None else _np(act), views))

    def _learn_arrays(self, v: np.ndarray, u: np.ndarray, winner: np.ndarray, drf: np.ndarray,
                      active: np.ndarray | None, views: tuple[np.ndarray, ...] | None = None
                      ) -> np.ndarray:
        """:meth:`learn` on numpy arrays, unchecked (the loop's entry point): ``v`` (B,
        input_dim), ``u`` (B, 2), ``drf`` (B,) float64, ``winner`` (B,) int64, ``active`` (B,)
        bool or None; ``views`` those of :meth:`_views` where the caller has them. Returns
        (B,) bool, where the update was applied: the compiled call where :meth:`learn` takes
        it, else the torch code."""
        b = self.batch_size
        if b == 1 and self.gate == "positive" and not (
                drf[0] > 0 and (active is None or active[0])):
            # one robot whose gate is shut (about every other phase-2 iteration): nothing
            # changes, as in both learning steps, without their set-up
            return np.zeros(1, np.bool_)
        views = self._views() if views is None else views
        if views is None:
            like = self._buffers["w_in"]
            return self._learn_torch(
                torch.from_numpy(v).to(like), torch.from_numpy(u).to(like),
                torch.from_numpy(winner).to(like.device), torch.from_numpy(drf).to(like),
                None if active is None else torch.from_numpy(active).to(like.device)
            ).cpu().numpy()
        w_in, w_out, amp, bs, t, wins = views[:6]
        if active is None:
            active = self._cache.get("all_active")
            if active is None:
                active = self._cache["all_active"] = np.ones(b, np.bool_)
        key = ("amp_floor_np", self.noise_floor)
        floor = self._cache.get(key)
        if floor is None:
            floor = self._cache[key] = _np(self._amp_floor())
        args = (v, u, winner, drf, active, w_in, w_out, amp, bs, t, wins)
        upd = np.empty(b, np.bool_)
        need = -1
        while True:  # twice when the gains table is short of a row (nothing changed then)
            gains, classes, per_robot = self._gains(need)
            need = _kernel.learn(*args, gains, classes, per_robot, self.t_max,
                                 self.gate == "baseline", self.baseline_rate, self.noise_decay,
                                 floor, upd)
            if need < 0:
                return upd

    @torch.no_grad()
    def _learn_torch(self, v: torch.Tensor, u: torch.Tensor, s: torch.Tensor,
                     drf: torch.Tensor, act: torch.Tensor | None) -> torch.Tensor:
        """:meth:`learn` in torch ops, the inputs checked and converted."""
        bufs = self._buffers
        w_in, w_out = bufs["w_in"], bufs["w_out"]
        s = s.remainder(self.n_units)
        flat = self._flat(s)
        if self.gate == "baseline":
            b = bufs["b"].view(-1)
            b_s = b.index_select(0, flat)
            upd = drf > b_s
            b_new = b_s + self.baseline_rate * (drf - b_s)
            b.index_copy_(0, flat, b_new if act is None else torch.where(act, b_new, b_s))
        else:
            upd = drf > 0
        if act is not None:
            upd = upd.logical_and_(act)
        n = count(upd)
        if n == 0:  # the gate shut everywhere (about every other phase-2 iteration)
            return upd
        t = bufs["t"]
        rows = None
        if n < self.batch_size:  # only the rows that learn are gathered, updated, written back
            rows = upd.nonzero().squeeze(1)
            v, u, s, flat = (x.index_select(0, rows) for x in (v, u, s, flat))
        r = self._rates_at(t if rows is None else t.index_select(0, rows))
        # h and h' of all units in one go: (K, 2, N), then times eps and eps_out
        g = (self._neg_d2().index_select(0, s)[:, None, :] / r[:, 4:, None]).exp_()
        g.mul_(r[:, :2, None])
        for w, x, c in ((w_in, v, 0), (w_out, u, 1)):
            if rows is None:
                w.add_((x[:, None, :] - w).mul_(g[:, c, :, None]))
            else:
                w_k = w.index_select(0, rows)
                w_k.add_((x[:, None, :] - w_k).mul_(g[:, c, :, None]))
                w.index_copy_(0, rows, w_k)
        amp = bufs["amp"].view(-1, 2)
        a_s = amp.index_select(0, flat).mul_(self.noise_decay)
        amp.index_copy_(0, flat, torch.maximum(a_s, self._amp_floor()))
        t.add_(1 if rows is None else upd)
        bufs["wins"].view(-1).index_add_(0, flat, torch.ones_like(flat))
        return upd

    def distinct_winners(self) -> torch.Tensor:
        """(B,) int64: how many units have been updated as the winner at least once."""
        return (self.wins > 0).sum(-1)
