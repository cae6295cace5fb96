"""Compiled choice step of the loop on CPU (numba): reflexes, then the motor map, for B robots.

The choice of an iteration (``neffer.loop``, step 4) is the reflex decision
(``_reflex_kernel.decide``), the motor map's action for the robots that sensed no US and have
it on (``_motor_map_kernel``'s ``act``), and the selection of one action per robot. At one
robot the glue between the two compiled calls (the US test, the feature copy, the noise and
action selections, a dozen array operations) costs more than both calls; ``choose`` runs
the two blocks' own compiled code and that glue in one call, so the actions, US codes and
winners are those of the two calls, bit for bit.

Private: ``Loop`` picks it where both blocks run their compiled code (``Loop._choose``).
"""

from __future__ import annotations

import numba
import numpy as np

from neffer._motor_map_kernel import _act4, _act8, _act_n
from neffer._reflex_kernel import decide
from neffer.reflexes import US_NONE


@numba.njit(cache=True)
def choose(contact: np.ndarray, prox: np.ndarray, target_distance: np.ndarray,
           target_orientation: np.ndarray, reflex: tuple, use_mm: np.ndarray,
           explore_mm: np.ndarray, noise: np.ndarray, feature: np.ndarray, width: int,
           mm: tuple, action: np.ndarray, us: np.ndarray, winner: np.ndarray,
           used_mm: np.ndarray, v: np.ndarray) -> bool:  # pragma: no cover - compiled
    """The choice of B robots; returns whether any robot acted by the motor map.

    - Reflexes: ``decide`` of the readings (``contact`` (B, 7) bool, ``prox`` (B,) bool,
      the target distance and orientation (B,)) with ``reflex`` = ``Reflexes._operands``
      (the escape-turn noise and the tables), into ``action`` (B, 2) and ``us`` (B,).
    - ``used_mm`` (B,) = ``use_mm`` (B,) and no US sensed.
    - Where any robot has it, the motor map for every robot, as ``MotorMap._act_arrays``
      runs it: its input ``v`` (B, width) float64 = the leading ``width`` columns of
      ``feature`` (B, >= width); its uniforms ``noise[:, 1:3]`` where ``explore_mm`` (B,)
      (``noise`` (B, 3), or empty for none), else 0.5 (xi = 0, the greedy action); its
      action and winner by ``act`` on ``mm`` = ``MotorMap._act_operands``. The ``used_mm``
      robots take that action and winner.

    ``winner`` (B,) is -1 where the motor map did not act."""
    turn_noise, bits, us_table, action_table, params = reflex
    decide(contact, prox, target_distance, target_orientation, turn_noise, bits, us_table,
           action_table, params, action, us)
    b = us.shape[0]
    any_mm = False
    for i in range(b):
        used_mm[i] = use_mm[i] and us[i] == US_NONE
        any_mm = any_mm or used_mm[i]
        winner[i] = -1
    if not any_mm:
        return False
    w_in, w_out, amp, low, high, lanes = mm
    xi = np.full((b, 2), 0.5)
    for i in range(b):
        for j in range(width):
            v[i, j] = feature[i, j]
        if noise.shape[0] and explore_mm[i]:
            xi[i, 0], xi[i, 1] = noise[i, 1], noise[i, 2]
    u, s = np.empty((b, 2)), np.empty(b, np.int64)
    if lanes == 4:
        _act4(v, w_in, w_out, amp, xi, True, low, high, lanes, u, s)
    elif lanes == 8:
        _act8(v, w_in, w_out, amp, xi, True, low, high, lanes, u, s)
    else:
        _act_n(v, w_in, w_out, amp, xi, True, low, high, lanes, u, s)
    for i in range(b):
        if used_mm[i]:
            action[i, 0], action[i, 1] = u[i, 0], u[i, 1]
            winner[i] = s[i]
    return True
