"""The same sweep on other launchers (extra `cluster`): a tiny sweep runs with Hydra's
submitit launcher (local processes) and on a local Ray instance, and the cluster configs of
conf/hydra/launcher compose. Skipped, with the reason, where the extra is missing."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest
from conftest import ROOT, TINY, compose_config

from neffer.protocol.summary import RunRecord, Summary

HAS_SUBMITIT = importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is not None
HAS_RAY = (importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is not None
           and importlib.util.find_spec("ray") is not None)
needs_submitit = pytest.mark.skipif(not HAS_SUBMITIT, reason="hydra-submitit-launcher is not "
                                    "installed: pip install 'neffer[cluster]'")
needs_ray = pytest.mark.skipif(not HAS_RAY, reason="hydra-ray-launcher / ray are not installed: "
                               "pip install 'neffer[cluster]'")
SHORT = (*TINY, "protocol.phase2_iterations=40", "protocol.eval_iterations=10")


def _sweep(tmp_path, *launcher: str) -> list[RunRecord]:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    run = subprocess.run([sys.executable, "-m", "neffer", "--multirun", "seed=0,1", *launcher,
                          f"hydra.sweep.dir={tmp_path}", *SHORT], cwd=ROOT, capture_output=True,
                         text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    return [Summary.read(tmp_path / str(k)).runs[0] for k in (0, 1)]


@needs_submitit
def test_submitit_local_sweep(tmp_path):
    runs = _sweep(tmp_path, "hydra/launcher=submitit_local")
    assert [r.seed for r in runs] == [0, 1] and runs[0].rf_weights != runs[1].rf_weights


@pytest.mark.slow  # a local Ray instance takes one to five minutes to start on two cores
@needs_ray
def test_ray_local_sweep(tmp_path):
    runs = _sweep(tmp_path, "hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2")
    assert [r.seed for r in runs] == [0, 1] and runs[0].rf_weights != runs[1].rf_weights


@pytest.mark.parametrize("name, target, needs", [
    ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
     HAS_SUBMITIT),
    ("ray_cluster", "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher", HAS_RAY),
])
def test_cluster_launcher_configs_compose(name, target, needs):
    if not needs:
        pytest.skip("the launcher plugin is not installed: pip install 'neffer[cluster]'")
    cfg = compose_config(f"hydra/launcher={name}", hydra_node=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_ == target
    if name == "slurm":
        assert launcher.cpus_per_task == 1 and launcher.timeout_min == 30
    else:
        assert launcher.ray.init.address == "auto"
