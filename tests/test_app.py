"""The Hydra app: the experiment's outputs, the demo task, CLI, multirun (and its table), bad
overrides, strict JSON, the kernels' warm-up and its notice, interrupts and resume with the
run's own overrides, the app's own --help and --version, an arena of a --config-dir."""

from __future__ import annotations

import csv
import importlib.metadata
import json
import os
import re
import select
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import CONF, ROOM, ROOT, TINY, compose_config, neffer_here

import neffer
from neffer import RDCNN
from neffer.app import (
    COMPILING,
    _CompileNotice,
    resume_arguments,
    run_demo,
    run_experiment,
    strip_timing,
    version,
    warm_up,
)
from neffer.config import ConfigError, build
from neffer.protocol import CLAIMS, RF_KEYS
from neffer.protocol.summary import SCHEMA_VERSION, Summary
from neffer.tuning import TuringScalars, load_templates

OUTPUTS = ("metrics.csv", "summary.json", "rf_weights.png", "trajectory.png", "evaluation.json",
           "evaluation_paths.png")


def _cli(*args: str, cwd: Path = ROOT, env: dict | None = None, python: str = sys.executable):
    return subprocess.run([python, "-m", "neffer", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env=env)


def _strict_loads(text: str):
    """json.loads refusing the non-standard constants NaN, Infinity, -Infinity."""
    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_a_run_without_figures_writes_its_data_and_the_same_summary(tiny_cfg, tmp_path, capsys):
    summary = run_experiment(tiny_cfg("figures=false"), tmp_path / "bare", progress_bar=False)
    wrote = capsys.readouterr().out.splitlines()[-1]
    assert not list((tmp_path / "bare").glob("*.png")) and ".png" not in wrote
    assert "summary.json" in wrote and "evaluation.json" in wrote
    drawn = run_experiment(tiny_cfg(), tmp_path / "drawn", progress_bar=False)
    assert strip_timing(summary) == strip_timing(drawn)  # what it draws changes nothing else


def test_experiment_writes_all_four_outputs(tiny_cfg, tmp_path):
    summary = run_experiment(tiny_cfg(), tmp_path, progress_bar=False)
    for name in OUTPUTS:
        assert (tmp_path / name).stat().st_size > 500, name
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["layout"] == "runs" and on_disk["seeds"] == [0]
    assert on_disk["schema"] == SCHEMA_VERSION
    run = on_disk["runs"][0]
    assert Summary.read(tmp_path).to_json() == on_disk  # the typed records read it all back
    assert run["seed"] == 0 and list(run["rf_weights"]) == list(RF_KEYS)
    assert set(run["claims"]) == set(CLAIMS)
    for seg in ("phase_1", "phase_2", "eval_training", "eval_heldout_easy", "control",
                "control_eval_training", "control_eval_heldout_easy", "designed",
                "designed_eval_training", "designed_eval_heldout_easy"):
        for key in ("iterations", "targets_per_1000", "collisions_per_1000", "cells_visited",
                    "distinct_patterns", "settle_time_mean", "settle_time_max", "wall_time_s"):
            assert key in run[seg], (seg, key)
        assert on_disk["aggregate"][seg]["targets_per_1000"] == run[seg]["targets_per_1000"]
    assert run["phase_1"]["distinct_patterns"] > 5
    assert run["eval_training"]["cells_visited"] > 0
    assert (tmp_path / "eval_heldout_easy.png").stat().st_size > 500
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"phase", "collisions", "targets", "rf", "drf", "m_F", "m_target_orientation",
            "winner", "settle_time"} <= set(header)
    assert strip_timing(summary) == strip_timing(on_disk)
    # the verdict is kept: per level its outcome, the reason and the counts it rests on
    kept = on_disk["verdict"]
    assert kept["on"] == "suite" and kept["levels"]
    for level in kept["levels"].values():
        assert level["outcome"] in ("learning paid", "learning cost targets",
                                    "no effect shown", "no score")
        assert level["reason"]
        if level["score"] is not None:
            assert {"learner", "control", "designed"} <= set(level["counts"])
            assert level["counts"]["learner"]["iterations"] > 0
    assert run["claims_failed"] == [CLAIMS[k] for k, v in run["claims"].items() if not v]


def test_several_seeds_in_lockstep(tiny_cfg, tmp_path):
    summary = run_experiment(tiny_cfg("seed=[0,1]"), tmp_path, progress_bar=False)
    assert summary["seeds"] == [0, 1] and [r["seed"] for r in summary["runs"]] == [0, 1]
    assert set(summary["aggregate"]["claims_fraction"]) == set(CLAIMS)
    assert (tmp_path / "trajectory_seed1.png").exists()


def test_demo_task_stays_reachable(cfg_with, tmp_path):
    summary = run_demo(cfg_with("task=demo", "task.n_inputs=120", "task.chunk=50",
                                "task.gallery=6"), tmp_path)
    assert (tmp_path / "patterns.png").stat().st_size > 1000
    assert summary["settled_fraction"] >= 0.99 and summary["distinct_patterns"] >= 20


def test_summary_is_strict_json_with_null_for_empty_statistics(tiny_cfg, tmp_path):
    run_experiment(tiny_cfg("protocol.eval_iterations=0"), tmp_path, progress_bar=False)
    summary = _strict_loads((tmp_path / "summary.json").read_text())
    assert summary["partial"] is False and "stopped_at" not in summary
    assert summary["layout"] == "runs" and summary["aggregate"]["seeds"] == 1
    assert summary["verdict"]["on"] == "suite"
    empty = summary["runs"][0]["eval_training"]
    assert empty["iterations"] == 0
    assert empty["targets_per_1000"] is None and empty["settle_time_mean"] is None


def test_cli_run_writes_outputs_and_multirun_sweeps(tmp_path):
    warm_up(build(compose_config(*TINY)))  # the kernels on disk: the run loads them
    run = _cli(*TINY, f"hydra.run.dir={tmp_path / 'run'}")
    assert run.returncode == 0, run.stderr
    assert "targets/1000" in run.stdout
    assert "verdict on the light suite" in run.stdout
    # the verdict reads the suite: one line per level, a score with its interval
    assert re.search(r"^  (easy|hard) +score [+-]\d\.\d\d", run.stdout, re.M), run.stdout
    assert COMPILING not in run.stderr  # said only when numba compiles
    for name in OUTPUTS:
        assert (tmp_path / "run" / name).exists(), name
    log = (tmp_path / "run" / "app.log").read_text()  # the report is kept with the run
    assert "verdict on the light suite" in log and "because " in log
    wrote = next(line for line in run.stdout.splitlines() if "  wrote " in line)
    assert "eval_heldout_easy.png" in wrote and "eval_*" not in wrote
    multi = _cli("--multirun", "task=demo", "task.n_inputs=30", "perception.d2=2.5,3.0",
                 f"hydra.sweep.dir={tmp_path / 'multi'}")
    assert multi.returncode == 0, multi.stderr
    d2 = [json.loads(p.read_text())["templates"]["d2"]
          for p in sorted((tmp_path / "multi").glob("*/summary.json"))]
    assert d2 == [2.5, 3.0]
    # the sweep's table, made by the callback at its end: one row per job
    with (tmp_path / "multi" / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["job"], r["perception.d2"], r["status"]) for r in rows] == [
        ("0", "2.5", "ok"), ("1", "3.0", "ok")]
    assert "results.md" in multi.stdout and (tmp_path / "multi" / "results.md").exists()


# one bad value per path through the app: a range the build checks, a key the composition
# refuses, a type the schema refuses (the other blocks' checks: test_bad_values_name_the_field)
@pytest.mark.parametrize("override, code, names", [
    ("world.robot_side=-1", 2, ("world", "robot_side", "(0, 200]")),
    ("+world.nonexistent=1", 2, ("world", "nonexistent")),
    ("perception.d2=abc", 2, ("perception.d2", "abc", "Float")),
    ("protocol.phase2_iteratons=2000", 2, ("protocol", "'phase2_iteratons'",
                                           "did you mean phase2_iterations")),
    ("cnn=tunned", 2, ("cnn", "'tunned'", "did you mean tuned")),
    ("arena=nosuch", 2, ("arena", "'nosuch'", "training")),
    ("sed=3", 2, ("'sed'", "did you mean seed")),
])
def test_bad_overrides_exit_nonzero_naming_the_field(tmp_path, override, code, names):
    out = tmp_path / "never"
    # a real command per path: the start callback's build, and the check before Hydra
    real = override in ("world.robot_side=-1", "protocol.phase2_iteratons=2000")
    run = (_cli if real else neffer_here)(override, f"hydra.run.dir={out}")
    assert run.returncode == code, run.stderr
    for name in names:
        assert name in run.stderr
    assert "Traceback" not in run.stderr and "search path" not in run.stderr
    assert run.stderr.strip().startswith("neffer: config error:")
    assert len(run.stderr.strip().splitlines()) == 1  # one line, no Hydra advice after it
    assert not out.exists()  # nothing written before the config was checked


@pytest.mark.parametrize("override, names", [
    ("reflexes.turn_noise=-1", ("reflexes", "turn_noise", "[0, 180]")),
    ("protocol.phase2_iterations=-1", ("protocol", "phase2_iterations")),
    ("seed=x", ("seed",)),
])
def test_bad_values_name_the_field(override, names):
    with pytest.raises(ConfigError) as err:
        build(compose_config(override))
    for name in names:
        assert name in str(err.value)


def test_cli_resume_with_another_config_is_refused(tmp_path):
    run = neffer_here(*TINY, "protocol.eval_iterations=10", f"hydra.run.dir={tmp_path}")
    assert run.returncode == 0, run.stderr
    again = neffer_here(*TINY, "protocol.eval_iterations=20", f"resume={tmp_path}")
    assert again.returncode == 2
    assert "protocol.eval_iterations" in again.stderr


def test_resume_of_a_finished_run_leaves_its_outputs_and_a_bad_folder_is_refused(tmp_path):
    run = neffer_here(*TINY, f"hydra.run.dir={tmp_path / 'run'}")
    assert run.returncode == 0, run.stderr
    before = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()}
    again = neffer_here(f"resume={tmp_path / 'run'}")
    assert again.returncode == 0 and "has finished" in again.stdout, again.stderr
    after = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()}
    assert after == before  # summary.json's wall time included
    nosuch = neffer_here(f"resume={tmp_path / 'nosuch'}")
    assert nosuch.returncode == 2 and "no such folder" in nosuch.stderr
    assert not (tmp_path / "nosuch").exists()  # refused before anything is written
    (tmp_path / "empty").mkdir()
    empty = neffer_here(f"resume={tmp_path / 'empty'}")
    assert empty.returncode == 2 and "no checkpoint.pt in it" in empty.stderr
    assert list((tmp_path / "empty").iterdir()) == []


def test_two_runs_never_share_a_directory(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen([sys.executable, "-m", "neffer", "task=demo", "task.n_inputs=5"],
                              cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for _ in range(2)]
    assert [p.wait(timeout=240) for p in procs] == [0, 0]
    assert len(list((tmp_path / "outputs").iterdir())) == 2


def test_cli_interrupt_then_the_hinted_command_resumes_the_uninterrupted_run(tmp_path):
    args = (*TINY, "protocol.phase2_iterations=800")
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
    partial = _strict_loads((run_dir / "summary.json").read_text())
    assert partial["partial"] is True and "resume=" in partial["interrupted"]
    assert partial["stopped_at"]["stage"] == "train" and partial["stopped_at"]["iteration"] > 0
    # the hint, as printed, names the run dir only: the run's overrides come back from it
    hint = shlex.split(err.rsplit("continue with: ", 1)[1].splitlines()[0])
    # the interpreter that ran: the hint works outside an activated virtual environment
    assert hint[:3] == [sys.executable, "-m", "neffer"] and hint[3:] == [f"resume={run_dir}"]
    resumed = subprocess.run(hint, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    ref = neffer_here(*args, f"hydra.run.dir={tmp_path / 'ref'}")  # the uninterrupted run
    assert ref.returncode == 0, ref.stderr
    a = json.loads((tmp_path / "ref" / "summary.json").read_text())
    b = json.loads((run_dir / "summary.json").read_text())
    assert strip_timing(a) == strip_timing(b)
    assert (run_dir / "metrics.csv").read_text() == (tmp_path / "ref" / "metrics.csv").read_text()


def test_cli_tuned_run_writes_templates_that_load_back(tmp_path):
    run = neffer_here(*TINY, "cnn=tuned", "cnn.tuning.every=10", "cnn.tuning.min_samples=16",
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


def test_resume_brings_back_the_runs_own_overrides(tmp_path):
    hydra_dir = tmp_path / ".hydra"
    hydra_dir.mkdir()
    (hydra_dir / "overrides.yaml").write_text(
        "- protocol.eval_iterations=7\n- seed=[3,4]\n- +study=cones_narrow\n"
        f"- resume={tmp_path}\n")
    assert resume_arguments([f"resume={tmp_path}"]) == [
        "protocol.eval_iterations=7", "seed=[3,4]", "+study=cones_narrow", f"resume={tmp_path}"]
    # a key given again is the command line's (the checkpoint's config then refuses a change)
    assert resume_arguments(["seed=5", f"resume={tmp_path}", "--cfg", "job"]) == [
        "seed=5", "protocol.eval_iterations=7", "+study=cones_narrow", f"resume={tmp_path}",
        "--cfg", "job"]
    assert resume_arguments(["seed=5"]) == ["seed=5"]  # not a resume
    assert resume_arguments([f"resume={tmp_path / 'elsewhere'}"]) == [
        f"resume={tmp_path / 'elsewhere'}"]  # no saved overrides: as given
    shown = neffer_here(f"resume={tmp_path}", "--cfg", "job")
    assert shown.returncode == 0, shown.stderr
    assert "eval_iterations: 7" in shown.stdout and "cone_half_angle: 5.0" in shown.stdout
    assert "- 3\n- 4" in shown.stdout


def test_ctrl_c_while_compiling_ends_at_once_and_writes_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold")}  # an empty kernel cache
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "neffer", f"hydra.run.dir={run_dir}"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen, deadline = b"", time.time() + 120
    while COMPILING.encode() not in seen and time.time() < deadline:
        if select.select([proc.stderr], [], [], 1)[0]:
            seen += os.read(proc.stderr.fileno(), 4096)
    assert COMPILING.encode() in seen, seen
    time.sleep(1)
    proc.send_signal(signal.SIGINT)
    t0 = time.time()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and time.time() - t0 < 10, err
    assert b"nothing was written" in err and b"Traceback" not in err
    assert not run_dir.exists()


def test_compile_notice_is_said_once_and_only_on_a_compilation(capsys):
    import numba

    @numba.njit
    def add(x, y):
        return x + y

    with _CompileNotice() as notice:
        add(1, 2)
        add(1.0, 2.0)  # a second compilation: no second notice
    assert notice.t0 is not None
    assert capsys.readouterr().err.count(COMPILING) == 1
    with _CompileNotice() as notice:
        add(3, 4)  # compiled already
    assert notice.t0 is None and COMPILING not in capsys.readouterr().err


WARM_THEN_RUN = """
import sys
from pathlib import Path
import numba
from neffer.app import run_experiment, warm_up
from neffer.config import build, compose_config

def signatures():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("neffer"):
            for attr, obj in vars(mod).items():
                if isinstance(obj, numba.core.dispatcher.Dispatcher):
                    out[f"{name}.{attr}"] = set(map(str, obj.signatures))
    return out

cfg = compose_config(*sys.argv[2:])
warm_up(build(cfg))
before = signatures()
run_experiment(cfg, Path(sys.argv[1]), progress_bar=False)
after = signatures()
new = {k: sorted(v - before.get(k, set())) for k, v in after.items() if v - before.get(k, set())}
print("NEW", new)
"""


def test_warm_up_compiles_every_kernel_the_run_calls(tmp_path):
    run = subprocess.run([sys.executable, "-c", WARM_THEN_RUN, str(tmp_path), *TINY,
                          "seed=[0,1]"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "NEW {}" in run.stdout, run.stdout[-3000:]


def _main(monkeypatch, *args: str):
    """The ``neffer`` command (``neffer.cli.main``, then ``neffer.app.main``) in this process,
    with ``args`` as its command line."""
    from neffer.cli import main as command

    monkeypatch.setattr(sys, "argv", ["neffer", *args])
    return command()


def _help_groups(text: str) -> dict[str, list[str]]:
    """The groups of the help and the options listed under each (``*`` kept)."""
    section = text.split("== Config groups", 1)[1].split("\n\n", 1)[0].splitlines()[1:]
    groups: dict[str, list[str]] = {}
    for line in section:
        if line[2] != " ":
            name = line.split()[0]
        elif line.startswith(" " * 17) and line[17] != " ":  # under the description: options
            groups.setdefault(name, []).extend(o.strip() for o in line.split(",") if o.strip())
    return groups


def test_help_is_the_apps_own(monkeypatch, capsys):
    with pytest.raises(SystemExit) as done:
        _main(monkeypatch, "--help", "cnn=tuned")
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("python -m neffer [--multirun]")
    assert "reaction-\ndiffusion CNN" in text and "task=demo" in text  # what it does
    groups = _help_groups(text)
    shipped = {g.name for g in CONF.iterdir() if g.is_dir() and g.name not in ("hydra",)
               and not g.name.startswith("_")}
    assert set(groups) == shipped | {"hydra/launcher"}
    for group in shipped:  # every option of the tree, and only those (no base_* schemas)
        assert sorted(o.rstrip("*") for o in groups[group]) == sorted(
            p.stem for p in (CONF / group).glob("*.yaml")), group
    assert "tuned*" in groups["cnn"] and "csv*" in groups["logger"]  # the selected ones
    assert {"basic*", "joblib"} <= set(groups["hydra/launcher"])
    for said in ("== Common overrides ==", "logger=tensorboard", "pip install 'neffer[tb]'",
                 "--config-dir DIR arena=NAME", "resume=RUN_DIR", "--version",
                 "== Outputs ==", "outputs/<date_time>-<us>-<pid>/", "results.csv",
                 "python -m neffer.collect DIR"):
        assert said in text, said
    assert "Powered by Hydra" not in text and "phase1_rf_updates" not in text  # no config dump
    assert max(len(line) for line in text.splitlines()) <= 100


def test_version_is_neffers(monkeypatch, capsys):
    assert _main(monkeypatch, "--version") is None
    assert capsys.readouterr().out == f"neffer {importlib.metadata.version('neffer')}\n"
    assert version() == neffer.__version__




def test_an_arena_file_as_the_option_is_refused_with_the_command_that_loads_it(
        tmp_path, monkeypatch, capsys):
    (tmp_path / "arena").mkdir()
    (tmp_path / "arena" / "room.yaml").write_text(ROOM)
    (tmp_path / "room.yaml").write_text(ROOM)
    for given, said in [(tmp_path / "arena" / "room.yaml", f"--config-dir {tmp_path} arena=room"),
                        (tmp_path / "room.yaml", "put the file in DIR/arena/NAME.yaml"),
                        (tmp_path / "nowhere.yaml", "no such file")]:
        with pytest.raises(SystemExit) as done:
            _main(monkeypatch, f"arena={given}")
        err = capsys.readouterr().err
        assert done.value.code == 2 and err.startswith(f"neffer: config error: arena={given}")
        assert said in err, err


def test_cli_runs_on_an_arena_of_a_config_dir_and_resume_brings_the_dir_back(tmp_path):
    conf = tmp_path / "my_conf"
    (conf / "arena").mkdir(parents=True)
    (conf / "arena" / "room.yaml").write_text(ROOM)
    run_dir = tmp_path / "run"
    tiny = [a for a in TINY if not a.startswith("protocol.eval_arenas=")]
    run = neffer_here("--config-dir", str(conf), "arena=room", "protocol.eval_arenas=[room]",
                      *tiny, "protocol.phase2_iterations=40", f"hydra.run.dir={run_dir}")
    assert run.returncode == 0, run.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["runs"][0]["eval_room"]["iterations"] == 40
    assert (run_dir / "eval_room.png").exists()
    # the run's --config-dir is in its search path, not its overrides: resume puts it back
    assert resume_arguments([f"resume={run_dir}"])[:2] == ["--config-dir", str(conf)]
    assert "--config-dir" not in resume_arguments(["-cd", "elsewhere", f"resume={run_dir}"])[2:]


def test_the_training_bars_know_their_totals_from_the_start(tiny_cfg, tmp_path, capsys):
    run_experiment(tiny_cfg("eval=none"), tmp_path, progress_bar=True)
    states = capsys.readouterr().err.replace("\r", "\n").splitlines()
    phase1 = [s for s in states if s.startswith("phase 1 (RF updates)")]
    phase2 = [s for s in states if s.startswith("phase 2")]
    assert phase1 and all("/3 " in s for s in phase1)  # protocol.phase1_rf_updates=3
    assert phase2 and all("/120 " in s for s in phase2)  # protocol.phase2_iterations=120


def test_learning_curves_count_what_the_metrics_logged(tiny_cfg, tmp_path):
    from neffer.viz.plots import learning_curves

    run_experiment(tiny_cfg("seed=[0,1]", "eval=none"), tmp_path, progress_bar=False)
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
    curves = learning_curves(tmp_path / "metrics.csv", window=100)
    with (tmp_path / "metrics.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["stage"] == "train"
                and r["robot"] == "learner" and r["seed"] == "1"]
    first = [r for r in rows if int(r["iteration"]) <= 100]
    assert curves["learner"].shape[0] == 2 and list(curves["start"][:2]) == [0, 100]
    assert curves["learner"][1, 0, 0] == pytest.approx(
        1000 * sum(int(r["targets"]) for r in first) / 100)
    assert curves["learner"][1, 0, 1] == pytest.approx(
        1000 * sum(int(r["collisions"]) for r in first) / 100)


def test_a_runs_checkpoint_loads_with_torchs_safe_loader(tiny_cfg, tmp_path):
    run_experiment(tiny_cfg("eval=none"), tmp_path, progress_bar=False)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert {"fingerprint", "progress", "records"} <= set(state)


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_version_and_help_answer_without_importing_torch(flag):
    probe = ("import sys, runpy; sys.argv = ['neffer', '" + flag + "']\n"
             "try:\n    runpy.run_module('neffer', run_name='__main__')\n"
             "except SystemExit:\n    pass\n"
             "print('TORCH' if 'torch' in sys.modules else 'NO TORCH')")
    run = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.rstrip().endswith("NO TORCH"), run.stdout[-500:]


@pytest.mark.parametrize("args, refused", [
    (["--multirun", "seed=[0,1]", "+study=fault_F", "eval=none", "eval.layouts=2"], None),
    (["--multirun", "seed=range(0,3)", "perception.d2=2.5,3.0"], None),
    (["--multirun", "seed=0,1", "cnn=handset,tunned"], "did you mean tuned"),
    (["seed=[0,1]", "protocol.phase2_iteratons=3"], "did you mean phase2_iterations"),
])
def test_the_config_check_reads_sweeps_and_lists_as_hydra_does(args, refused):
    from neffer.app import config_refusal

    got = config_refusal(args)
    assert got is None if refused is None else refused in got
