"""Compiled iteration of the reward function on CPU (numba): eqs. (2), (3)-(6), (7) in one call.

Every iteration the loop needs RF(t) (eq. (2)), DRF(t) (eq. (7)), the sensitivity S (eq. (3))
and, on a US, the learning step (eqs. (4)-(6)) or, without one, the decay. On nine numbers per
robot these are ~25 eager tensor ops of ~1-2 us dispatch each and next to no arithmetic, so
``RewardFunction.step`` runs them here, in place on the buffers, when they are CPU float64.
The arithmetic is that of ``RewardFunction.value``/``delta``/``observe``/``learn`` in the same
order per element; sums over the nine CSs and over the window run in ascending index, which
torch's vectorised reductions need not do, so the two paths agree to rounding, not bit for
bit (each is reproducible on its own).

Private: ``RewardFunction.step`` picks it.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def reward_step(m: np.ndarray, y_prev: np.ndarray, has_prev: np.ndarray, s_hist: np.ndarray,
                n_s: np.ndarray, quiet: np.ndarray, n_updates: np.ndarray, y: np.ndarray,
                collision: np.ndarray, found: np.ndarray, active: np.ndarray, lo: int,
                window: int, dt: float, c_collision: float, c_target: float,
                quiet_before_decay: int, decay: float, rf: np.ndarray, drf: np.ndarray,
                updated: np.ndarray) -> None:
    """One iteration of ``B`` robots, buffers updated in place.

    ``m``, ``y_prev`` (B, 9); ``has_prev`` (B,) bool; ``s_hist`` (B, window + 1, 9);
    ``n_s``, ``quiet``, ``n_updates`` (B,) int64; ``y`` (B, 9) this reading;
    ``collision``, ``found``, ``active`` (B,) bool; ``lo`` the first S of the eq. (4) window
    (0 or 1). Out: ``rf``, ``drf`` (B,) float64, ``updated`` (B,) bool.
    """
    n_b, n_cs = y.shape
    depth = s_hist.shape[1]
    for b in range(n_b):
        # eqs. (2) and (7), with the weights before this iteration's update
        my = 0.0
        myp = 0.0
        for i in range(n_cs):
            my += m[b, i] * y[b, i]
            myp += m[b, i] * y_prev[b, i]
        rf[b] = -my
        drf[b] = myp - my if has_prev[b] else 0.0
        # eq. (3): every robot observes; S = 0 on a robot's first reading
        for k in range(depth - 1, 0, -1):
            for i in range(n_cs):
                s_hist[b, k, i] = s_hist[b, k - 1, i]
        for i in range(n_cs):
            s = 0.0
            if has_prev[b]:
                s = y[b, i] - y_prev[b, i]
                if dt != 1.0:
                    s = s / dt
                s = s * max(y[b, i], y_prev[b, i])
            s_hist[b, 0, i] = s
            y_prev[b, i] = y[b, i]
        has_prev[b] = True
        n_s[b] += 1
        # eqs. (4)-(6) on a US, else the quiet count and the decay
        updated[b] = False
        if not active[b]:
            continue
        if collision[b] or found[b]:
            c = (c_collision if collision[b] else 0.0) + (c_target if found[b] else 0.0)
            for i in range(n_cs):
                s_hat = 0.0
                for k in range(lo, lo + window):
                    s_hat += s_hist[b, k, i]
                m[b, i] = m[b, i] + c * s_hat
            quiet[b] = 0
            n_updates[b] += 1
            updated[b] = True
        else:
            quiet[b] += 1
            if quiet[b] > quiet_before_decay:
                for i in range(n_cs):
                    m[b, i] = m[b, i] * decay
