"""The unconditioned responses (URs) of paper §2.3: escape, approach, explore.

Phase 1 of the protocol runs on these alone; in phase 2 they still override the motor map
whenever an unconditioned stimulus (US) is sensed. Priority, first match wins:

1. **escape** (aversive US: a contact sensor fired). Each contact sensor has its own action
   ``(turn_deg, forward_px)`` (§2.3: "different according to which contact sensor has revealed
   the collision"). Since an action turns first and then moves, every default turns the robot
   so that the following move carries it away from the touched place: hit in front, turn
   around and drive off; hit on a front corner, turn 90 degrees away and drive; hit on a side,
   veer 45 degrees away; hit on a back corner, veer 20 degrees away and drive forward. If
   several sensors fire, the first in ``priority`` order decides.
2. **approach** (appetitive US: the proximity sensor sees a target). Turn toward it,
   ``turn = clip(approach_gain * orientation, ±approach_max_turn)``, and drive
   ``approach_forward`` (at most the target distance) if the target is then within
   ``approach_align`` degrees of the new heading, else stay in place.
3. **explore** (no US): drive straight on, ``(0, explore_forward)`` (§2.3: "only a forward
   movement").

``turn_noise`` (degrees, default 0) adds uniform noise in ``[-turn_noise, turn_noise]`` to the
escape turn, from a caller-given ``torch.Generator``, to break the loops a deterministic rebound
can fall into in tight corners.

Readings may be single (contact (7,), scalars) or batched (leading dims). The decision is one
compiled call for the whole batch (``neffer._reflex_kernel``, the bits of the numpy array code
it replaces: the robot loop calls the reflexes every iteration, where a dozen small array ops
cost more than the arithmetic); the loop calls it on arrays (``Reflexes._decide``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import torch

from neffer._reflex_kernel import decide
from neffer.sensing import OBSTACLE_SENSORS

US_NONE = -1
"""``us`` code: no US sensed (the explore action)."""
US_PROXIMITY = len(OBSTACLE_SENSORS)
"""``us`` code: the target proximity sensor fired (the approach action). Codes 0..6 are the
contact sensors, in the order of ``OBSTACLE_SENSORS``."""

_DEFAULT_ESCAPE: dict[str, tuple[float, float]] = {
    "F": (180.0, 6.0),
    "FL": (-90.0, 6.0),
    "FR": (90.0, 6.0),
    "L": (-45.0, 6.0),
    "R": (45.0, 6.0),
    "BL": (-20.0, 8.0),
    "BR": (20.0, 8.0),
}


@dataclass(frozen=True)
class ReflexAction:
    """An action chosen by the reflexes and the US that chose it.

    ``action`` (..., 2) as (turn_deg, forward_px); ``us`` (...) int64: :data:`US_NONE` (explore),
    0..6 (escape for that contact sensor) or :data:`US_PROXIMITY` (approach).
    """

    action: torch.Tensor
    us: torch.Tensor

    def __iter__(self):  # allows ``action, us = reflexes(reading)``
        yield self.action
        yield self.us

    @property
    def escape(self) -> torch.Tensor:
        """(...) bool: an aversive US (contact) chose the action."""
        return (self.us >= 0) & (self.us < US_PROXIMITY)

    @property
    def approach(self) -> torch.Tensor:
        """(...) bool: the appetitive US (target proximity) chose the action."""
        return self.us == US_PROXIMITY

    @property
    def explore(self) -> torch.Tensor:
        """(...) bool: no US; the explorative forward move."""
        return self.us == US_NONE


def _check(name: str, value: Any, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        raise ValueError(f"Reflexes.{name} must be a number in {'(' if lo_open else '['}{lo:g}, "
                         f"{hi:g}], got {value!r}")


def _array(x: Any, dtype: Any) -> np.ndarray:
    """``x`` (a CPU tensor, array or number) as a numpy array of ``dtype`` (None: its own),
    without a copy where it already is one."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def _turn_noise(noise: torch.Tensor | None, generator: torch.Generator | None,
                batch: torch.Size) -> torch.Tensor:
    """The escape-turn noise values (batch shape, uniform in [0, 1)): the given ones, checked,
    or drawn from ``generator``."""
    if noise is None:
        if generator is None:
            raise ValueError("Reflexes.turn_noise > 0 needs a torch.Generator (or noise "
                             "values) for reproducible noise")
        return torch.rand(batch, generator=generator, dtype=torch.float64)
    if tuple(noise.shape) != tuple(batch):
        raise ValueError(f"noise must have the batch shape {tuple(batch)} of the reading, "
                         f"got {tuple(noise.shape)}")
    return noise


@dataclass(frozen=True)
class Reflexes:
    """The UR rules and their parameters (defaults: ``conf/reflexes/default.yaml``).

    ``escape`` maps each contact sensor name to its ``(turn_deg, forward_px)``; missing names
    take the defaults above. Calling ``reflexes(reading)`` returns a :class:`ReflexAction`.
    """

    escape: Mapping[str, tuple[float, float]] = field(
        default_factory=lambda: dict(_DEFAULT_ESCAPE))
    """Escape action per contact sensor."""
    priority: tuple[str, ...] = OBSTACLE_SENSORS
    """Which escape wins when several contact sensors fire (first listed first)."""
    approach_gain: float = 1.0
    """Turn = gain x target orientation (before clipping)."""
    approach_max_turn: float = 90.0
    """Largest approach turn (degrees)."""
    approach_forward: float = 8.0
    """Approach step (pixels), capped at the target distance."""
    approach_align: float = 45.0
    """Drive only if the target is this close to the new heading (degrees)."""
    explore_forward: float = 8.0
    """The explorative forward step (pixels)."""
    turn_noise: float = 0.0
    """Uniform noise on escape turns, +-degrees (needs a generator when > 0)."""

    def __post_init__(self) -> None:
        esc = dict(_DEFAULT_ESCAPE)
        given = dict(self.escape)
        unknown = set(given) - set(OBSTACLE_SENSORS)
        if unknown:
            raise ValueError(f"Reflexes.escape: unknown sensors {sorted(unknown)}; "
                             f"expected names from {OBSTACLE_SENSORS}")
        for name, act in given.items():
            try:
                turn, fwd = (float(a) for a in act)
            except (TypeError, ValueError):
                raise ValueError(f"Reflexes.escape[{name!r}] must be (turn_deg, forward_px), "
                                 f"got {act!r}") from None
            if not (math.isfinite(turn) and math.isfinite(fwd)):
                raise ValueError(f"Reflexes.escape[{name!r}] must be finite, got {act!r}")
            esc[name] = (turn, fwd)
        object.__setattr__(self, "escape", esc)
        prio = tuple(self.priority)
        if sorted(prio) != sorted(OBSTACLE_SENSORS):
            raise ValueError(f"Reflexes.priority must list each of {OBSTACLE_SENSORS} once, "
                             f"got {list(prio)}")
        object.__setattr__(self, "priority", prio)
        _check("approach_gain", self.approach_gain, 0, 10, lo_open=True)
        _check("approach_max_turn", self.approach_max_turn, 0, 180, lo_open=True)
        _check("approach_forward", self.approach_forward, 0, 100)
        _check("approach_align", self.approach_align, 0, 180)
        _check("explore_forward", self.explore_forward, 0, 100)
        _check("turn_noise", self.turn_noise, 0, 180)
        # constant tensors of __call__, built once: it runs every iteration of the robot loop.
        # A robot's case is its contact sensors as bits 1..7 (OBSTACLE_SENSORS order) and the
        # proximity sensor as bit 0; per case, the US code and the action (the first fired
        # sensor in priority order escapes, else approach (filled in per call), else explore).
        n = len(OBSTACLE_SENSORS)
        object.__setattr__(self, "_bits", np.array([2 << k for k in range(n)]))
        order = [OBSTACLE_SENSORS.index(name) for name in self.priority]
        codes, actions = [], []
        for case in range(2 << n):
            fired = [k for k in order if case >> (k + 1) & 1]
            if fired:
                turn, fwd = esc[OBSTACLE_SENSORS[fired[0]]]
                # the noise is added to the turn as (noise, 0): keep the sum's + 0.0 on fwd
                codes.append(fired[0])
                actions.append((turn, fwd + 0.0 if self.turn_noise > 0 else fwd))
            elif case & 1:
                codes.append(US_PROXIMITY)
                actions.append((0.0, 0.0))
            else:
                codes.append(US_NONE)
                actions.append((0.0, self.explore_forward))
        object.__setattr__(self, "_us_table", np.array(codes, dtype=np.int64))
        object.__setattr__(self, "_action_table", np.array(actions, dtype=np.float64))
        object.__setattr__(self, "_no_noise", np.zeros(0))
        object.__setattr__(self, "_params", np.array(
            [self.turn_noise, self.approach_gain, self.approach_max_turn, self.approach_forward,
             self.approach_align], dtype=np.float64))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> Reflexes:
        """Build from keyword arguments (e.g. ``**cfg.reflexes``); unknown keys raise."""
        known = {f.name for f in fields(cls)}
        unknown = set(kwargs) - known
        if unknown:
            raise ValueError(f"unknown Reflexes fields {sorted(unknown)}; known: {sorted(known)}")
        try:
            from omegaconf import DictConfig, ListConfig, OmegaConf

            kwargs = {k: OmegaConf.to_container(v) if isinstance(v, (DictConfig, ListConfig))
                      else v for k, v in kwargs.items()}
        except ImportError:  # pragma: no cover
            pass
        return cls(**kwargs)

    def escape_table(self) -> torch.Tensor:
        """(7, 2) escape actions in the order of ``OBSTACLE_SENSORS``, float64."""
        return torch.tensor([self.escape[n] for n in OBSTACLE_SENSORS], dtype=torch.float64)

    def __call__(self, reading: Any, generator: torch.Generator | None = None,
                 noise: torch.Tensor | None = None) -> ReflexAction:
        """Map a reading (single or batched :class:`neffer.world.Reading`, or anything with
        ``contact`` (..., 7), ``target_proximity`` (...), ``target_distance`` (...) and
        ``target_orientation`` (...)) to the reflex action (..., 2) float64 and the US code.

        The escape-turn noise (``turn_noise > 0``) comes from ``noise`` (...) uniform in [0, 1)
        when given (the agent loop draws it from one generator per robot, so that a robot's
        run does not depend on the batch it runs in), else from ``generator``."""
        contact = _array(reading.contact, np.bool_)
        prox = _array(reading.target_proximity, np.bool_)
        batch = contact.shape[:-1]
        if contact.shape[-1:] != (len(OBSTACLE_SENSORS),):
            raise ValueError(f"contact must have shape (..., {len(OBSTACLE_SENSORS)}), "
                             f"got {tuple(contact.shape)}")
        if self.turn_noise > 0:
            noise = _array(_turn_noise(noise, generator, torch.Size(batch)), None).reshape(-1)
        else:
            noise = None
        action, us = self._decide(contact.reshape(-1, len(OBSTACLE_SENSORS)),
                                  prox.reshape(-1),
                                  _array(reading.target_distance, None).reshape(-1),
                                  _array(reading.target_orientation, None).reshape(-1), noise)
        return ReflexAction(action=torch.from_numpy(action.reshape(*batch, 2)),
                            us=torch.from_numpy(us.reshape(batch)))

    def _decide(self, contact: np.ndarray, prox: np.ndarray, target_distance: np.ndarray,
                target_orientation: np.ndarray, noise: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` on arrays, unchecked (the loop calls it every iteration):
        ``contact`` (B, 7) bool, ``prox`` (B,) bool, the target distance and orientation
        (B,) float arrays (read only where a target is in proximity), ``noise`` (B,) in
        [0, 1) or None (no turn noise). Returns (action (B, 2) float64, us (B,) int64).

        With float64 noise (or none) the compiled decision (``neffer._reflex_kernel``) does
        it robot by robot, with the arithmetic of :meth:`_decide_numpy`; other noise dtypes
        keep theirs in the array code."""
        operands = self._operands(noise)
        if operands is not None:
            b = contact.shape[0]
            action, us = np.empty((b, 2)), np.empty(b, np.int64)
            decide(contact, prox, target_distance, target_orientation, *operands, action, us)
            return action, us
        return self._decide_numpy(contact, prox, target_distance, target_orientation, noise)

    def _operands(self, noise: np.ndarray | None) -> tuple[np.ndarray, ...] | None:
        """What the compiled decision takes after the readings: (noise, or an empty array
        for none; the case bits; the US codes and actions of the cases; the approach
        parameters), or None where it does not run (noise of another dtype than float64)."""
        if noise is not None and noise.dtype != np.float64:
            return None
        return (self._no_noise if noise is None else noise, self._bits, self._us_table,
                self._action_table, self._params)

    def _decide_numpy(self, contact: np.ndarray, prox: np.ndarray, target_distance: Any,
                      target_orientation: Any, noise: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_decide` in numpy array code (for noise of another dtype than float64,
        whose arithmetic stays in it, and the reference of the compiled decision).

        The case of each robot, (contact bits, proximity bit), picks its US code and its
        action from the tables built in __post_init__: the first fired sensor's escape, the
        explore move, or (approach) a placeholder replaced below."""
        case = (contact * self._bits).sum(-1) + prox
        us = self._us_table[case]
        action = self._action_table[case]
        if noise is not None:
            # only the escape cases (a contact bit set: case > 1) take the noise
            escape = case > 1
            if escape.any():
                action[:, 0] += np.where(escape, (2 * noise - 1) * self.turn_noise, 0.0)
        # approach: turn toward the target, drive once it is roughly ahead (only the approach
        # cases keep these values, and they have a target in proximity)
        if prox.any():
            t_dist = _array(target_distance, np.float64).reshape(-1)
            t_or = _array(target_orientation, np.float64).reshape(-1)
            turn = np.minimum(np.maximum(self.approach_gain * t_or, -self.approach_max_turn),
                              self.approach_max_turn)
            aligned = np.abs(t_or - turn) <= self.approach_align
            fwd = np.where(aligned, np.minimum(t_dist, self.approach_forward), 0.0)
            action = np.where((us == US_PROXIMITY)[:, None], np.stack([turn, fwd], axis=-1),
                              action)
        return action, us
