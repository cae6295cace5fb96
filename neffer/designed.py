"""A hand-designed navigator: the controller a roboticist would write from the same sensors,
the ceiling that says how close learning gets to what a designer could do. It learns nothing.

Where no US is sensed (the reflexes keep the USs, as for the learner), first match wins:

1. **veer**: an obstacle ahead (the F, FL or FR distance sensor) nearer than ``veer_range``
   and nearer than the target: turn ``veer_turn`` away from it (to the right when the FL
   reading is the nearer of the two front corners, to the left when FR is; for F alone, away
   from the nearer side) and move ``forward`` unless the obstacle is straight ahead (F);
2. **steer**: a target sensed: ``turn = clip(target_gain * orientation, +-max_turn)``, and move
   ``forward`` if the target is then within ``align`` degrees of the heading, else stay;
3. **explore**: on, ``(wander * xi, forward)``, ``xi`` uniform in [-1, 1) from the caller's
   noise (the loop's stream of the robot): without it the controller, which never collides,
   falls into the same loop round an arena again and again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from neffer._checks import check_float
from neffer.reflexes import steer
from neffer.sensing import OBSTACLE_SENSORS

__all__ = ["DesignedController"]

_F, _FL, _FR, _L, _R = (OBSTACLE_SENSORS.index(n) for n in ("F", "FL", "FR", "L", "R"))


@dataclass(frozen=True)
class DesignedController:
    """The hand-designed controller (module docstring); ``controller(reading)`` gives the
    action (B, 2) float64 ``(turn_deg, forward_px)`` of a batched reading."""

    veer_range: float = 30.0
    """Pixels: an obstacle ahead nearer than this is veered from."""
    veer_turn: float = 30.0
    """Degrees turned away from a near obstacle ahead."""
    target_gain: float = 1.0
    """Turn = gain x target orientation (before clipping)."""
    max_turn: float = 30.0
    """Largest turn toward a target (degrees)."""
    align: float = 45.0
    """Move toward the target only if it is then this close to the heading (degrees)."""
    forward: float = 8.0
    """Step (pixels) when exploring, veering or steering."""
    wander: float = 15.0
    """Largest random turn when exploring (degrees); 0: straight on."""

    def __post_init__(self) -> None:
        own = "DesignedController"
        check_float(own, "veer_range", self.veer_range, 0.0, lo_open=True)
        check_float(own, "veer_turn", self.veer_turn, 0.0, 180.0)
        check_float(own, "target_gain", self.target_gain, 0.0, 10.0, lo_open=True)
        check_float(own, "max_turn", self.max_turn, 0.0, 180.0, lo_open=True)
        check_float(own, "align", self.align, 0.0, 180.0)
        check_float(own, "forward", self.forward, 0.0, lo_open=True)
        check_float(own, "wander", self.wander, 0.0, 180.0)

    def __call__(self, reading: Any, noise: torch.Tensor | None = None) -> torch.Tensor:
        """The action (B, 2) float64 for a batched reading (``distance`` (B, 7) pixels,
        ``target_distance`` (B,) pixels, ``target_orientation`` (B,) degrees, ``inf`` where
        a sensor sees nothing); ``noise`` (B,) uniform in [0, 1) for the wander (None: no
        wander, straight on)."""
        dist = torch.as_tensor(reading.distance).to(torch.float64)
        if dist.dim() != 2 or dist.shape[1] != len(OBSTACLE_SENSORS):
            raise ValueError(f"DesignedController: distance must have shape (B, "
                             f"{len(OBSTACLE_SENSORS)}), got {tuple(dist.shape)}")
        t_dist = torch.as_tensor(reading.target_distance).to(torch.float64).reshape(-1)
        t_or = torch.as_tensor(reading.target_orientation).to(torch.float64).reshape(-1)
        if t_dist.shape != dist.shape[:1] or t_or.shape != dist.shape[:1]:
            raise ValueError("DesignedController: target_distance and target_orientation must "
                             f"have shape ({dist.shape[0]},)")
        ahead = dist[:, [_F, _FL, _FR]].amin(dim=1)
        seen = torch.isfinite(t_dist)
        veer = (ahead < self.veer_range) & ~(seen & (t_dist < ahead))
        # away from the nearer front corner; for F alone, away from the nearer side
        fl, fr = dist[:, _FL], dist[:, _FR]
        left_nearer = torch.where(fl == fr, dist[:, _L] < dist[:, _R], fl < fr)
        veer_turn = torch.where(left_nearer, -self.veer_turn, self.veer_turn)
        veer_fwd = torch.where(dist[:, _F] < self.veer_range, 0.0, self.forward)
        t_or = torch.where(seen, t_or, 0.0)
        turn, aligned = steer(t_or, self.target_gain, self.max_turn, self.align)
        steer_fwd = torch.where(aligned, self.forward, 0.0)
        wander = 0.0
        if noise is not None and self.wander > 0:
            noise = torch.as_tensor(noise, dtype=torch.float64).reshape(-1)
            if noise.shape != dist.shape[:1]:
                raise ValueError(f"DesignedController: noise must have shape "
                                 f"({dist.shape[0]},), got {tuple(noise.shape)}")
            wander = self.wander * (2 * noise - 1)
        turn = torch.where(veer, veer_turn, torch.where(seen, turn, wander))
        fwd = torch.where(veer, veer_fwd, torch.where(seen, steer_fwd, self.forward))
        return torch.stack([turn, fwd], dim=-1)
