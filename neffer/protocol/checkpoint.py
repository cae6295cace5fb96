"""Checkpoints of a run (paper §3's protocol, resumable): the state saved every
``checkpoint_every`` iterations, written atomically, and the check that a resumed run has the
config of the run it continues."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

__all__ = ["CHECKPOINT", "Interrupted", "ResumeError", "load_checkpoint", "save_checkpoint"]

CHECKPOINT = "checkpoint.pt"


class Interrupted(RuntimeError):
    """The run was interrupted (SIGINT/SIGTERM); its last checkpoint is on disk."""


class ResumeError(ValueError):
    """A run cannot be resumed: no checkpoint, or a config that differs from its own."""


def save_checkpoint(state: Mapping[str, Any], run_dir: Path) -> None:
    """Write ``state`` to ``run_dir/checkpoint.pt`` atomically (a temporary file, renamed):
    an interrupt while writing leaves the last checkpoint whole."""
    run_dir.mkdir(parents=True, exist_ok=True)
    tmp = run_dir / (CHECKPOINT + ".tmp")
    torch.save(dict(state), tmp)
    os.replace(tmp, run_dir / CHECKPOINT)


def load_checkpoint(run_dir: Path | None, fingerprint: Mapping[str, Any]) -> dict[str, Any]:
    """The state saved in ``run_dir``; :class:`ResumeError` if there is none or it was saved
    by a run whose config (``fingerprint``) differs."""
    if run_dir is None or not (run_dir / CHECKPOINT).exists():
        raise ResumeError(f"resume: no {CHECKPOINT} in {run_dir}")
    state = torch.load(run_dir / CHECKPOINT, weights_only=False)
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
