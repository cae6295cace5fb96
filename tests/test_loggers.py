"""The loggers of the metrics: metrics.csv as before, TensorBoard event files of the same rows
(a run per robot, the step counted over the stages, purged after the checkpoint on resume),
and logger=tensorboard refused with the install command where the package is missing."""

from __future__ import annotations

import sys

import pytest
from conftest import compose_config

from neffer.config import ConfigError, build
from neffer.protocol.loggers import (
    TB_EXTRA,
    CsvLogger,
    LoggerConfig,
    TensorBoardLogger,
    make_logger,
)
from neffer.protocol.records import METRIC_COLUMNS

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_multiplexer import (  # noqa: E402
    EventMultiplexer,
)


def _row(stage: str, t: int, robot: str = "learner", seed: int = 0, phase: str = "phase_1",
         rf: float = 0.5) -> list:
    """A metrics row in the order of METRIC_COLUMNS."""
    weights = [0.125 * k for k in range(9)]
    return [stage, t, seed, robot, phase, 1, 0, rf, -0.25, *weights, 3, 12.3456]


def _scalars(root) -> EventMultiplexer:
    events = EventMultiplexer().AddRunsFromDirectory(str(root))
    events.Reload()
    return events


def test_csv_logger_writes_the_rows_as_metrics_csv(tmp_path):
    log = CsvLogger()
    log.open(tmp_path)
    log.write(10, [_row("train", 10, rf=1 / 3), _row("train", 10, robot="control")])
    log.close()
    lines = (tmp_path / "metrics.csv").read_text().splitlines()
    assert lines[0].split(",") == METRIC_COLUMNS
    assert lines[1].startswith("train,10,0,learner,phase_1,1,0,0.333333,-0.25,0,0.125,")
    assert lines[1].endswith(",3,12.35") and lines[2].split(",")[3] == "control"
    log.open(tmp_path, resume=(1, 11))  # the checkpoint counted one row
    assert len((tmp_path / "metrics.csv").read_text().splitlines()) == 2
    log.open(tmp_path)  # a new run in the same directory
    assert not (tmp_path / "metrics.csv").exists()


def test_tensorboard_logger_writes_the_same_numbers_per_robot(tmp_path):
    log = make_logger(LoggerConfig(name="tensorboard"))
    assert isinstance(log, TensorBoardLogger)
    log.open(tmp_path)
    log.write(10, [_row("train", 10), _row("train", 10, robot="control", phase="control")])
    log.write(20, [_row("train", 20, phase="phase_2", rf=2.0)])
    log.write(30, [_row("eval_training", 10, phase="eval_training")])
    log.close()
    ev = _scalars(tmp_path / "tensorboard")
    assert set(ev.Runs()) == {"learner_seed0", "control_seed0"}
    tags = set(ev.Runs()["learner_seed0"]["scalars"])
    numeric = [c for c in METRIC_COLUMNS if c not in ("stage", "iteration", "seed", "robot",
                                                       "phase")]
    assert {f"train/{c}" for c in numeric} | {"train/phase"} <= tags
    assert "eval_training/collisions" in tags and "eval_training/phase" not in tags
    assert [(e.step, e.value) for e in ev.Scalars("learner_seed0", "train/rf")] == [
        (10, 0.5), (20, 2.0)]
    assert [e.value for e in ev.Scalars("learner_seed0", "train/phase")] == [1, 2]
    assert "train/phase" not in ev.Runs()["control_seed0"]["scalars"]  # a control has none
    assert ev.Scalars("learner_seed0", "train/settle_time")[0].value == pytest.approx(12.3456)


def test_tensorboard_resume_drops_what_came_after_the_checkpoint(tmp_path):
    log = TensorBoardLogger()
    log.open(tmp_path)
    for step in range(10, 101, 10):
        log.write(step, [_row("train", step, rf=float(step))])
    log.close()
    resumed = TensorBoardLogger()
    resumed.open(tmp_path, resume=(5, 51))  # the checkpoint came after the log of step 50
    for step in range(60, 121, 10):
        resumed.write(step, [_row("train", step, rf=-float(step))])
    resumed.close()
    events = _scalars(tmp_path / "tensorboard").Scalars("learner_seed0", "train/rf")
    assert [e.step for e in events] == list(range(10, 121, 10))  # each step once
    assert [e.value for e in events] == [*range(10, 51, 10), *(-s for s in range(60, 121, 10))]


def test_a_run_logs_to_tensorboard_at_steps_counted_over_the_stages(tiny_cfg, tmp_path):
    from neffer.app import run_experiment

    summary = run_experiment(tiny_cfg("logger=tensorboard", "protocol.eval_iterations=20"),
                             tmp_path, progress_bar=False)
    assert not (tmp_path / "metrics.csv").exists()
    ev = _scalars(tmp_path / "tensorboard")
    assert set(ev.Runs()) == {"learner_seed0", "control_seed0", "designed_seed0"}
    train = [e.step for e in ev.Scalars("learner_seed0", "train/collisions")]
    trained = summary["runs"][0]["phase_1"]["iterations"] + summary["runs"][0]["phase_2"][
        "iterations"]
    assert train == list(range(10, trained + 1, 10))
    evals = [e.step for e in ev.Scalars("learner_seed0", "eval_heldout_easy/collisions")]
    assert evals == [trained + 20 + 10, trained + 20 + 20]  # after train and eval_training


def test_tensorboard_without_the_package_is_refused_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # import tensorboard fails
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)
    with pytest.raises(ConfigError) as err:
        build(compose_config("logger=tensorboard"))
    assert str(err.value).startswith("logger: logger=tensorboard") and TB_EXTRA in str(err.value)
    assert build(compose_config()).logger == LoggerConfig(name="csv")  # the default needs none


def test_bad_logger_values_name_the_key():
    with pytest.raises(ConfigError, match="^logger: LoggerConfig.name must be one of"):
        build(compose_config("logger.name=wandb"))
    with pytest.raises(ConfigError, match="^logger: LoggerConfig.flush_secs"):
        build(compose_config("logger.flush_secs=0"))
