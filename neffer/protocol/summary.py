"""What a run keeps of itself: ``summary.json`` as typed records, and what is read from them.

A run of the app (one job: the experiment of paper §3 on one or more seeds) writes one
``summary.json``. Its records, from the outside in:

- ``Summary``: the job. Its seeds, one ``RunRecord`` per seed, the aggregate over seeds, the
  verdict, the job's wall time, the templates it ended with, whether it is partial (and where
  it stopped), the tuner's totals and the suite's evaluation where there are any;
- ``RunRecord``: one seed's run. The RF weights at the end and at the phase switch, which of
  Fig. 4's claims hold (and the names of those that fail), the phase switch, the CSs pruned,
  the motor map's winners, and one ``SegmentRecord`` per segment;
- ``SegmentRecord``: one robot over one segment: ``phase_1``, ``phase_2``, ``control`` and
  ``designed`` (the reflex-only control's and the designed controller's training), and per
  frozen-evaluation arena ``eval_<arena>``, ``control_eval_<arena>``, ``designed_eval_<arena>``:
  its counts of targets and collisions, their rates per 1000 iterations, the distinct
  patterns, the cells visited, the settle statistics, the updates, the contacts per sensor.

``Summary.read(path)`` is the one way in (``neffer.collect``, ``experiments/*.py``):
``Summary.to_json()`` the one way out (the app). :func:`summary_schema` is the JSON schema of
the file (``docs/summary.schema.json`` is it, written by ``python -m neffer.protocol.summary``).
A ``summary.json`` written before the schema had its version (no ``schema`` key) reads the
same, with the failed claims derived from the claims.

The verdict of a run without a suite, per arena of its frozen evaluation, is here too
(:func:`arena_verdicts`, :func:`verdict_lines`); the suite's verdict is the evaluation's
(``neffer.evaluation.trained.verdict``).
"""

from __future__ import annotations

import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from neffer.protocol.config import CLAIMS

__all__ = ["SCHEMA_VERSION", "SUMMARY", "SegmentRecord", "RunRecord",
           "Summary", "SummaryError", "aggregate", "arena_verdicts", "verdict_lines",
           "failed_claims", "strict_json", "summary_schema"]

SUMMARY = "summary.json"
SCHEMA_VERSION = 2
"""The version of ``summary.json``'s layout, saved as its ``schema`` key (2: a run record may
hold its seed's own ``templates`` and ``tuning``)."""

RATES = ("targets_per_1000", "collisions_per_1000", "cells_visited")
"""The per-segment numbers :func:`aggregate` averages over seeds."""


class SummaryError(ValueError):
    """A ``summary.json`` that is not a run's summary, or a record missing a field; the
    message names the file and the field."""


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class SegmentRecord:
    """One robot over one segment of the protocol (module docstring): counts, rates per 1000
    iterations, the vocabulary and settle statistics (None where the code reads no settled
    pattern), the cells of ``CELL_PX`` side visited, the learners' updates, the contacts per
    obstacle sensor and the segment's wall time. The control's training segment also keeps
    its RF weights and claims at the end."""

    iterations: int
    targets: int
    collisions: int
    targets_per_1000: float
    collisions_per_1000: float
    distinct_patterns: int | None
    cells_visited: int
    settle_time_mean: float | None
    settle_time_max: float | None
    unsettled: int | None
    rf_updates: int
    mm_updates: int
    contacts_per_sensor: dict[str, int]
    wall_time_s: float
    rf_weights: dict[str, float] | None = None
    claims: dict[str, bool] | None = None

    def to_json(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if self.rf_weights is None:  # only the control's training segment has these
            del out["rf_weights"], out["claims"]
        return out


@dataclass(frozen=True)
class RunRecord:
    """One seed's run (module docstring). ``segments``: segment name -> its record, in the
    order the run wrote them; ``job``: the ``Summary`` it belongs to (its templates, tuning,
    wall time), not saved with the run."""

    seed: int
    rf_weights: dict[str, float]
    claims: dict[str, bool]
    phase_switch_iteration: int
    phase1_reached_rf_updates: bool
    phase1_stop: str
    phase1_rf_update_count: int
    phase1_rf_weights: dict[str, float]
    pruned: list[str]
    motor_map_winners: int
    segments: dict[str, SegmentRecord]
    claims_failed: list[str] = field(default_factory=list)
    templates: dict[str, Any] | None = None
    """This seed's templates where each seed of the job has its own (tuned, searched or
    random templates of a lockstep run; the job's ``templates`` say ``per_seed``); None
    where the seeds share the job's (:attr:`final_templates` reads either)."""
    tuning: dict[str, Any] | None = None
    """This seed's tuner's totals where each seed has its own tuner; None where the job's
    ``tuning`` holds the one (:attr:`tuning_totals` reads either)."""
    job: Summary | None = field(default=None, compare=False, repr=False)

    def segment(self, name: str) -> SegmentRecord:
        """The record of segment ``name``; a ``KeyError`` naming the segments there are."""
        try:
            return self.segments[name]
        except KeyError:
            raise KeyError(f"seed {self.seed} has no segment {name!r}; it has "
                           f"{list(self.segments)}") from None

    def get(self, name: str) -> SegmentRecord | None:
        """The record of segment ``name``, None where the run has none."""
        return self.segments.get(name)

    @property
    def eval_arenas(self) -> list[str]:
        """The arenas of the protocol's frozen evaluation, in the order the run holds them."""
        return [k[len("eval_"):] for k in self.segments if k.startswith("eval_")]

    @property
    def final_templates(self) -> dict[str, Any]:
        """What this seed's templates were at the end: its own where it has them, else its
        job's."""
        if self.templates is not None:
            return self.templates
        if self.job is None:
            raise SummaryError(f"seed {self.seed}: a run record read on its own has no job, "
                               "so no templates")
        return self.job.templates

    @property
    def tuning_totals(self) -> dict[str, Any] | None:
        """What this seed's tuner did: its own totals where it has them, else its job's
        (None: nothing tuned)."""
        if self.tuning is not None or self.job is None:
            return self.tuning
        return self.job.tuning

    @property
    def control(self) -> SegmentRecord | None:
        """The reflex-only control's training segment (with its RF weights and claims)."""
        return self.segments.get("control")

    def to_json(self) -> dict[str, Any]:
        # the segments sit at the run's top level (``run["phase_2"]``), between its scalars
        # and the two keys the protocol adds last
        tail = ("motor_map_winners", "claims_failed")
        own = ("templates", "tuning")  # written where the seed has its own
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)
                               if f.name not in ("segments", "job", *tail, *own)}
        out.update((name, seg.to_json()) for name, seg in self.segments.items())
        out.update((k, getattr(self, k)) for k in tail)
        out.update((k, getattr(self, k)) for k in own if getattr(self, k) is not None)
        return out


_RUN_KEYS = {f.name for f in fields(RunRecord)} - {"segments", "job"}


@dataclass(frozen=True)
class Summary:
    """A job's ``summary.json`` (module docstring). ``runs``: one ``RunRecord`` per seed;
    ``aggregate``: :func:`aggregate` of them; ``verdict``: on the suite
    (``neffer.evaluation.trained.verdict``) or per arena (:func:`arena_verdicts`);
    ``templates``: where the templates came from and what they ended as; ``tuning``: the
    tuner's totals (tuned runs); ``evaluation``: the suite's report without its episodes
    (``evaluation.json`` has them); ``stopped_at``/``interrupted``: where and why a partial
    run stopped. ``run_dir``: the folder it was read from (not saved)."""

    seeds: list[int]
    runs: list[RunRecord]
    aggregate: dict[str, Any]
    wall_time_s: float
    templates: dict[str, Any]
    partial: bool
    verdict: dict[str, Any] | None = None
    tuning: dict[str, Any] | None = None
    evaluation: dict[str, Any] | None = None
    stopped_at: dict[str, Any] | None = None
    interrupted: str | None = None
    run_dir: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for r in self.runs:  # each seed's run knows its job (templates, tuning, wall time)
            object.__setattr__(r, "job", self)

    # ------------------------------------------------------------------------- in and out
    @classmethod
    def from_runs(cls, runs: Sequence[Mapping[str, Any]], **job: Any) -> Summary:
        """The summary of a job from its seeds' summaries as the protocol gives them
        (``Experiment.summaries``: dicts of the on-disk form) and the job's own fields; the
        aggregate and the failed claims are derived here."""
        records = [_run_from_json(r, "runs") for r in runs]
        return cls(seeds=[r.seed for r in records], runs=records,
                   aggregate=aggregate(records), **job)

    @classmethod
    def from_json(cls, data: Mapping[str, Any], source: str = "summary") -> Summary:
        """Read a summary's JSON object; a ``SummaryError`` naming ``source`` and the field
        where it is not one."""
        if not isinstance(data, Mapping) or data.get("layout") != "runs":
            layout = data.get("layout") if isinstance(data, Mapping) else type(data).__name__
            raise SummaryError(f"{source}: not an experiment summary (layout {layout!r}, "
                               f"expected 'runs')")
        version = data.get("schema", 0)
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise SummaryError(f"{source}: schema {version!r} is newer than this neffer "
                               f"reads (up to {SCHEMA_VERSION}); upgrade neffer")
        known = {f.name for f in fields(cls)} - {"runs", "run_dir", "aggregate"}
        runs = [_run_from_json(r, f"{source}: runs[{i}]") for i, r in
                enumerate(_required(data, "runs", source))]
        job = {k: data[k] for k in known if k in data}
        for k in ("seeds", "wall_time_s", "templates", "partial"):
            _required(data, k, source)
        agg = data.get("aggregate") or aggregate(runs)
        return cls(runs=runs, aggregate=agg, **job)

    @classmethod
    def read(cls, path: str | Path) -> Summary:
        """The summary in ``path`` (a ``summary.json`` or the run folder holding one)."""
        path = Path(path)
        if path.is_dir():
            path = path / SUMMARY
        if not path.is_file():
            raise SummaryError(f"{path}: no such file (a run folder has its {SUMMARY} once "
                               "its training has ended or been interrupted)")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise SummaryError(f"{path}: not JSON ({exc})") from None
        summary = cls.from_json(data, str(path))
        object.__setattr__(summary, "run_dir", path.parent)
        return summary

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``summary.json`` (:func:`summary_schema`)."""
        out: dict[str, Any] = {"schema": SCHEMA_VERSION, "layout": "runs",
                               "seeds": list(self.seeds),
                               "runs": [r.to_json() for r in self.runs],
                               "aggregate": self.aggregate}
        for f in fields(self):
            if f.name in ("seeds", "runs", "aggregate", "run_dir"):
                continue
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = value
        return out

    def write(self, path: str | Path) -> dict[str, Any]:
        """Write the summary into ``path`` as strict JSON (NaN as ``null``); return what was
        written."""
        data = strict_json(self.to_json())
        Path(path).write_text(json.dumps(data, indent=2, allow_nan=False))
        return data



def strict_json(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, +-inf: a statistic without data) as None,
    so that ``json.dumps(..., allow_nan=False)`` writes strict JSON (``null``)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def _required(data: Mapping[str, Any], key: str, source: str) -> Any:
    if key not in data:
        raise SummaryError(f"{source}: missing field {key!r}")
    return data[key]


def _segment_from_json(data: Mapping[str, Any], source: str) -> SegmentRecord:
    names = {f.name: f for f in fields(SegmentRecord)}
    missing = [n for n, f in names.items() if f.default is MISSING and n not in data]
    values = {k: data[k] for k in names if k in data}
    for key in ("targets", "collisions"):  # summaries written before the counts were saved
        if key in missing and f"{key}_per_1000" in data and "iterations" in data:
            values[key] = round(data[f"{key}_per_1000"] * data["iterations"] / 1000)
            missing.remove(key)
    if missing:
        raise SummaryError(f"{source}: segment record missing {missing}")
    return SegmentRecord(**values)


def _is_segment(value: Any) -> bool:
    return isinstance(value, Mapping) and "targets_per_1000" in value and "iterations" in value


def _run_from_json(data: Mapping[str, Any], source: str) -> RunRecord:
    if not isinstance(data, Mapping):
        raise SummaryError(f"{source}: a run record is an object, got {type(data).__name__}")
    segments = {k: _segment_from_json(v, f"{source}.{k}") for k, v in data.items()
                if k not in _RUN_KEYS and _is_segment(v)}
    values = {k: data[k] for k in _RUN_KEYS if k in data}
    required = {f.name for f in fields(RunRecord) if f.default is MISSING
                and f.default_factory is MISSING} - {"segments"}
    missing = sorted(required - set(values))
    if missing:
        raise SummaryError(f"{source}: run record missing {missing}")
    if "claims_failed" not in values:  # written before the failed claims were saved
        values["claims_failed"] = failed_claims(values["claims"])
    return RunRecord(segments=segments, **values)


# --------------------------------------------------------------------------- derived
def aggregate(runs: Sequence[RunRecord]) -> dict[str, Any]:
    """Across the seeds of a job: the fraction of seeds where each claim of Fig. 4 holds, and
    per segment the mean targets and collisions per 1000 iterations and cells visited (None
    without data)."""
    def mean(values: list[Any]) -> float | None:
        vals = [v for v in values if v is not None and not math.isnan(v)]
        return sum(vals) / len(vals) if vals else None

    out: dict[str, Any] = {"seeds": len(runs), "claims_fraction": {
        k: sum(r.claims[k] for r in runs) / len(runs) for k in CLAIMS} if runs else {}}
    for seg in (runs[0].segments if runs else {}):
        out[seg] = {m: mean([getattr(r.segment(seg), m) for r in runs]) for m in RATES}
    return out


def failed_claims(claims: Mapping[str, bool]) -> list[str]:
    """The claims of Fig. 4 that do not hold (``claims``: key -> held), by their names
    (``CLAIMS``)."""
    return [CLAIMS[k] for k, held in claims.items() if not held]


def arena_verdicts(run: RunRecord, arenas: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Per arena of the protocol's frozen evaluation (one episode each; ``arenas``: None for
    all the run has), whether learning paid on this seed (more targets than the reflex-only
    control and no more collisions), with the counts and the reason, as ``summary.json``
    keeps them (``verdict``)."""
    out = []
    for a in run.eval_arenas if arenas is None else arenas:
        lr, ct = run.get(f"eval_{a}"), run.get(f"control_eval_{a}")
        if lr is None or ct is None or not lr.iterations:
            continue
        dz = run.get(f"designed_eval_{a}")
        n = lr.iterations
        more = lr.targets_per_1000 > ct.targets_per_1000
        no_more = lr.collisions_per_1000 <= ct.collisions_per_1000
        reason = (f"{'more' if more else 'no more'} targets ({lr.targets} against the "
                  f"control's {ct.targets}) {'and' if more == no_more else 'but'} "
                  f"{'no more' if no_more else 'more'} collisions ({lr.collisions} against "
                  f"{ct.collisions}) in {n} iterations; one target is {1000 / n:.1f} per 1000 "
                  "here")

        def counts(s: SegmentRecord) -> dict[str, int]:
            return {"targets": s.targets, "collisions": s.collisions,
                    "iterations": s.iterations}

        def rates(s: SegmentRecord) -> list[float]:
            return [s.targets_per_1000, s.collisions_per_1000]

        out.append({"arena": a, "paid": more and no_more, "reason": reason,
                    "learner": counts(lr), "control": counts(ct),
                    "designed": counts(dz) if dz else None,
                    "rates": {"learner": rates(lr), "control": rates(ct),
                              "designed": rates(dz) if dz else None}})
    return out


def verdict_lines(run: RunRecord, arenas: Sequence[str] | None = None) -> list[str]:
    """Lines saying, per arena, the learner's frozen targets and collisions per 1000
    iterations against its reflex-only control's (and the designed controller's), whether
    learning paid on this seed and why (:func:`arena_verdicts`)."""
    lines = []
    for v in arena_verdicts(run, arenas):
        (lt, lc), (ct, cc) = v["rates"]["learner"], v["rates"]["control"]
        dz = v["rates"]["designed"]
        ceiling = f"; designed {dz[0]:.1f} / {dz[1]:.1f}" if dz else ""
        lines.append(f"  {v['arena']:<14} learner {lt:5.1f} targets, {lc:5.1f} collisions per "
                     f"1000; control {ct:.1f} / {cc:.1f}{ceiling}: learning "
                     f"{'paid' if v['paid'] else 'did not pay'}")
        lines.append(f"  {'':<14} because: {v['reason']}")
    return lines


# ---------------------------------------------------------------------------- schema
def _type_schema(tp: Any) -> dict[str, Any]:
    origin, args = get_origin(tp), get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [_type_schema(a) for a in args if a is not type(None)]
        one = inner[0] if len(inner) == 1 else {"anyOf": inner}
        return {"anyOf": [one, {"type": "null"}]} if type(None) in args else one
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer"}
    if tp is float:  # NaN and inf are written as null (``strict_json``)
        return {"type": ["number", "null"]}
    if tp is str:
        return {"type": "string"}
    if tp is Any:
        return {}
    if origin in (list, Sequence):
        return {"type": "array", "items": _type_schema(args[0]) if args else {}}
    if origin in (dict, Mapping):
        return {"type": "object", "additionalProperties": _type_schema(args[1])
                if args else {}}
    if isinstance(tp, type) and hasattr(tp, "__dataclass_fields__"):
        return {"$ref": f"#/$defs/{tp.__name__}"}
    raise TypeError(f"summary_schema: no JSON type for {tp!r}")


def _record_schema(cls: type, skip: Sequence[str] = ()) -> dict[str, Any]:
    hints = get_type_hints(cls)
    props = {f.name: _type_schema(hints[f.name]) for f in fields(cls) if f.name not in skip}
    required = [f.name for f in fields(cls) if f.name not in skip and f.default is MISSING
                and f.default_factory is MISSING]
    return {"type": "object", "description": " ".join((cls.__doc__ or "").split("\n\n")[0].split()),
            "properties": props, "required": required}


def summary_schema() -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of ``summary.json``, derived from the records' fields
    so that the two cannot disagree. A run's segments sit at its top level, under their
    names (``phase_2``, ``eval_training``, ...)."""
    run = _record_schema(RunRecord, skip=("segments", "job"))
    run["additionalProperties"] = {"$ref": "#/$defs/SegmentRecord"}
    run["required"] = [k for k in run["required"] if k != "claims_failed"]
    top = _record_schema(Summary, skip=("run_dir",))
    top["properties"] = {"schema": {"type": "integer", "maximum": SCHEMA_VERSION},
                         "layout": {"const": "runs"}, **top["properties"]}
    top["properties"]["runs"] = {"type": "array", "items": {"$ref": "#/$defs/RunRecord"}}
    top["required"] = ["layout", *top["required"]]
    top["additionalProperties"] = False
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://github.com/neffer/neffer/docs/summary.schema.json",
            "title": "neffer summary.json", **top,
            "$defs": {"RunRecord": run, "SegmentRecord": {
                **_record_schema(SegmentRecord), "additionalProperties": False}}}


if __name__ == "__main__":  # python -m neffer.protocol.summary > docs/summary.schema.json
    print(json.dumps(summary_schema(), indent=1))
