"""Compiled afferent map on CPU (numba): the CS vectors of B robots onto their RD-CNN states.

``sensing._afferent_array`` runs once per loop iteration. In numpy it is an allocation, two
reshapes and a fancy-index gather and scatter, whose dispatch costs several times the copy of
11 numbers per robot; this kernel does the copies (each a cast to the state's dtype, rounded
as numpy's ``astype`` rounds it).

Private: ``sensing._afferent_array`` picks it for float32 and float64 states.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def scatter(cs: np.ndarray, cells: np.ndarray, src: np.ndarray,
            out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[b].flat[cells[q]] = cs[b, src[q]]`` for every robot b and afferent cell q: ``cs``
    (B, 9), ``cells`` and ``src`` (Q,) int64, ``out`` (B, 2, N, N) zeros, C-contiguous."""
    flat = out.reshape(out.shape[0], -1)
    for b in range(cs.shape[0]):
        for q in range(cells.shape[0]):
            flat[b, cells[q]] = cs[b, src[q]]
