"""Shared fixtures: composing the config tree (``conf/``), and a tiny experiment."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

import neffer.app  # noqa: F401  (registers the structured configs and resolvers)
from neffer.config import compose_config

# one torch thread per test process, as the app's default (threads=1): `make test` runs the
# tests in a process per core
torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"


def load_experiment(name: str) -> ModuleType:
    """The script ``experiments/<name>.py`` imported as a module (with the scripts' shared
    ``_stats`` module importable), for the tests that run it on a tiny budget."""
    if str(ROOT / "experiments") not in sys.path:
        sys.path.insert(0, str(ROOT / "experiments"))
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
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
