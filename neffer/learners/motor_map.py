"""The motor map (MM) of paper §2.3: the action selection block, in the classic Ritter-Schulten
form (Ritter, Martinetz & Schulten 1992).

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
   That is ``rule="paper"`` (§2.3's algorithm: both updates under the gate). ``rule="classic"``
   is Ritter and Schulten's: ``w_in`` is a self-organising map of every input the map was asked
   on, gate or not, and only ``w_out`` is reward-gated. ``frozen=True`` keeps the random
   association of :meth:`MotorMap.reset_parameters` (an arm of the ablation: the map acts and
   explores, but never learns).

Rates and widths anneal geometrically in the robot's own count ``t`` of applied updates,
``x(t) = x_i (x_f / x_i) ^ (min(t, t_max) / t_max)``.

Everything is batched over ``B`` robots (one map each); all state lives in registered buffers,
so ``state_dict()`` / ``load_state_dict()`` checkpoint and restore a map exactly. Randomness
comes only from caller-given uniform draws or generators, never the global RNG.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from typing import Any

import torch
from torch import nn

from neffer._checks import (
    FLOAT_DTYPES,
    check_bool,
    check_float,
    check_int,
    check_one_of,
    check_pair,
    no_grad,
    uniform_draws,
)

_RATES: tuple[str, ...] = ("eps", "eps_out", "sigma", "sigma_out")
_TABLE_MAX_T = 1 << 16
"""Largest ``t_max`` whose whole rate schedule is tabulated (6 values per step)."""
GATES: tuple[str, ...] = ("positive", "baseline")
"""Values of ``MotorMap.gate``: learn when ``DRF > 0`` (paper) or ``DRF > b_s`` (classic)."""
RULES: tuple[str, ...] = ("paper", "classic")
"""Values of ``MotorMap.rule``: what the gate gates. ``"paper"`` (§2.3): both ``w_in`` and
``w_out`` move only where it passes; ``"classic"`` (Ritter and Schulten): ``w_in`` moves on
every input the map was asked on, only ``w_out`` where it passes."""


def nearest_unit(v: torch.Tensor, w_in: torch.Tensor) -> torch.Tensor:
    """The best-matching unit of §2.3, ``s = argmin_r ||v - w_in_r||`` (ties: the lowest
    index), of each input ``v`` (B, D) among the units ``w_in`` (B, N, D) of its own map, or
    (N, D) shared by all: (B,) int64."""
    # Not the expanded ``||w_r||^2 - 2 v.w_r`` (a baddbmm, or cdist's matrix-product mode):
    # once units converge onto a settled +-1 pattern, ``|v - w_r|^2`` (down to ~1e-30) is far
    # below the rounding of terms ~25, so it picked another unit than the plain distance on
    # most steps of a trained map, and re-ranking its top 2 exactly did not fix that (about
    # 8 units per robot lie inside that rounding band). The direct mode sums ``(v - w_r)^2``
    # per unit with the plain form's relative error, without building the (B, N, D)
    # difference, which is what made this the slowest step (about 2x at B = 64). Its sum
    # order (and the sqrt) may round differently from ``.sum(-1)``, so only units whose
    # distances agree to rounding can trade places.
    if w_in.dim() == 2:
        return torch.cdist(v, w_in, compute_mode="donot_use_mm_for_euclid_dist").argmin(dim=-1)
    d = torch.cdist(v[:, None, :], w_in, compute_mode="donot_use_mm_for_euclid_dist")
    return d.squeeze(1).argmin(dim=-1)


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
        two_sided: also learn from actions that lowered the reward: where the gate fails with
            ``DRF < 0`` (``DRF < b_s`` for ``"baseline"``) the winner's neighbourhood moves its
            *output* away from the action, ``w_out_r -= eps_out h'_rs (u - w_out_r)``, clipped
            to the limits (the paper: False, only rewarded actions are learned).
        collision_penalty: the reinforcement the map learns from is ``DRF - collision_penalty``
            where the rated action ended in a contact (the aversive US added to DRF as
            shaping; 0, the paper's: DRF alone). The caller (the loop) forms it:
            :meth:`reinforcement`.
        rule: ``"paper"`` (both ``w_in`` and ``w_out`` learn where the gate passes, §2.3) or
            ``"classic"`` (``w_in`` learns on every input the map was asked on, as a
            self-organising map; ``w_out`` where the gate passes): :data:`RULES`. The rates,
            widths and their annealing in ``t`` (the count of gated updates) are the same.
        frozen: the map never learns: ``learn`` changes nothing (no weight, amplitude,
            baseline or count), so the random association of ``reset_parameters`` stays
            (the untrained arm; the paper: False).
        dtype: floating dtype of the weights (default float64). The buffers are built on the
            CPU; ``.to(device)`` moves them (e.g. to CUDA).

    Buffers: ``w_in`` (B, N, input_dim); ``w_out`` (B, N, 2); ``amp`` (B, N, 2) exploration
    amplitude in action units; ``b`` (B, N) baselines; ``t`` (B,) int64 updates applied;
    ``wins`` (B, N) int64 updates applied with that unit as the winner; ``grid`` (N, 2) the
    lattice positions (constant).

    Constant buffers, not in the ``state_dict``: ``neg_d2`` (N, N) ``-|r - s|^2`` on the
    lattice, ``offsets`` (B,) each robot's first row in the (B * N, ...) view of a buffer,
    ``rate_table`` (t_max + 1, 6) the annealed rates and the denominators ``2 sigma^2`` at
    every count (empty above ``t_max = 2**16``, where they are computed per step).
    """

    PER_ROBOT: tuple[str, ...] = ("w_in", "w_out", "amp", "b", "t", "wins")
    """The state's entries with a leading robot dimension (B, ...): a robot's own map."""

    w_in: torch.Tensor
    w_out: torch.Tensor
    amp: torch.Tensor
    b: torch.Tensor
    t: torch.Tensor
    wins: torch.Tensor
    grid: torch.Tensor
    neg_d2: torch.Tensor
    offsets: torch.Tensor
    rate_table: torch.Tensor

    def __init__(self, *, batch_size: int, input_dim: int = 25, rows: int = 8, cols: int = 8,
                 action_low: tuple[float, float] = (-90.0, -4.0),
                 action_high: tuple[float, float] = (90.0, 10.0),
                 eps: tuple[float, float] = (0.5, 0.01),
                 eps_out: tuple[float, float] = (0.5, 0.05),
                 sigma: tuple[float, float] = (2.0, 0.5),
                 sigma_out: tuple[float, float] = (2.0, 0.5),
                 t_max: int = 20000, noise_init: float = 0.5, noise_floor: float = 0.05,
                 noise_decay: float = 0.99, gate: str = "positive",
                 baseline_rate: float = 0.1, two_sided: bool = False,
                 rule: str = "paper", frozen: bool = False, collision_penalty: float = 0.0,
                 dtype: torch.dtype = torch.float64) -> None:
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
        self.gate = check_one_of(own, "gate", gate, GATES)
        self.baseline_rate = check_float(own, "baseline_rate", baseline_rate, 0.0, 1.0,
                                          lo_open=True)
        self.two_sided = check_bool(own, "two_sided", two_sided)
        self.rule = check_one_of(own, "rule", rule, RULES)
        self.frozen = check_bool(own, "frozen", frozen)
        self.collision_penalty = check_float(own, "collision_penalty", collision_penalty,
                                             0.0, 1e6)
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
        # constants, not state (so not in the state_dict); buffers, so .to() moves them
        grid = self._buffers["grid"]
        self.register_buffer("_low", torch.tensor(self.action_low, **kw), persistent=False)
        self.register_buffer("_high", torch.tensor(self.action_high, **kw), persistent=False)
        self.register_buffer("_floor", self.noise_floor * self.half_range, persistent=False)
        self.register_buffer("neg_d2", -(grid[None, :, :] - grid[:, None, :]).square().sum(-1),
                             persistent=False)
        self.register_buffer("offsets", torch.arange(b) * n, persistent=False)
        table = (self._with_denominators(_schedule_table(
                     self.t_max, *(tuple(getattr(self, name)) for name in _RATES)))
                 if self.t_max <= _TABLE_MAX_T else torch.zeros(0, 6, **kw))
        self.register_buffer("rate_table", table, persistent=False)
        self.reset_parameters()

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
                f"gate={self.gate!r}, rule={self.rule!r}, frozen={self.frozen}")

    # ------------------------------------------------------------------ setup
    @no_grad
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
        """(len(ts), 4) float64: ``eps, eps_out, sigma, sigma_out`` at the counts ``ts``
        (:func:`_schedule_rows`)."""
        return _schedule_rows(ts, self.t_max, [tuple(getattr(self, name)) for name in _RATES])

    def _with_denominators(self, r: torch.Tensor) -> torch.Tensor:
        """(K, 4) float64 rates -> (K, 6) in the weights' dtype: the rates, then the
        denominators ``2 sigma^2``, ``2 sigma_out^2`` of ``h`` and ``h'``."""
        r = r.to(device=self.w_in.device, dtype=self.w_in.dtype)
        return torch.cat([r, 2 * r[:, 2:] ** 2], dim=1)

    def _rates_at(self, t: torch.Tensor) -> torch.Tensor:
        """(K, 6) rows of :meth:`_with_denominators` at the counts ``t`` (K,) int64: a lookup
        in ``rate_table`` (up to ``t_max = 2**16``), else the schedule computed."""
        table = self._buffers["rate_table"]
        if table.shape[0] == 0:
            return self._with_denominators(self._schedule(t.tolist()))
        return table.index_select(0, t.clamp(max=self.t_max))

    # ------------------------------------------------------------------ input checks
    # The buffers are read through ``self._buffers``: ``self.w_in`` goes through
    # ``nn.Module.__getattr__``, which costs more than many of the small ops here.
    def _vec(self, x: Any, width: int, name: str) -> torch.Tensor:
        like = self._buffers["w_in"]
        if not (isinstance(x, torch.Tensor) and x.dtype == like.dtype
                and x.device == like.device):
            x = torch.as_tensor(x, device=like.device, dtype=like.dtype)
        if x.shape != (self.batch_size, width):
            raise ValueError(f"MotorMap: {name} must have shape ({self.batch_size}, {width}), "
                             f"got {tuple(x.shape)}")
        return x

    def _per_robot(self, x: Any, name: str, dtype: torch.dtype) -> torch.Tensor:
        like = self._buffers["w_in"]
        if not (isinstance(x, torch.Tensor) and x.device == like.device):
            x = torch.as_tensor(x, device=like.device)
        if x.shape != (self.batch_size,):
            raise ValueError(f"MotorMap: {name} must have shape ({self.batch_size},), "
                             f"got {tuple(x.shape)}")
        return x if x.dtype == dtype else x.to(dtype)

    # ------------------------------------------------------------------ the map
    def reinforcement(self, drf: torch.Tensor, collision: torch.Tensor) -> torch.Tensor:
        """What the map learns from for the action just rated: ``drf`` (B,), less
        ``collision_penalty`` where that action ended in a contact (``collision`` (B,) bool);
        ``drf`` itself at the paper's penalty 0."""
        if self.collision_penalty == 0.0:
            return drf
        return drf - self.collision_penalty * collision.to(drf.dtype)

    def winner(self, v: torch.Tensor) -> torch.Tensor:
        """The best-matching unit ``s = argmin_r ||v - w_in_r||`` (ties: the lowest index).

        ``v`` (B, input_dim); returns (B,) int64.
        """
        v = self._vec(v, self.input_dim, "v")
        return nearest_unit(v, self._buffers["w_in"])

    @no_grad
    def act(self, v: torch.Tensor, noise: torch.Tensor | None = None, explore: bool = True,
            generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The action ``u = w_out_s + amp_s * xi``, ``xi = 2 * noise - 1``, clipped to the limits.

        ``v`` (B, input_dim); ``noise`` (B, 2) uniform in [0, 1) drawn by the caller (else
        drawn from ``generator``; one of them is needed when ``explore``); a robot whose noise
        is 0.5 gets ``xi = 0``, its greedy action. ``explore=False`` (frozen evaluation): the
        greedy ``w_out_s`` for every robot. Returns ``(action (B, 2), winner (B,))``.
        """
        bufs = self._buffers
        s = self.winner(v)
        flat = s + bufs["offsets"]
        u = bufs["w_out"].view(-1, 2).index_select(0, flat)
        if explore:
            if noise is None:
                if generator is None:
                    raise ValueError("MotorMap.act(explore=True) needs noise (B, 2) uniform in "
                                     "[0, 1) or a torch.Generator")
                noise = torch.rand((self.batch_size, 2), generator=generator,
                                   dtype=torch.float64, device=generator.device)
            xi = self._vec(noise, 2, "noise").mul(2).sub_(1)
            u.addcmul_(bufs["amp"].view(-1, 2).index_select(0, flat), xi)
        return torch.clamp(u, bufs["_low"], bufs["_high"]), s

    @no_grad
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
        ``wins[s] += 1``. With ``rule="classic"`` the ``w_in`` update is made for every active
        robot, gate or not (at the same ``eps(t)``, ``sigma(t)``); the rest stays gated. With
        ``frozen`` nothing changes. A negative winner counts from the end, as an index does
        (the loop passes -1 for the robots that did not act, which are inactive here). Returns
        (B,) bool: where the gated update was applied (``w_out``, amplitude, ``t``, ``wins``;
        all False when ``frozen``).
        """
        bufs = self._buffers
        w_in, w_out = bufs["w_in"], bufs["w_out"]
        v = self._vec(v, self.input_dim, "v")
        u = self._vec(u, 2, "u")
        s = self._per_robot(winner, "winner", torch.int64).remainder(self.n_units)
        drf = self._per_robot(drf, "drf", w_in.dtype)
        act = None if active is None else self._per_robot(active, "active", torch.bool)
        if self.frozen:  # the untrained arm: the random association stays, baselines too
            return torch.zeros(self.batch_size, dtype=torch.bool, device=drf.device)
        flat = s + bufs["offsets"]
        if self.gate == "baseline":
            b = bufs["b"].view(-1)
            b_s = b.index_select(0, flat)
            upd = drf > b_s
            away = drf < b_s if self.two_sided else None
            b_new = b_s + self.baseline_rate * (drf - b_s)
            b.index_copy_(0, flat, b_new if act is None else torch.where(act, b_new, b_s))
        else:
            upd = drf > 0
            away = drf < 0 if self.two_sided else None
        if act is not None:
            upd = upd.logical_and_(act)
            away = None if away is None else away.logical_and_(act)
        back = away is not None and bool(away.any())
        # the classic rule: w_in learns on every input the map was asked on (None: the paper's,
        # under the gate)
        som = None
        if self.rule == "classic":
            som = torch.ones_like(upd) if act is None else act
        if not (back or bool(upd.any()) or (som is not None and bool(som.any()))):
            return upd  # the gate shut everywhere (about every other step)
        t = bufs["t"]
        r = self._rates_at(t)
        # h and h' of every unit around the winner, (B, 2, N)
        g = (bufs["neg_d2"].index_select(0, s)[:, None, :] / r[:, 4:, None]).exp_()
        if back:  # two-sided: the output moves away from the action, within the limits
            w_out.lerp_(u[:, None, :], (g[:, 1] * (r[:, 1] * away)[:, None]).neg_()[:, :, None])
            torch.clamp(w_out, bufs["_low"], bufs["_high"], out=w_out)
            if not (bool(upd.any()) or (som is not None and bool(som.any()))):
                return upd
        # eps h and eps_out h', 0 for the robots that do not learn (classic: w_in's by som)
        gated = upd[:, None] if som is None else torch.stack((som, upd), dim=1)
        g.mul_((r[:, :2] * gated)[:, :, None])
        # w += g (x - w): one in-place pass over (B, N, D) (lerp), exact where g = 0
        w_in.lerp_(v[:, None, :], g[:, 0, :, None])
        w_out.lerp_(u[:, None, :], g[:, 1, :, None])
        amp = bufs["amp"].view(-1, 2)
        a_s = amp.index_select(0, flat)
        decayed = torch.maximum(a_s * self.noise_decay, bufs["_floor"])
        amp.index_copy_(0, flat, torch.where(upd[:, None], decayed, a_s))
        t.add_(upd)
        bufs["wins"].view(-1).index_add_(0, flat, upd.to(torch.int64))
        return upd

    def distinct_winners(self) -> torch.Tensor:
        """(B,) int64: how many units have been updated as the winner at least once."""
        return (self.wins > 0).sum(-1)


def _schedule_rows(ts: Iterable[int], t_max: int,
                   pairs: list[tuple[float, float]]) -> torch.Tensor:
    """(len(ts), 4) float64 annealed rates at the counts ``ts``: scalar ``math.pow``, i.e.
    the values :meth:`MotorMap.anneal` gives for one robot, whatever the batch (a vectorised
    ``torch.pow`` may differ from it in the last bit)."""
    return torch.tensor([[x_i * math.pow(x_f / x_i, min(t, t_max) / t_max)
                          for x_i, x_f in pairs] for t in ts], dtype=torch.float64)


@functools.lru_cache(maxsize=16)
def _schedule_table(t_max: int, *pairs: tuple[float, float]) -> torch.Tensor:
    """The rates at every count 0..t_max, computed once per schedule: every motor map of a
    run (the evaluation builds several) shares it (callers copy it, never write it)."""
    return _schedule_rows(range(t_max + 1), t_max, list(pairs))
