"""Shared fixtures: composing the config tree (``conf/``), and a tiny experiment."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import logging
import os
import subprocess
import sys
import threading
from pathlib import Path
from types import ModuleType

import pytest
import torch

import neffer.app  # noqa: F401  (registers the structured configs and resolvers)
from neffer.config import compose_config
from neffer.evaluation import statistics

# one torch thread per test process, as the app's default (threads=1): `make test` runs the
# tests in a process per core
torch.set_num_threads(1)

# the study docs the tests write get their bootstrap intervals from 100 replicates: the tests
# check which numbers a doc is made of, not how wide an interval is (tests/test_statistics.py
# names the replicates it checks)
statistics.BOOTSTRAP_REPS = 100

HEAVY_FIRST = ("test_ablations.py", "test_reproduce.py", "test_sensors.py",
               "test_rl_baseline.py", "test_compare.py", "test_app.py", "test_launchers.py",
               "test_protocol.py", "test_evaluate.py")
"""The test files that take longest (``pytest --durations``), in that order: `make test` runs
them first (``--no-loadscope-reorder``), so that no long file is left for the end of the run
while the other process waits."""


def pytest_configure(config: pytest.Config) -> None:
    """Compile the kernels once, in the process that starts the test processes, before they
    start: on a fresh clone each test process, and each ``python -m neffer`` a test starts,
    would otherwise compile the same kernels at the same time (about 45 s each) and write them
    into numba's on-disk cache concurrently, which numba does not lock. With the cache warm
    this loads it (about 2 s)."""
    if hasattr(config, "workerinput"):  # a test process: the controller has compiled them
        return
    from neffer import RDCNN, afferent_map, sensor_like
    from neffer.app import warm_up
    from neffer.config import build
    from neffer.perception.settle import settle

    warm_up(build(compose_config()))  # the run's kernels, in float32
    x0 = afferent_map(sensor_like(4, torch.Generator().manual_seed(0))).double()
    settle(RDCNN().double(), x0)  # and the settle in float64, as many tests run it


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files of :data:`HEAVY_FIRST` first, in its order; the rest as collected."""
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"


_IN_PROCESS = threading.Lock()


def neffer_here(*args: str) -> subprocess.CompletedProcess:
    """``python -m neffer *args`` run in this process (``neffer.cli.main`` with that command
    line), one at a time, as a ``CompletedProcess`` with its exit status and output: the
    command without a fresh interpreter's seconds of imports. ``tests/test_app.py`` keeps a
    real ``python -m neffer`` per path through the app (a run, a sweep, an interrupt, a
    refusal); the rest run here."""
    from neffer.cli import main

    root = logging.getLogger()
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with _IN_PROCESS, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        handlers, level = list(root.handlers), root.level
        argv, sys.argv = sys.argv, ["neffer", *args]
        try:
            main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        finally:
            sys.argv = argv
            for h in root.handlers:  # the run's own log file (Hydra's job logging)
                if h not in handlers:
                    h.close()
            root.handlers[:], root.level = handlers, level
            for h in handlers:  # Hydra's logging config closed every handler there was
                if isinstance(h, logging.FileHandler) and h.stream is None \
                        and h.baseFilename == os.devnull:  # pytest's own log file
                    h.stream = h._open()
    return subprocess.CompletedProcess(["neffer", *args], code, out.getvalue(), err.getvalue())


def in_process_command(cmd, log) -> None:
    """A study script's ``python -m neffer ...`` run (``experiments/_runs.py``) in this
    process (:func:`neffer_here`), its output into ``log``: the same run as the subprocess the
    script starts outside the tests. The commands of any other program run as subprocesses;
    each study's command-line test keeps a real one."""
    import _runs

    if list(cmd[:3]) != [sys.executable, "-m", "neffer"]:
        return _runs.run_command(cmd, log)
    done = neffer_here(*cmd[3:])
    log.write(done.stdout + done.stderr)
    if done.returncode:
        raise subprocess.CalledProcessError(done.returncode, list(cmd), done.stdout,
                                            done.stderr)


def load_experiment(name: str) -> ModuleType:
    """The script ``experiments/<name>.py`` imported as a module (with the scripts' shared
    ``_runs`` and ``_stats`` modules importable), for the tests that run it on a tiny budget;
    its runs run in this process (:func:`in_process_command`)."""
    if str(ROOT / "experiments") not in sys.path:
        sys.path.insert(0, str(ROOT / "experiments"))
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    import _runs

    _runs.RUN = in_process_command
    return module

TINY = ("protocol.phase1_rf_updates=3", "protocol.phase1_max_iterations=300",
        "protocol.phase2_iterations=120", "protocol.eval_iterations=40",
        "protocol.eval_arenas=[heldout_easy]", "protocol.checkpoint_every=50",
        "protocol.log_every=10", "eval.iterations=30", "eval.starts=1",
        "eval.arenas=[heldout_easy]", "eval.layouts=1")
"""Overrides of a short experiment (a few seconds), its suite one named arena and one
procedural layout per level from one start: what the tests run."""


@pytest.fixture
def cfg_with():
    return compose_config


@pytest.fixture
def tiny_cfg():
    def make(*overrides: str):
        return compose_config(*TINY, *overrides)
    return make


ROOM = """defaults:
  - base_arena
  - _self_

name: room
size: [300, 300]
obstacles:
  - box: [100, 100, 60, 60]
targets:
  - [250, 250]
start: [50, 50, 0]
"""
"""An arena of one's own in the arena YAML format (the tests of ``--config-dir`` arenas)."""
