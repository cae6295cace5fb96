"""The Hydra app: config composition, the perception demo, CLI and multirun, config errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from neffer import RDCNN, TemplateError
from neffer.app import build_rdcnn, run_demo

CONF = str(Path(__file__).resolve().parent.parent / "neffer" / "conf")
ROOT = Path(__file__).resolve().parent.parent


def cfg_with(*overrides: str):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def test_config_composes_every_block():
    cfg = cfg_with()
    assert set(cfg) >= {"perception", "sensing", "world", "reflexes", "arena", "demo", "seed"}
    assert cfg.sensing.obstacle_range == cfg.world.obstacle_range
    net = build_rdcnn(cfg.perception)
    ref = RDCNN()
    assert (net.A == ref.A).all()


def test_demo_writes_gallery_and_summary(tmp_path):
    cfg = cfg_with("demo.n_inputs=120", "demo.chunk=50", "demo.gallery=6")
    summary = run_demo(cfg, tmp_path)
    assert (tmp_path / "patterns.png").stat().st_size > 1000
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == summary
    assert summary["inputs"] == 120 and summary["settled_fraction"] >= 0.99
    assert summary["distinct_patterns"] >= 20
    assert summary["turing_conditions_ok"]


def test_same_seed_same_summary(tmp_path):
    cfg = cfg_with("demo.n_inputs=60")
    a = run_demo(cfg, tmp_path / "a")
    b = run_demo(cfg, tmp_path / "b")
    assert a["top_patterns"] == b["top_patterns"] and a["settle_time_mean"] == b["settle_time_mean"]


@pytest.mark.parametrize("override, error, match", [
    ("perception.d1=-1", TemplateError, "d1 must be >= 0"),
    ("demo.n_inputs=0", ValueError, "demo.n_inputs must be an int >= 1"),
    ("+perception.gain=2", ValueError, r"perception: unknown key\(s\) \['gain'\]"),
    ("+perception.settle.speed=2", ValueError, r"perception.settle: unknown key"),
    ("perception.settle.dt_safety=3", ValueError, "dt_safety must be in"),
])
def test_bad_config_values_name_the_field(tmp_path, override, error, match):
    with pytest.raises(error, match=match):
        run_demo(cfg_with("demo.n_inputs=10", override), tmp_path)


def test_cli_run_and_multirun(tmp_path):
    run = subprocess.run([sys.executable, "-m", "neffer.app", "demo.n_inputs=40",
                          f"hydra.run.dir={tmp_path / 'run'}"], cwd=ROOT, capture_output=True,
                         text=True, timeout=240)
    assert run.returncode == 0, run.stderr
    assert "distinct first-layer patterns" in run.stdout
    assert (tmp_path / "run" / "summary.json").exists()
    multi = subprocess.run([sys.executable, "-m", "neffer.app", "--multirun",
                            "perception.d2=2.5,3.0", "demo.n_inputs=30",
                            f"hydra.sweep.dir={tmp_path / 'multi'}"], cwd=ROOT,
                           capture_output=True, text=True, timeout=240)
    assert multi.returncode == 0, multi.stderr
    summaries = sorted((tmp_path / "multi").glob("*/summary.json"))
    assert len(summaries) == 2
    d2 = [json.loads(p.read_text())["templates"]["d2"] for p in summaries]
    assert d2 == [2.5, 3.0]
