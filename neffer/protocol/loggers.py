"""Where a run's metrics go: the ``logger`` config group.

Every ``protocol.log_every`` iterations the experiment hands its logger one row per active
robot (the columns :data:`~neffer.protocol.records.METRIC_COLUMNS`) through one small
interface, :class:`MetricsLogger`:

- :class:`CsvLogger` (``logger=csv``, the default): ``metrics.csv`` in the run directory;
- :class:`TensorBoardLogger` (``logger=tensorboard``, extra ``tb``): TensorBoard event files of
  the same numbers under ``tensorboard/<robot>_seed<seed>/`` (one TensorBoard run per robot,
  so the learner, its control and the designed controller share each chart), tagged
  ``<stage>/<column>``, at the iteration counted over the stages (train, then each
  evaluation) as the global step.

Both resume where the checkpoint stands: the CSV keeps the rows written before it, the event
files purge what was logged after it.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neffer._checks import check_int, check_one_of
from neffer.protocol.records import METRIC_COLUMNS, METRICS, truncate_csv

__all__ = ["LOGGERS", "TB_EXTRA", "CsvLogger", "LoggerConfig", "MetricsLogger",
           "TensorBoardLogger", "make_logger", "require_tensorboard"]

TB_EXTRA = "pip install 'neffer[tb]'"
"""What installs the TensorBoard writer (the ``tb`` extra)."""

_FORMATS = {"rf": ".6g", "drf": ".6g", "settle_time": ".4g"}
"""How ``metrics.csv`` writes its float columns (and every RF weight ``m_<name>``: .6g)."""


def _format(column: str) -> str | None:
    return ".6g" if column.startswith("m_") else _FORMATS.get(column)

_TEXT = frozenset({"stage", "iteration", "seed", "robot", "phase"})
"""The columns that say which robot and when; the others are the scalars of TensorBoard."""


@dataclass(frozen=True)
class LoggerConfig:
    """The ``logger`` group: ``name`` ``csv`` (``metrics.csv``) or ``tensorboard`` (event
    files under ``tensorboard/``); ``flush_secs``: how often the TensorBoard writers flush
    while the run goes on (they flush at every checkpoint and at the end as well)."""

    name: str = "csv"
    flush_secs: int = 30

    def __post_init__(self) -> None:
        check_one_of("LoggerConfig", "name", self.name, tuple(LOGGERS))
        check_int("LoggerConfig", "flush_secs", self.flush_secs, 1, 10**6)


class MetricsLogger:
    """Where the metrics rows of a run go. :meth:`open` once per run (a new run, or a resumed
    one at the checkpoint's ``rows`` and ``step``), :meth:`write` every ``log_every``
    iterations, :meth:`flush` at each checkpoint, :meth:`close` at the end."""

    output = ""
    """What it writes in the run directory, for the run's closing message."""
    columns: list[str] = METRIC_COLUMNS
    """The columns of a row (``neffer.protocol.records.metric_columns``), set by :meth:`open`."""

    def open(self, run_dir: Path, *, resume: tuple[int, int] | None = None,
             columns: Sequence[str] = METRIC_COLUMNS) -> None:
        """Start writing into ``run_dir``: ``resume`` None starts anew (an older run's files
        go), else ``(rows, step)``: keep the first ``rows`` rows and drop what was logged from
        the global step ``step`` on. ``columns``: a row's (default :data:`METRIC_COLUMNS`,
        the paper's sensors)."""
        raise NotImplementedError

    def write(self, step: int, rows: Sequence[Sequence[Any]]) -> None:
        """Log ``rows`` (each in the order of :attr:`columns`) at the global ``step``."""
        raise NotImplementedError

    def flush(self) -> None:
        """Put everything written so far on disk."""

    def close(self) -> None:
        """Flush and release the files."""
        self.flush()


class CsvLogger(MetricsLogger):
    """``metrics.csv``: a header, then one row per robot every ``log_every`` iterations."""

    output = METRICS

    def __init__(self) -> None:
        self.path: Path | None = None

    def open(self, run_dir: Path, *, resume: tuple[int, int] | None = None,
             columns: Sequence[str] = METRIC_COLUMNS) -> None:
        self.columns = list(columns)
        self.path = Path(run_dir) / METRICS
        if resume is None:
            self.path.unlink(missing_ok=True)
        else:
            truncate_csv(self.path, resume[0])

    def write(self, step: int, rows: Sequence[Sequence[Any]]) -> None:
        import csv

        new = not self.path.exists()
        # appended and closed at each call: a row written is on disk, whatever stops the run
        with self.path.open("a", newline="") as fh:
            writer = csv.writer(fh)
            if new:
                writer.writerow(self.columns)
            formats = [_format(c) for c in self.columns]
            writer.writerows([[v if f is None else format(v, f)
                               for f, v in zip(formats, row, strict=True)]
                              for row in rows])


class TensorBoardLogger(MetricsLogger):
    """TensorBoard event files: a run per robot (``tensorboard/<robot>_seed<seed>/``), a scalar
    per numeric column tagged ``<stage>/<column>`` (``train/phase``: the learner's phase, 1 or
    2) at the global step. Needs the ``tensorboard`` package (extra ``tb``)."""

    output = "tensorboard/"
    DIRNAME = "tensorboard"

    def __init__(self, flush_secs: int = 30) -> None:
        self.flush_secs = flush_secs
        self.root: Path | None = None
        self.purge_step: int | None = None
        self._writers: dict[str, Any] = {}

    def open(self, run_dir: Path, *, resume: tuple[int, int] | None = None,
             columns: Sequence[str] = METRIC_COLUMNS) -> None:
        require_tensorboard()
        self.columns = list(columns)
        self.root = Path(run_dir) / self.DIRNAME
        if resume is None:
            shutil.rmtree(self.root, ignore_errors=True)
            self.purge_step = None
        else:
            # every robot's run purges what it logged after the checkpoint, also one that
            # logs nothing more
            self.purge_step = resume[1]
            if self.root.is_dir():
                for d in sorted(p for p in self.root.iterdir() if p.is_dir()):
                    self._writer(d.name)

    def _writer(self, run: str) -> Any:
        if run not in self._writers:
            from torch.utils.tensorboard import SummaryWriter

            self._writers[run] = SummaryWriter(str(self.root / run), flush_secs=self.flush_secs,
                                               purge_step=self.purge_step)
        return self._writers[run]

    def write(self, step: int, rows: Sequence[Sequence[Any]]) -> None:
        for row in rows:
            r = dict(zip(self.columns, row, strict=True))
            w = self._writer(f"{r['robot']}_seed{r['seed']}")
            stage = r["stage"]
            if stage == "train" and str(r["phase"]).startswith("phase_"):
                w.add_scalar("train/phase", int(str(r["phase"])[len("phase_"):]), step)
            for c in self.columns:
                if c not in _TEXT:
                    w.add_scalar(f"{stage}/{c}", float(r[c]), step)

    def flush(self) -> None:
        for w in self._writers.values():
            w.flush()

    def close(self) -> None:
        for w in self._writers.values():
            w.close()
        self._writers = {}


LOGGERS = {"csv": CsvLogger, "tensorboard": TensorBoardLogger}
"""``logger.name`` -> its class."""


def require_tensorboard() -> None:
    """Raise ImportError, saying how to install it, where TensorBoard's writer does not
    import (the ``tensorboard`` package is missing)."""
    try:
        import tensorboard  # noqa: F401
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"logger=tensorboard writes TensorBoard event files and needs the "
                          f"tensorboard package, which is not installed: {TB_EXTRA}") from exc


def make_logger(config: LoggerConfig) -> MetricsLogger:
    """The logger of ``config``."""
    if config.name == "tensorboard":
        return TensorBoardLogger(flush_secs=config.flush_secs)
    return CsvLogger()
