"""Compiled decision of the reflexes on CPU (numba): the URs of paper §2.3 for B robots.

``Reflexes._decide`` is called every iteration of the loop. In numpy it is about a dozen
array calls (the case lookup, the escape noise, the approach rule), whose dispatch costs more
than the arithmetic on B x 9 numbers; this kernel does the same float64 arithmetic robot by
robot: ``+ - *``, ``min``/``max`` as ``clip`` computes them on finite numbers, ``abs`` and
comparisons, so it gives the bits of the array code.

Private: ``Reflexes._decide`` picks it (for float64 noise, or none).
"""

from __future__ import annotations

import numba
import numpy as np

from neffer.sensing import OBSTACLE_SENSORS

US_PROXIMITY = len(OBSTACLE_SENSORS)
"""The approach code (``neffer.reflexes.US_PROXIMITY``)."""


@numba.njit(cache=True)
def decide(contact: np.ndarray, prox: np.ndarray, target_distance: np.ndarray,
           target_orientation: np.ndarray, noise: np.ndarray, bits: np.ndarray,
           us_table: np.ndarray, action_table: np.ndarray, params: np.ndarray,
           action: np.ndarray, us: np.ndarray) -> None:
    """The reflex action and US code of B robots into ``action`` (B, 2) and ``us`` (B,).

    ``contact`` (B, 7) bool, ``prox`` (B,) bool, the target distance and orientation (B,)
    (read only where the proximity sensor fired), ``noise`` (B,) uniform in [0, 1), or (0,)
    for no turn noise; the tables of ``Reflexes.__post_init__``: ``bits`` (7,) of the contact
    sensors' case bits, and per case ``us_table`` and ``action_table``; ``params`` the
    ``Reflexes`` fields ``turn_noise, approach_gain, approach_max_turn, approach_forward,
    approach_align``."""
    turn_noise, gain, max_turn, forward, align = params[0], params[1], params[2], params[3], \
        params[4]
    has_noise = noise.shape[0] > 0
    for b in range(contact.shape[0]):
        case = 1 if prox[b] else 0
        for k in range(contact.shape[1]):
            if contact[b, k]:
                case += bits[k]
        code = us_table[case]
        turn, fwd = action_table[case, 0], action_table[case, 1]
        if has_noise and case > 1:  # an escape: a contact bit is set
            turn = turn + (2.0 * noise[b] - 1.0) * turn_noise
        if code == US_PROXIMITY:
            t_or = np.float64(target_orientation[b])
            turn = min(max(gain * t_or, -max_turn), max_turn)
            if abs(t_or - turn) <= align:
                fwd = min(np.float64(target_distance[b]), forward)
            else:
                fwd = 0.0
        action[b, 0], action[b, 1] = turn, fwd
        us[b] = code
