"""The reward function (RF) block of paper §2.3 and its learning rule, eqs. (2)-(6).

The RF is linear in the nine scaled conditioned stimuli (CSs) ``y`` (order
:data:`neffer.sensing.CS_NAMES`: seven obstacle distances, target distance, target
orientation), eq. (2)::

    RF = -sum_i k_i y_obs,i - h y_tar - p y_or = -(m * y).sum(-1),   m = (k_F..k_BR, h, p)

Its weights are learned from the unconditioned stimuli (USs): every iteration the
distance-dependent sensitivity S of each CS is recorded, eq. (3); when a US is sensed the last
``window`` S values are summed, eq. (4), and ``m += c * S_hat``, eq. (5), with ``c`` from
eq. (6) (collision / target found). After ``quiet_before_decay`` iterations without a US the
weights decay, ``m *= decay``.

Choices the paper leaves open (see ``docs/learners.md``):

* **Window timing.** The loop calls :meth:`RewardFunction.observe` with the reading taken
  *after* the action, then :meth:`RewardFunction.learn` with the USs of that action. That
  reading already shows the consequence of the US: after a find the target is disabled, so
  ``y_tar`` and ``y_or`` drop to 0 and, with ``c_target < 0``, would push ``h`` and ``p``
  positive. By default the window therefore ends at the S *before* the current reading,
  ``S(t-1) .. S(t-window)``; ``include_us_reading=True`` takes eq. (4) literally,
  ``S(t) .. S(t-window+1)``. Fewer S values than ``window``: the ones there are are summed.
* **The appetitive US.** ``appetitive="found"`` (default): the US is the find (the robot
  within the find radius, after which the target is disabled; eq. (6)'s "target found").
  ``appetitive="proximity"``: the US is every iteration in which the proximity sensor reveals
  a target (§2.3: "When the proximity sensor reveals a target, i.e. an appetitive US is
  sensed"), while the target is still there to be read. The RF does not sense; the loop hands
  :meth:`learn` the signal this option names (:data:`APPETITIVE_US`).
* **Both USs in one iteration.** Each US drives the learning once: ``c = c_collision +
  c_target``.
* **Decay.** Every quiet (US-free) iteration from the ``quiet_before_decay + 1``-th
  consecutive one on decays the weights; a US resets the count.
* **DRF** (eq. (7)) is taken with the *current* weights on both readings: it measures the
  change of the situation, not the change of the weights.

Everything is batched over ``B`` robots; all state (weights and histories) lives in registered
buffers, so ``state_dict()`` / ``load_state_dict()`` checkpoint and restore a run exactly.
Randomness comes only from caller-given generators or uniform draws, never the global RNG.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from neffer._checks import (
    check_bool,
    check_dtype,
    check_float,
    check_int,
    check_one_of,
    no_grad,
    uniform_draws,
)
from neffer.sensing import CS_NAMES, TARGET_WEIGHTS

N_CS = len(CS_NAMES)
"""Number of the paper's conditioned stimuli (9): the default width of ``y``, ``S`` and ``m``
(``RewardFunction(n_cs=...)`` for a robot with other sensors)."""

APPETITIVE_US: tuple[str, ...] = ("found", "proximity")
"""What counts as the appetitive US of eq. (6) (``RewardFunction(appetitive=...)``): the find,
or every iteration the proximity sensor reveals a target (the paper's §2.3 wording)."""

WEIGHT_NAMES: tuple[str, ...] = CS_NAMES[:-2] + TARGET_WEIGHTS
"""Names of the RF weights in the order of ``m``: ``k_F .. k_BR``, ``h``, ``p``."""


class RewardFunction(nn.Module):
    """The learned reward function of eqs. (2)-(6) for ``batch_size`` robots.

    Args (keyword only):
        batch_size: number of robots ``B``, int >= 1.
        n_cs: number of CSs ``C``, the obstacle sensors then T and O (default 9, the paper's
            ``CS_NAMES``; ``len(WorldConfig.cs_names)`` for a robot with other sensors).
        window: number of S values summed when a US is sensed, eq. (4) (paper: 5).
        c_collision: ``c`` of eq. (6) on a collision (paper: 1).
        c_target: ``c`` of eq. (6) on a target found (paper: -10).
        init_range: initial weights uniform in ``[-init_range, init_range]`` (paper: 0.01).
        decay: the decay factor (paper: 0.9999), in (0, 1].
        quiet_before_decay: quiet iterations tolerated before decaying (paper: 10).
        dt: the ``Δt`` of eq. (3), > 0.
        include_us_reading: sum ``S(t) .. S(t-window+1)`` (eq. (4) literally) instead of the
            default ``S(t-1) .. S(t-window)`` that leaves out the reading taken after the US.
        appetitive: the appetitive US, one of :data:`APPETITIVE_US`: ``"found"`` (default,
            the find) or ``"proximity"`` (every iteration the proximity sensor reveals a
            target, §2.3's wording). The caller passes that signal as ``found``.
        dtype: floating dtype of the weights and histories (default float64). The buffers
            are built on the CPU; ``.to(device)`` moves them (e.g. to CUDA).

    Buffers (``B`` robots, ``C`` CSs in the order of ``CS_NAMES``, 9 for the paper's):
        ``m`` (B, C) weights ``k_F..k_BR, h, p``; ``y_prev`` (B, C) last reading;
        ``has_prev`` (B,) bool; ``s_hist`` (B, window+1, C) shifted history of S, newest at
        index 0; ``n_s`` (B,) int64 S values seen; ``quiet`` (B,) int64 consecutive
        iterations without a US; ``n_updates`` (B,) int64 US-driven updates done.

    Per iteration, call ``S = rf.observe(y)`` and then ``rf.learn(collision, found)``.
    """

    PER_ROBOT: tuple[str, ...] = ("m", "y_prev", "has_prev", "s_hist", "n_s", "quiet",
                                  "n_updates")
    """The state's entries with a leading robot dimension (B, ...): a robot's own RF."""

    m: torch.Tensor
    y_prev: torch.Tensor
    has_prev: torch.Tensor
    s_hist: torch.Tensor
    n_s: torch.Tensor
    quiet: torch.Tensor
    n_updates: torch.Tensor

    def __init__(self, *, batch_size: int, n_cs: int = N_CS, window: int = 5,
                 c_collision: float = 1.0,
                 c_target: float = -10.0, init_range: float = 0.01, decay: float = 0.9999,
                 quiet_before_decay: int = 10, dt: float = 1.0,
                 include_us_reading: bool = False, appetitive: str = "found",
                 dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        own = type(self).__name__
        self.batch_size = check_int(own, "batch_size", batch_size, 1)
        self.n_cs = check_int(own, "n_cs", n_cs, 3, 64)
        self.window = check_int(own, "window", window, 1, 100)
        self.c_collision = check_float(own, "c_collision", c_collision)
        self.c_target = check_float(own, "c_target", c_target)
        self.init_range = check_float(own, "init_range", init_range, 0.0)
        self.decay = check_float(own, "decay", decay, 0.0, 1.0, lo_open=True)
        self.quiet_before_decay = check_int(own, "quiet_before_decay", quiet_before_decay, 0)
        self.dt = check_float(own, "dt", dt, 0.0, lo_open=True)
        self.include_us_reading = check_bool(own, "include_us_reading", include_us_reading)
        self.appetitive = check_one_of(own, "appetitive", appetitive, APPETITIVE_US)
        dtype = check_dtype(own, dtype)
        b, w = self.batch_size, self.window
        kw: dict[str, Any] = {"dtype": dtype}
        c = self.n_cs
        self.register_buffer("m", torch.zeros(b, c, **kw))
        self.register_buffer("y_prev", torch.zeros(b, c, **kw))
        self.register_buffer("has_prev", torch.zeros(b, dtype=torch.bool))
        self.register_buffer("s_hist", torch.zeros(b, w + 1, c, **kw))
        self.register_buffer("n_s", torch.zeros(b, dtype=torch.int64))
        self.register_buffer("quiet", torch.zeros(b, dtype=torch.int64))
        self.register_buffer("n_updates", torch.zeros(b, dtype=torch.int64))
        # the decay factor and 1 in the weights' dtype (m * 1 is m): constants, not state
        self.register_buffer("_decay", torch.tensor(self.decay, dtype=dtype), persistent=False)
        self.register_buffer("_one", torch.tensor(1.0, dtype=dtype), persistent=False)
        self.reset_parameters()

    # ------------------------------------------------------------------ setup
    def extra_repr(self) -> str:
        return (f"batch_size={self.batch_size}, n_cs={self.n_cs}, window={self.window}, "
                f"c_collision={self.c_collision:g}, c_target={self.c_target:g}, "
                f"init_range={self.init_range:g}, decay={self.decay:g}, "
                f"quiet_before_decay={self.quiet_before_decay}, dt={self.dt:g}, "
                f"include_us_reading={self.include_us_reading}, appetitive={self.appetitive}")

    @no_grad
    def reset_parameters(self, generator: torch.Generator | None = None,
                         uniform: torch.Tensor | None = None) -> None:
        """Draw the weights ``m`` uniform in ``[-init_range, init_range]`` (§2.3).

        ``uniform`` (B, C): values in [0, 1) drawn by the caller (e.g. one generator per
        robot, so a robot's weights do not depend on the batch it runs in); else they are
        drawn from ``generator``; with neither, from a fresh generator seeded 0 (deterministic;
        the global RNG is never used). Histories are left alone (see :meth:`reset_state`).
        """
        shape = (self.batch_size, self.n_cs)
        uniform = uniform_draws(shape, generator, uniform)
        u = uniform.to(device=self.m.device, dtype=self.m.dtype)
        self.m.copy_(self.init_range * (2 * u - 1))

    @no_grad
    def reset_state(self, mask: torch.Tensor | None = None) -> None:
        """Forget the reading and S history and the quiet count (weights kept).

        ``mask`` (B,) bool selects robots (default all), e.g. a robot placed anew: its next
        :meth:`observe` gives S = 0 again.
        """
        mask = self._mask(mask, "mask")
        self.has_prev.masked_fill_(mask, False)
        self.y_prev.masked_fill_(mask[:, None], 0)
        self.s_hist.masked_fill_(mask[:, None, None], 0)
        self.n_s.masked_fill_(mask, 0)
        self.quiet.masked_fill_(mask, 0)

    @no_grad
    def prune(self, pruned: torch.Tensor) -> None:
        """Set the weights of the pruned CSs ``pruned`` (B, C) bool to 0, and forget their
        last reading and S history. A pruned CS reads 0 from then on (``neffer.loop.Loop``),
        so its S is 0, eq. (3), and its weight stays 0 through eqs. (4)-(5) and the decay."""
        m = self._buffers["m"]
        if not (isinstance(pruned, torch.Tensor) and pruned.dtype == torch.bool
                and pruned.shape == (self.batch_size, self.n_cs)):
            raise ValueError(f"pruned must be a ({self.batch_size}, {self.n_cs}) bool tensor in "
                             f"the order of the CSs, got {getattr(pruned, 'dtype', type(pruned))} "
                             f"{tuple(getattr(pruned, 'shape', ()))}")
        pruned = pruned.to(m.device)
        m.masked_fill_(pruned, 0)
        self.y_prev.masked_fill_(pruned, 0)
        self.s_hist.masked_fill_(pruned[:, None], 0)

    # ------------------------------------------------------------------ helpers
    # The buffers are read through ``self._buffers`` in the per-iteration methods: ``self.m``
    # goes through ``nn.Module.__getattr__``, which costs more than many of the small ops here.
    def _mask(self, mask: torch.Tensor | None, name: str) -> torch.Tensor:
        device = self._buffers["m"].device
        if mask is None:
            return torch.ones(self.batch_size, dtype=torch.bool, device=device)
        if not (isinstance(mask, torch.Tensor) and mask.device == device):
            mask = torch.as_tensor(mask, device=device)
        if mask.shape != (self.batch_size,):
            raise ValueError(f"{name} must have shape ({self.batch_size},), "
                             f"got {tuple(mask.shape)}")
        return mask if mask.dtype == torch.bool else mask.to(torch.bool)

    def _cs(self, y: torch.Tensor, name: str = "y") -> torch.Tensor:
        m = self._buffers["m"]
        if not (isinstance(y, torch.Tensor) and y.dtype == m.dtype and y.device == m.device):
            y = torch.as_tensor(y, device=m.device, dtype=m.dtype)
        if tuple(y.shape[-2:]) != (self.batch_size, self.n_cs):
            raise ValueError(f"{name} must have shape (..., {self.batch_size}, {self.n_cs}) in "
                             f"the order of the CSs ({CS_NAMES} for the paper's nine), got "
                             f"{tuple(y.shape)}")
        return y

    def _reading(self, y: torch.Tensor) -> torch.Tensor:
        """``y`` checked as one iteration's reading, (B, C)."""
        y = self._cs(y)
        if y.dim() != 2:
            raise ValueError(f"y must have shape ({self.batch_size}, {self.n_cs}), "
                             f"got {tuple(y.shape)}")
        return y

    # ------------------------------------------------------------------ the RF
    @property
    def k(self) -> torch.Tensor:
        """(B, C - 2) obstacle weights ``k_F .. k_BR`` (and the extra sensors') of eq. (2)
        (a view of ``m``)."""
        return self.m[:, :-2]

    @property
    def h(self) -> torch.Tensor:
        """(B,) target distance weight ``h`` of eq. (2) (a view of ``m``)."""
        return self.m[:, -2]

    @property
    def p(self) -> torch.Tensor:
        """(B,) target orientation weight ``p`` of eq. (2) (a view of ``m``)."""
        return self.m[:, -1]

    def value(self, y: torch.Tensor) -> torch.Tensor:
        """Eq. (2): ``RF = -sum_i k_i y_obs,i - h y_tar - p y_or = -(m * y).sum(-1)``.

        ``y`` (B, C) scaled CSs in [0, 1] (leading dims allowed: (..., B, C)); returns (B,)
        (or (..., B)).
        """
        return self._value(self._cs(y))

    forward = value

    def _value(self, y: torch.Tensor) -> torch.Tensor:
        return (self._buffers["m"] * y).sum(-1).neg_()

    def delta(self, y: torch.Tensor, y_prev: torch.Tensor | None = None) -> torch.Tensor:
        """Eq. (7): ``DRF = RF(y) - RF(y_prev)``, both with the *current* weights.

        The same weights on both readings make DRF measure the change of the situation, not a
        change of the weights between the two iterations. ``y``, ``y_prev`` (B, C); returns
        (B,). Without ``y_prev`` the stored previous reading is used (call before
        :meth:`observe`); robots without one get DRF = 0.
        """
        y = self._cs(y)
        # RF(y) - RF(y_prev) = sum m (y_prev - y)
        if y_prev is not None:
            return (self._buffers["m"] * (self._cs(y_prev) - y)).sum(-1)
        return self._delta(y)

    def _delta(self, y: torch.Tensor) -> torch.Tensor:
        bufs = self._buffers
        return torch.where(bufs["has_prev"], (bufs["m"] * (bufs["y_prev"] - y)).sum(-1), 0.0)

    # ------------------------------------------------------------------ learning
    @no_grad
    def observe(self, y: torch.Tensor, active: torch.Tensor | None = None) -> torch.Tensor:
        """Eq. (3): ``S(t) = (y(t) - y(t-Δt)) / Δt * max(y(t), y(t-Δt))`` per CS.

        ``y`` (B, C) the reading of this iteration, in the order of ``CS_NAMES``. A robot's
        first observation (no previous reading) gives S = 0. S is pushed into ``s_hist`` and
        ``y`` becomes ``y_prev``. ``active`` (B,) bool (default all): inactive robots keep
        their state and get S = 0. Returns S (B, C).
        """
        return self._observe(self._reading(y),
                             None if active is None else self._mask(active, "active"))

    def _observe(self, y: torch.Tensor, act: torch.Tensor | None) -> torch.Tensor:
        bufs = self._buffers
        y_prev, s_hist, has_prev = bufs["y_prev"], bufs["s_hist"], bufs["has_prev"]
        s = (y - y_prev).mul_(torch.maximum(y, y_prev))
        if self.dt != 1.0:
            s.div_(self.dt)
        if act is None:
            s.mul_(has_prev[:, None])
            s_hist.copy_(torch.cat([s[:, None], s_hist[:, :-1]], dim=1))
            y_prev.copy_(y)
            has_prev.fill_(True)
            bufs["n_s"].add_(1)
            return s
        s.mul_((has_prev & act)[:, None])
        pushed = torch.cat([s[:, None], s_hist[:, :-1]], dim=1)
        s_hist.copy_(torch.where(act[:, None, None], pushed, s_hist))
        y_prev.copy_(torch.where(act[:, None], y, y_prev))
        has_prev.logical_or_(act)
        bufs["n_s"].add_(act)
        return s

    def s_hat(self) -> torch.Tensor:
        """Eq. (4): the sum of the last ``window`` S values, (B, C).

        Default window ``S(t-1) .. S(t-window)`` (the reading after the US left out);
        ``include_us_reading``: ``S(t) .. S(t-window+1)``. Missing values count as 0.
        """
        lo = 0 if self.include_us_reading else 1
        return self.s_hist[:, lo:lo + self.window].sum(dim=1)

    @no_grad
    def learn(self, collision: torch.Tensor, found: torch.Tensor,
              active: torch.Tensor | None = None) -> torch.Tensor:
        """Eqs. (4)-(6) and the decay, for one iteration (after :meth:`observe`).

        ``collision`` (B,) bool: an aversive US (any contact sensor); ``found`` (B,) bool: an
        appetitive US (target found). For the ``active`` robots (B,) bool, default all:

        * a US: ``m += c * S_hat`` (eqs. (4)-(5)) with ``c`` = ``c_collision`` on a collision,
          ``c_target`` on a find, their sum when both happen in the same iteration (eq. (6):
          each US drives the learning once); ``n_updates += 1``; ``quiet = 0``;
        * no US: ``quiet += 1``, and if ``quiet > quiet_before_decay``: ``m *= decay``.

        Inactive robots do not change (frozen evaluation). Returns (B,) bool: the robots whose
        weights a US updated.
        """
        return self._learn(self._mask(collision, "collision"), self._mask(found, "found"),
                           self._mask(active, "active"))

    def _learn(self, col: torch.Tensor, fnd: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        bufs = self._buffers
        m, quiet = bufs["m"], bufs["quiet"]
        us = col | fnd
        upd = us & act
        quiet.add_(act)
        if bool(upd.any()):
            c = col.to(m.dtype) * self.c_collision + fnd.to(m.dtype) * self.c_target
            m.addcmul_(torch.where(upd, c, 0.0)[:, None], self.s_hat())
            quiet.masked_fill_(upd, 0)
            bufs["n_updates"].add_(upd)
        # a robot just updated has quiet = 0, so it never decays in the same iteration
        decays = (quiet > self.quiet_before_decay) & act
        m.mul_(torch.where(decays, bufs["_decay"], bufs["_one"])[:, None])
        return upd

    # ------------------------------------------------------------------ one iteration
    @no_grad
    def step(self, y: torch.Tensor, collision: torch.Tensor, found: torch.Tensor,
             active: torch.Tensor | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One iteration of the loop: ``rf = value(y)``, ``drf = delta(y)``, ``observe(y)``
        and ``learn(collision, found, active)``, in that order.

        ``y`` (B, C) this iteration's reading; ``collision``, ``found`` (B,) bool its USs;
        ``active`` (B,) bool, default all: the robots that learn (every robot observes).
        Returns ``(rf (B,), drf (B,), updated (B,) bool)``.
        """
        y = self._reading(y)
        col, fnd = self._mask(collision, "collision"), self._mask(found, "found")
        act = self._mask(active, "active")
        rf, drf = self._value(y), self._delta(y)
        self._observe(y, None)
        return rf, drf, self._learn(col, fnd, act)

    # ------------------------------------------------------------------ reporting
    def weights_dict(self, i: int, names: tuple[str, ...] | None = None) -> dict[str, float]:
        """Robot ``i``'s weights by name: ``names`` (default :data:`WEIGHT_NAMES`, ``F FL FR
        L R BL BR target_distance target_orientation``: ``k_F .. k_BR``, ``h``, ``p``; for
        other sensors ``WorldConfig.rf_keys``)."""
        names = WEIGHT_NAMES if names is None else tuple(names)
        if len(names) != self.n_cs:
            raise ValueError(f"weights_dict: {len(names)} names for {self.n_cs} weights; pass "
                             f"the robot's names (WorldConfig.rf_keys)")
        row = self.m[i].detach().cpu().tolist()
        return dict(zip(names, row, strict=True))
