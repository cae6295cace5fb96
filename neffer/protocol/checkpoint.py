"""Checkpoints of a run (paper §3's protocol, resumable): the state saved every
``checkpoint_every`` iterations, written atomically, and the check that a resumed run has the
config of the run it continues.

A checkpoint holds tensors, plain containers and numbers only, so that it loads with
``torch.load(path, weights_only=True)`` (torch's safe loader, its default since 2.6; all but a
black-box tuner's, whose Optuna study is an object of its own): the
numpy arrays and scalars of the state (the world's, the records', the random streams') are
stored as tensors tagged with their dtype (:func:`to_safe`) and come back as they were,
bit for bit (:func:`from_safe`)."""

from __future__ import annotations

import os
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["CHECKPOINT", "Interrupted", "ResumeError", "from_safe", "load_checkpoint",
           "read_checkpoint", "save_checkpoint", "to_safe"]

CHECKPOINT = "checkpoint.pt"


class Interrupted(RuntimeError):
    """The run was interrupted (SIGINT/SIGTERM); its last checkpoint is on disk."""


class ResumeError(ValueError):
    """A run cannot be resumed: no checkpoint, or a config that differs from its own."""


_ARRAY, _SCALAR = "__numpy_array__", "__numpy_scalar__"


def _bytes(a: np.ndarray) -> torch.Tensor:
    # the raw bytes (uint8): every numpy dtype, torch's or not, comes back bit for bit
    return torch.from_numpy(np.ascontiguousarray(a).reshape(-1).view(np.uint8).copy())


_DESCEND = object()


def _walk(value: Any, leaf: Any) -> Any:
    """``value`` rebuilt with ``leaf(x)`` in place of each part ``x`` for which it does not
    return :data:`_DESCEND`; mappings, lists and tuples descended into."""
    out = leaf(value)
    if out is not _DESCEND:
        return out
    if isinstance(value, Mapping):
        return {k: _walk(v, leaf) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_walk(v, leaf) for v in value)
    return value


def _to_leaf(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError("checkpoint: an object array cannot be saved safely")
        return {_ARRAY: _bytes(value), "dtype": value.dtype.str, "shape": list(value.shape)}
    if isinstance(value, np.generic):
        return {_SCALAR: _bytes(np.asarray(value)), "dtype": value.dtype.str}
    return _DESCEND


def _from_leaf(value: Any) -> Any:
    if isinstance(value, Mapping) and _ARRAY in value:
        return value[_ARRAY].numpy().view(np.dtype(value["dtype"])).reshape(
            value["shape"]).copy()
    if isinstance(value, Mapping) and _SCALAR in value:
        return value[_SCALAR].numpy().view(np.dtype(value["dtype"]))[0]
    return _DESCEND


def to_safe(value: Any) -> Any:
    """``value`` with every numpy array and scalar in it replaced by its bytes as a uint8
    tensor, tagged with its dtype and shape, the rest as it is: what ``weights_only``
    loads."""
    return _walk(value, _to_leaf)


def from_safe(value: Any) -> Any:
    """The inverse of :func:`to_safe`: the tagged bytes back to numpy, dtype and shape."""
    return _walk(value, _from_leaf)


def read_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint file's state, loaded with torch's safe loader (``weights_only=True``);
    the one kind that holds an object of its own, a black-box tuner's Optuna study
    (``cnn=blackbox``), is loaded with the full loader: it is the run's own file."""
    try:
        state = torch.load(path, weights_only=True)
    except pickle.UnpicklingError:
        state = torch.load(path, weights_only=False)
    return from_safe(state)


def save_checkpoint(state: Mapping[str, Any], run_dir: Path) -> None:
    """Write ``state`` to ``run_dir/checkpoint.pt`` atomically (a temporary file, renamed):
    an interrupt while writing leaves the last checkpoint whole."""
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / (CHECKPOINT + ".tmp")
    torch.save(to_safe(dict(state)), tmp)
    os.replace(tmp, run_dir / CHECKPOINT)


def load_checkpoint(run_dir: Path | None, fingerprint: Mapping[str, Any]) -> dict[str, Any]:
    """The state saved in ``run_dir``; :class:`ResumeError` if there is none or it was saved
    by a run whose config (``fingerprint``) differs."""
    if run_dir is None or not (run_dir / CHECKPOINT).exists():
        raise ResumeError(f"resume: no {CHECKPOINT} in {run_dir}")
    state = read_checkpoint(run_dir / CHECKPOINT)
    diff = _diff_keys(state["fingerprint"], fingerprint)
    if diff:
        raise ResumeError(f"resume: the config differs from the checkpoint's in {diff}; "
                          f"resume with the same config (or start a new run)")
    return state


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _diff_keys(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    fa, fb = _flatten(a), _flatten(b)
    return sorted(k for k in set(fa) | set(fb) if fa.get(k, "<absent>") != fb.get(k, "<absent>"))
