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

Readings may be single (contact (7,), scalars) or batched (leading dims); the decision is one
batch of tensor operations (CPU or CUDA), with no loop over robots.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import torch

from neffer._checks import check_float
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
        check_float("Reflexes", "approach_gain", self.approach_gain, 0, 10, lo_open=True)
        check_float("Reflexes", "approach_max_turn", self.approach_max_turn, 0, 180, lo_open=True)
        check_float("Reflexes", "approach_forward", self.approach_forward, 0, 100)
        check_float("Reflexes", "approach_align", self.approach_align, 0, 180)
        check_float("Reflexes", "explore_forward", self.explore_forward, 0, 100)
        check_float("Reflexes", "turn_noise", self.turn_noise, 0, 180)
        # The case table: a robot's case is its contact sensors as bits 1..7 (OBSTACLE_SENSORS
        # order) and the proximity sensor as bit 0; per case, the US code and the action (the
        # first fired sensor in priority order escapes, else approach (its action is computed
        # per call), else explore).
        n = len(OBSTACLE_SENSORS)
        order = [OBSTACLE_SENSORS.index(name) for name in self.priority]
        codes, actions = [], []
        for case in range(2 << n):
            fired = [k for k in order if case >> (k + 1) & 1]
            if fired:
                codes.append(fired[0])
                actions.append(esc[OBSTACLE_SENSORS[fired[0]]])
            elif case & 1:
                codes.append(US_PROXIMITY)
                actions.append((0.0, 0.0))
            else:
                codes.append(US_NONE)
                actions.append((0.0, self.explore_forward))
        # the escape-turn noise amplitude of each case (only escapes, a contact bit set)
        spread = [self.turn_noise if case > 1 else 0.0 for case in range(2 << n)]
        object.__setattr__(self, "_tables", _Tables(
            bits=torch.tensor([2 << k for k in range(n)]),
            us=torch.tensor(codes, dtype=torch.int64),
            action=torch.tensor(actions, dtype=torch.float64),
            spread=torch.tensor(spread, dtype=torch.float64)))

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
        ``contact`` (..., 7) bool, ``target_proximity`` (...) bool, ``target_distance`` (...)
        and ``target_orientation`` (...)) to the reflex action (..., 2) float64 and the US
        code (...) int64, on the reading's device.

        The escape-turn noise (``turn_noise > 0``) comes from ``noise`` (...) uniform in
        [0, 1) when given (the loop draws it from one stream per robot, so that a robot's
        run does not depend on the batch it runs in), else from ``generator``."""
        # as_tensor on a tensor costs a dispatch: the loop passes tensors every iteration
        contact = _tensor(reading.contact)
        if contact.shape[-1:] != (len(OBSTACLE_SENSORS),) or contact.dtype != torch.bool:
            raise ValueError(f"Reflexes: contact must be a bool tensor of shape (..., "
                             f"{len(OBSTACLE_SENSORS)}), got {contact.dtype} "
                             f"{tuple(contact.shape)}")
        batch = contact.shape[:-1]
        prox = _tensor(reading.target_proximity, contact.device)
        if prox.shape != batch:
            raise ValueError(f"Reflexes: target_proximity must have the batch shape "
                             f"{tuple(batch)} of contact, got {tuple(prox.shape)}")
        if self.turn_noise > 0:
            if noise is None:
                if generator is None:
                    raise ValueError("Reflexes.turn_noise > 0 needs a torch.Generator (or "
                                     "noise values) for reproducible noise")
                noise = torch.rand(batch, generator=generator, dtype=torch.float64)
            noise = _tensor(noise, contact.device)
            if noise.shape != batch:
                raise ValueError(f"Reflexes: noise must have the batch shape {tuple(batch)} "
                                 f"of the reading, got {tuple(noise.shape)}")
        t = self._tables.on(contact.device)
        # as a (B,) batch: a case tensor of one dimension indexes the tables by a copy
        flat = len(batch) == 1
        if not flat:
            contact, prox = contact.reshape(-1, len(OBSTACLE_SENSORS)), prox.reshape(-1)
            noise = None if noise is None else noise.reshape(-1)
        case = (contact * t.bits).sum(-1).add_(prox)
        # index_select: a tensor index costs several times as much at these sizes
        us = t.us.index_select(0, case)
        action = t.action.index_select(0, case)
        if self.turn_noise > 0:
            action[:, 0].addcmul_(t.spread.index_select(0, case), noise.mul(2).sub_(1))
        if bool(prox.any()):
            # approach: turn toward the target, drive once it is roughly ahead
            t_dist = torch.as_tensor(reading.target_distance, device=contact.device)
            t_or = torch.as_tensor(reading.target_orientation, device=contact.device)
            t_or = t_or.reshape(-1).to(torch.float64)
            turn, aligned = steer(t_or, self.approach_gain, self.approach_max_turn,
                                  self.approach_align)
            fwd = torch.where(aligned, t_dist.reshape(-1).to(torch.float64).clamp(
                max=self.approach_forward), 0.0)
            action = torch.where((us == US_PROXIMITY)[:, None],
                                 torch.stack([turn, fwd], dim=-1), action)
        if flat:
            return ReflexAction(action=action, us=us)
        return ReflexAction(action=action.view(*batch, 2), us=us.view(batch))


def steer(orientation: torch.Tensor, gain: float, max_turn: float, align: float
          ) -> tuple[torch.Tensor, torch.Tensor]:
    """The turn toward a target at ``orientation`` (B,) degrees (positive: to the left),
    ``clip(gain * orientation, +-max_turn)``, and (B,) bool: whether the target is then within
    ``align`` degrees of the heading (the approach reflex and the designed controller steer
    so)."""
    turn = (gain * orientation).clamp(-max_turn, max_turn)
    return turn, (orientation - turn).abs() <= align


def _tensor(x: Any, device: torch.device | None = None) -> torch.Tensor:
    """``torch.as_tensor(x, device=device)``, with no dispatch where ``x`` is a tensor there."""
    if isinstance(x, torch.Tensor) and (device is None or x.device == device):
        return x
    return torch.as_tensor(x, device=device)


@dataclass(frozen=True)
class _Tables:
    """The case table of :class:`Reflexes` as tensors: ``bits`` (7,) int64 of the contact
    sensors, and per case ``us`` (256,) int64, ``action`` (256, 2) float64 and ``spread``
    (256,) float64, the escape-turn noise amplitude (on the CPU; :meth:`on` gives a copy on
    another device, made once)."""

    bits: torch.Tensor
    us: torch.Tensor
    action: torch.Tensor
    spread: torch.Tensor
    moved: dict = field(default_factory=dict)

    def on(self, device: torch.device) -> _Tables:
        if device.type == "cpu":
            return self
        hit = self.moved.get(device)
        if hit is None:
            with torch.inference_mode(False):
                hit = self.moved[device] = _Tables(*(x.to(device) for x in
                                                     (self.bits, self.us, self.action,
                                                      self.spread)))
        return hit
