"""The argument checks every block uses (each raises ``ValueError`` naming ``Owner.argument``
and its allowed range or values), the learners' initial random draws, and ``no_grad``, the
learners' decorator that costs nothing where gradients are already off."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from numbers import Integral, Real
from typing import Any, TypeVar

import numpy as np
import torch

FLOAT_DTYPES = (torch.float16, torch.bfloat16, torch.float32, torch.float64)

_F = TypeVar("_F", bound=Callable[..., Any])


def no_grad(fn: _F) -> _F:
    """``torch.no_grad()`` as a decorator that enters no context when gradients are already
    off (the loop's learners run every iteration inside ``torch.inference_mode()``, where the
    context of ``@torch.no_grad()`` costs more than some of the rules it wraps)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if not torch.is_grad_enabled():
            return fn(*args, **kwargs)
        with torch.no_grad():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def bound(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    def fmt(x: float) -> str:
        return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"

    return f"{'(' if lo_open or lo == -math.inf else '['}{fmt(lo)}, {fmt(hi)}" \
           f"{')' if hi_open or hi == math.inf else ']'}"


def check_int(owner: str, name: str, value: Any, lo: int, hi: float = math.inf) -> int:
    if (isinstance(value, bool) or not isinstance(value, Integral)
            or not lo <= int(value) <= hi):
        raise ValueError(f"{owner}.{name} must be an int in {bound(lo, hi, False, False)}, "
                         f"got {value!r}")
    return int(value)


def is_float(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def check_bool(owner: str, name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{owner}.{name} must be a bool (True or False), got {value!r}")
    return bool(value)


def check_one_of(owner: str, name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{owner}.{name} must be one of {allowed}, got {value!r}")
    return value


def check_float(owner: str, name: str, value: Any, lo: float = -math.inf,
                 hi: float = math.inf, lo_open: bool = False, hi_open: bool = False) -> float:
    ok = is_float(value)
    if ok:
        v = float(value)
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise ValueError(f"{owner}.{name} must be a finite float in "
                         f"{bound(lo, hi, lo_open, hi_open)}, got {value!r}")
    return float(value)


def check_pair(owner: str, name: str, value: Any, lo: float = -math.inf,
                hi: float = math.inf, lo_open: bool = False,
                what: str = "(initial, final)") -> tuple[float, float]:
    try:
        pair = tuple(value)
    except TypeError:
        pair = ()
    ok = len(pair) == 2 and all(is_float(x) for x in pair)
    if ok:
        ok = all((float(x) > lo if lo_open else float(x) >= lo) and float(x) <= hi
                 for x in pair)
    if not ok:
        raise ValueError(f"{owner}.{name} must be a pair {what} of finite floats in "
                         f"{bound(lo, hi, lo_open, False)}, got {value!r}")
    return float(pair[0]), float(pair[1])


def check_dtype(owner: str, dtype: Any) -> torch.dtype:
    if dtype not in FLOAT_DTYPES:
        raise ValueError(f"{owner}.dtype must be a floating torch.dtype (one of "
                         f"{', '.join(map(str, FLOAT_DTYPES))}), got {dtype!r}")
    return dtype


def uniform_draws(shape: tuple[int, ...], generator: torch.Generator | None,
                  uniform: torch.Tensor | None) -> torch.Tensor:
    """The uniform [0, 1) values a learner initialises its weights from: ``uniform`` as given
    (checked against ``shape``; drawn by the caller, one stream per robot), else drawn from
    ``generator``, else from a fresh generator seeded 0 (the global RNG is never used)."""
    if uniform is None:
        if generator is None:
            generator = torch.Generator().manual_seed(0)
        return torch.rand(shape, generator=generator, dtype=torch.float64,
                          device=generator.device)
    uniform = torch.as_tensor(uniform)
    if tuple(uniform.shape) != shape:
        raise ValueError(f"uniform must have shape {shape}, got {tuple(uniform.shape)}")
    return uniform
