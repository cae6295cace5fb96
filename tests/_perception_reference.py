"""Plain references the compiled settle loop (``neffer.perception._kernel``) is tested against."""

from __future__ import annotations

import numpy as np


def dense_rk3(x: np.ndarray, mt: np.ndarray, z: np.ndarray, dt: float, n: int) -> np.ndarray:
    """n Shu-Osher SSP-RK3 steps of the flattened RD-CNN field ``f(x) = -x + clip(x) @ MT + z``
    for (b, D) states, with the dense (D, D) operator ``mt`` and the (D,) bias per cell ``z``,
    in float64: ``u1 = E(x)``, ``u2 = 3/4 x + 1/4 E(u1)``, ``x' = 1/3 x + 2/3 E(u2)``,
    ``E(u) = u + dt f(u)``."""
    x, mt, z = (np.asarray(a, np.float64) for a in (x, mt, z))

    def euler(u: np.ndarray) -> np.ndarray:
        return u + dt * (-u + np.clip(u, -1.0, 1.0) @ mt + z)

    for _ in range(n):
        u = 0.75 * x + 0.25 * euler(euler(x))
        x = x / 3.0 + (2.0 / 3.0) * euler(u)
    return x
