"""The built wheel: it ships the config tree ``conf/`` as ``neffer.conf``, and an installed
wheel composes it (``python -m neffer --cfg job``) and finds its arenas, from outside the
repository. The wheel is built from a copy of the sources (nothing is written into the
checkout) and installed into a target directory on ``PYTHONPATH``, ahead of the editable
install."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml
from conftest import CONF, ROOT, TINY

SOURCES = ("pyproject.toml", "setup.py", "README.md", "neffer", "conf")


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    """(wheel, target): the wheel built from the sources, installed into ``target``."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                            "--no-build-isolation", "-q", "-w", str(tmp / "dist"), str(src)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    (wheel,) = (tmp / "dist").glob("neffer-*.whl")
    target = tmp / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                           "--target", str(target), str(wheel)], capture_output=True,
                          text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr
    return wheel, target


def _run(target: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(target)}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_wheel_ships_the_config_tree_as_neffer_conf(installed):
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    tree = {str(p.relative_to(CONF)) for p in CONF.rglob("*.yaml")}
    assert tree and {f"neffer/conf/{p}" for p in tree} <= names
    assert "neffer/conf/__init__.py" in names and not any(n.startswith("conf/") for n in names)


WHERE_AND_HELP = """
import runpy, sys
import neffer, neffer.config as c
print(neffer.__file__, c.CONF_DIR, neffer.load_arena("heldout_hard").name)
sys.argv = ["neffer", "--help"]
runpy.run_module("neffer", run_name="__main__")
"""


def test_installed_wheel_composes_the_config(installed, tmp_path):
    _, target = installed
    job = _run(target, tmp_path, "-m", "neffer", "--cfg", "job", "world.cone_half_angle=5",
               "+study=fault_F", "arena=heldout_easy")
    assert job.returncode == 0, job.stderr
    cfg = yaml.safe_load(job.stdout)
    assert cfg["task"]["name"] == "experiment" and cfg["arena"]["name"] == "heldout_easy"
    assert cfg["world"]["cone_half_angle"] == 5 and cfg["world"]["broken_contacts"] == ["F"]
    assert cfg["protocol"]["phase2_iterations"] == 20000  # the schema's default, from the code
    assert cfg["reflexes"]["turn_noise"] == 30.0  # the group file's value
    assert not (tmp_path / "outputs").exists()  # --cfg writes nothing
    # the wheel's own package and config tree ran, not the checkout's
    helped = _run(target, tmp_path, "-c", WHERE_AND_HELP)
    assert helped.returncode == 0, helped.stderr
    package, conf, arena = helped.stdout.splitlines()[0].split()
    assert package == str(target / "neffer" / "__init__.py")
    assert conf == str(target / "neffer" / "conf") and arena == "heldout_hard"
    assert "resume=RUN_DIR" in helped.stdout
    assert "blackbox, evolved, handset*, random_turing, tuned," in helped.stdout  # the wheel's tree
    assert "csv*, tensorboard" in helped.stdout


@pytest.mark.slow
def test_installed_wheel_runs_the_experiment(installed, tmp_path):
    """Slow: the wheel's kernels compile into its own cache (about a minute)."""
    _, target = installed
    run = _run(target, tmp_path, "-m", "neffer", *TINY, "protocol.eval_arenas=[]",
               "protocol.phase2_iterations=20", f"hydra.run.dir={tmp_path / 'out'}")
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "out" / "summary.json").exists()
