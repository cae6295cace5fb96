"""The Hydra app: the experiment's outputs, the demo task, CLI, multirun, bad overrides, and a
non-editable wheel install."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import ROOT, TINY

from neffer import RDCNN
from neffer.app import run_demo, run_experiment, strip_timing
from neffer.protocol import CLAIMS, RF_KEYS
from neffer.tuning import TuringScalars, load_templates

OUTPUTS = ("metrics.csv", "summary.json", "rf_weights.png", "trajectory.png")


def _cli(*args: str, cwd: Path = ROOT, env: dict | None = None, python: str = sys.executable):
    return subprocess.run([python, "-m", "neffer", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env=env)


def test_experiment_writes_all_four_outputs(tiny_cfg, tmp_path):
    summary = run_experiment(tiny_cfg(), tmp_path, progress_bar=False)
    for name in OUTPUTS:
        assert (tmp_path / name).stat().st_size > 500, name
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["seed"] == 0 and list(on_disk["rf_weights"]) == list(RF_KEYS)
    assert set(on_disk["claims"]) == set(CLAIMS)
    for seg in ("phase_1", "phase_2", "eval_training", "eval_heldout_easy", "control",
                "control_eval_training", "control_eval_heldout_easy"):
        for key in ("iterations", "targets_per_1000", "collisions_per_1000",
                    "distinct_patterns", "settle_time_mean", "settle_time_max", "wall_time_s"):
            assert key in on_disk[seg], (seg, key)
    assert on_disk["phase_1"]["distinct_patterns"] > 5
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"phase", "collisions", "targets", "rf", "drf", "m_F", "m_target_orientation",
            "winner", "settle_time"} <= set(header)
    assert strip_timing(summary) == strip_timing(on_disk)


def test_several_seeds_in_lockstep(tiny_cfg, tmp_path):
    summary = run_experiment(tiny_cfg("seed=[0,1]"), tmp_path, progress_bar=False)
    assert summary["seeds"] == [0, 1] and [r["seed"] for r in summary["runs"]] == [0, 1]
    assert set(summary["claims_fraction"]) == set(CLAIMS)
    assert (tmp_path / "trajectory_seed1.png").exists()


def test_demo_task_stays_reachable(cfg_with, tmp_path):
    summary = run_demo(cfg_with("task=demo", "task.n_inputs=120", "task.chunk=50",
                                "task.gallery=6"), tmp_path)
    assert (tmp_path / "patterns.png").stat().st_size > 1000
    assert summary["settled_fraction"] >= 0.99 and summary["distinct_patterns"] >= 20


def test_cli_run_writes_outputs_and_multirun_sweeps(tmp_path):
    run = _cli(*TINY, f"hydra.run.dir={tmp_path / 'run'}")
    assert run.returncode == 0, run.stderr
    assert "targets/1000" in run.stdout
    for name in OUTPUTS:
        assert (tmp_path / "run" / name).exists(), name
    multi = _cli("--multirun", "task=demo", "task.n_inputs=30", "perception.d2=2.5,3.0",
                 f"hydra.sweep.dir={tmp_path / 'multi'}")
    assert multi.returncode == 0, multi.stderr
    d2 = [json.loads(p.read_text())["templates"]["d2"]
          for p in sorted((tmp_path / "multi").glob("*/summary.json"))]
    assert d2 == [2.5, 3.0]


@pytest.mark.parametrize("override, code, names", [
    ("world.robot_side=-1", 2, ("world", "robot_side", "(0, 200]")),
    ("reflexes.turn_noise=-1", 2, ("reflexes", "turn_noise", "[0, 180]")),
    ("protocol.phase2_iterations=-1", 2, ("protocol", "phase2_iterations")),
    ("+world.nonexistent=1", 2, ("world", "nonexistent")),
    ("perception.d2=abc", 1, ("perception.d2", "abc")),
    ("seed=x", 2, ("seed",)),
])
def test_bad_overrides_exit_nonzero_naming_the_field(tmp_path, override, code, names):
    out = tmp_path / "never"
    run = _cli(override, f"hydra.run.dir={out}")
    assert run.returncode == code, run.stderr
    for name in names:
        assert name in run.stderr
    assert "Traceback" not in run.stderr
    assert not out.exists()  # nothing written before the config was checked


def test_cli_resume_with_another_config_is_refused(tmp_path):
    run = _cli(*TINY, "protocol.eval_iterations=10", f"hydra.run.dir={tmp_path}")
    assert run.returncode == 0, run.stderr
    again = _cli(*TINY, "protocol.eval_iterations=20", f"resume={tmp_path}")
    assert again.returncode == 2
    assert "protocol.eval_iterations" in again.stderr


def test_two_runs_never_share_a_directory(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "neffer", "task=demo", "task.n_inputs=5"],
                              cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for _ in range(2)]
    assert [p.wait(timeout=240) for p in procs] == [0, 0]
    assert len(list((tmp_path / "outputs").iterdir())) == 2


def test_wheel_install_runs(tmp_path):
    wheels = tmp_path / "wheels"
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                            "--no-build-isolation", "-q", "-w", str(wheels), str(ROOT)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    target = tmp_path / "site"
    (wheel,) = wheels.glob("neffer-*.whl")
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                           "--target", str(target), str(wheel)], capture_output=True, text=True,
                          timeout=300)
    assert inst.returncode == 0, inst.stderr
    env = {**os.environ, "PYTHONPATH": str(target)}
    where = subprocess.run([sys.executable, "-c", "import neffer, neffer.world as w; "
                            "print(neffer.__file__); print(w.load_arena('heldout_hard').name)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert where.returncode == 0, where.stderr
    assert str(target) in where.stdout and "heldout_hard" in where.stdout
    run = _cli(*TINY, "protocol.eval_arenas=[]", "protocol.phase2_iterations=20",
               f"hydra.run.dir={tmp_path / 'out'}", cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "out" / "summary.json").exists()


def test_cli_interrupt_then_resume_gives_the_uninterrupted_summary(tmp_path):
    import signal
    import time

    args = (*TINY, "protocol.phase2_iterations=1500")
    ref = _cli(*args, f"hydra.run.dir={tmp_path / 'ref'}")
    assert ref.returncode == 0, ref.stderr
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "neffer", *args, f"hydra.run.dir={run_dir}"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:  # well into phase 2
        metrics = run_dir / "metrics.csv"
        if metrics.exists() and metrics.read_text().count("phase_2") > 20:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    assert "resume=" in err
    assert "interrupted" in json.loads((run_dir / "summary.json").read_text())
    resumed = _cli(*args, f"resume={run_dir}")
    assert resumed.returncode == 0, resumed.stderr
    a = json.loads((tmp_path / "ref" / "summary.json").read_text())
    b = json.loads((run_dir / "summary.json").read_text())
    assert strip_timing(a) == strip_timing(b)
    assert (run_dir / "metrics.csv").read_text() == (tmp_path / "ref" / "metrics.csv").read_text()


def test_cli_tuned_run_writes_templates_that_load_back(tmp_path):
    run = _cli(*TINY, "cnn=tuned", "cnn.tuning.every=10", "cnn.tuning.min_samples=16",
               "protocol.phase2_iterations=200", f"hydra.run.dir={tmp_path}")
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["templates"]["source"] == "tuned" and summary["tuning"]["steps"] >= 5
    rows = (tmp_path / "tuning.csv").read_text().splitlines()
    assert rows[0].startswith("step,iteration,loss") and len(rows) == summary["tuning"]["steps"] + 1
    net = load_templates(tmp_path / "templates.pt")
    assert isinstance(net, RDCNN)
    hand = RDCNN()
    assert not torch.allclose(net.A.float(), hand.A)  # tuning moved them
    turing = summary["templates"]["turing"]
    # the run settles in float32: templates.pt holds those, the summary the float64 scalars
    assert TuringScalars(net).turing()["mu"] == pytest.approx(turing["mu"], rel=1e-5)
