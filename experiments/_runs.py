"""One ``python -m neffer`` run of a study script into its own directory, its log beside it
(``run.log``), skipped where it has finished, so that an interrupted study resumes."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO

ROOT = Path(__file__).resolve().parent.parent


def run_command(cmd: Sequence[str], log: IO[str]) -> None:
    """Run ``cmd`` from the repository root, its output into ``log``; raises
    ``CalledProcessError`` where it fails. :func:`run_logged` runs its commands through
    ``RUN``, this by default (the test suite runs them in its own process instead)."""
    subprocess.run(list(cmd), cwd=ROOT, check=True, stdout=log, stderr=subprocess.STDOUT)


RUN: Callable[[Sequence[str], IO[str]], None] = run_command


def finished(run_dir: Path, on_suite: bool = True) -> bool:
    """Whether the run in ``run_dir`` is done: its ``summary.json`` and, for a run evaluated
    on a suite, its ``evaluation.json`` (written last) are there."""
    return (run_dir / "summary.json").exists() and (
        not on_suite or (run_dir / "evaluation.json").exists())


def run_logged(run_dir: Path, cmd: Sequence[str], label: str) -> float:
    """Run ``cmd`` (a ``python -m neffer`` command that writes into ``run_dir``) from the
    repository root with its output in ``run_dir/run.log``; returns its wall time and prints
    it after ``label``. Raises ``CalledProcessError`` where the run fails."""
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with (run_dir / "run.log").open("w") as log:
        RUN(cmd, log)
    wall = time.perf_counter() - t0
    print(f"{label}: {wall:.0f} s", flush=True)
    return wall
