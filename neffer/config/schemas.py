"""The structured configs: one dataclass schema per config group.

Each group of the config tree (``perception``, ``sensing``, ``world``, ``reflexes``, ``arena``,
``reward``, ``motor_map``, ``navigation``, ``designed``, ``protocol``, ``cnn``, ``encoder``,
``logger``, ``eval``, ``task``) is backed by a schema, so that composition rejects an unknown
key or a wrong type with the key named. The schemas are *generated* from the objects they
configure (the ``WorldConfig``, ``Reflexes``, ``Navigation``, ``DesignedController`` and
``Encoder`` dataclasses, the constructors of ``RewardFunction`` and ``MotorMap``, the settle
option objects, ``ProtocolConfig``, ``LoggerConfig``): every default lives once, in the code of
the block it belongs to, and the YAML files only name the schema and set what differs from it.
Value ranges are checked by building the objects (:func:`neffer.config.build`).
"""

from __future__ import annotations

import dataclasses
import inspect
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field
from typing import Any, Optional, Union

from neffer.designed import DesignedController
from neffer.evaluation.suite import SuiteConfig
from neffer.evolution import EvolutionConfig
from neffer.learners.motor_map import MotorMap
from neffer.learners.reward import RewardFunction
from neffer.navigation import Navigation
from neffer.perception import Encoder, FastSettle, OdeintSettle, TuringParams
from neffer.protocol import LoggerConfig, ProtocolConfig
from neffer.reflexes import Reflexes
from neffer.tuning import BlackBoxConfig, TuningConfig
from neffer.world import WorldConfig

__all__ = ["SCHEMAS", "TASK_SCHEMAS", "RootSchema"]


# ------------------------------------------------------------------------------ schema builder
_SCALARS = (int, float, str, bool)


def _omega_type(tp: Any) -> Any:
    """The OmegaConf-typeable counterpart of a Python annotation (tuples and mappings become
    lists and dicts; nested dataclasses their schema; anything else Any)."""
    origin = typing.get_origin(tp)
    if tp in _SCALARS or tp is Any:
        return tp
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = _omega_type(args[0]) if len(args) == 1 else Any
        return Optional[inner] if inner is not Any else Any  # noqa: UP045 - OmegaConf needs it
    if origin in (tuple, list, typing.Sequence) or tp in (tuple, list):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        elem = args[0] if args and all(a == args[0] for a in args) else Any
        return list[elem] if elem in _SCALARS else list[Any]
    if origin in (dict, Mapping, typing.Mapping) or tp is dict:
        return dict[str, Any]
    if dataclasses.is_dataclass(tp):
        return _schema_of(tp)
    return Any


def _plain_default(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain_default(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain_default(v) for k, v in value.items()}
    return value


def _field(tp: Any, default: Any) -> Any:
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return field(default_factory=tp)
    default = _plain_default(default)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda d=default: _plain_default(d))
    if dataclasses.is_dataclass(default):
        return field(default_factory=lambda d=default: d)
    return field(default=default)


_SCHEMA_CACHE: dict[Any, type] = {}


def _schema_of(source: Any, *, exclude: tuple[str, ...] = (), name: str | None = None,
               extra: tuple = ()) -> type:
    """A plain (mutable) dataclass with the fields, types and defaults of ``source``: a
    dataclass (its fields) or a callable (its keyword parameters), less ``exclude``; ``extra``
    adds ``(name, type, field)`` triples."""
    key = (source, exclude, name)
    if key in _SCHEMA_CACHE:
        return _SCHEMA_CACHE[key]
    specs = []
    if dataclasses.is_dataclass(source):
        hints = typing.get_type_hints(source)
        for f in dataclasses.fields(source):
            if f.name in exclude or not f.init:
                continue
            default = f.default if f.default is not MISSING else (
                f.default_factory() if f.default_factory is not MISSING else MISSING)
            tp = _omega_type(hints[f.name])
            if dataclasses.is_dataclass(default) and dataclasses.is_dataclass(tp):
                default = tp(**{k: _plain_default(v) for k, v in
                                dataclasses.asdict(default).items()})
            specs.append((f.name, tp, _field(tp, default)))
    else:
        fn = source.__init__ if isinstance(source, type) else source
        hints = typing.get_type_hints(fn)
        for p in inspect.signature(fn).parameters.values():
            if p.name in ("self", *exclude) or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            if p.default is inspect.Parameter.empty:
                raise TypeError(f"{source.__name__}.{p.name} has no default: cannot be a config")
            tp = _omega_type(hints.get(p.name, Any))
            specs.append((p.name, tp, _field(tp, p.default)))
    schema = dataclasses.make_dataclass(name or f"{source.__name__}Schema",
                                        specs + list(extra))
    _SCHEMA_CACHE[key] = schema
    return schema


# ------------------------------------------------------------------------------ group schemas
FastSettleSchema = _schema_of(FastSettle)
OdeintSettleSchema = _schema_of(OdeintSettle)


@dataclass
class SettleSchema:
    """``perception.settle``: the keyword arguments of ``settle(net, x0)`` that every solver
    shares, the solver's name and each solver's own options (only the named one is used)."""

    solver: str = "fast"
    t_max: float = 60.0
    grad: str = "implicit"
    grad_tol: Optional[float] = None  # noqa: UP045 - OmegaConf needs Optional
    on_unsettled: str = "warn"
    fast: Any = field(default_factory=FastSettleSchema)
    odeint: Any = field(default_factory=OdeintSettleSchema)


PerceptionSchema = _schema_of(
    TuringParams, name="PerceptionSchema",
    extra=(("size", int, field(default=5)),
           ("settle", SettleSchema, field(default_factory=SettleSchema))))
WorldSchema = _schema_of(WorldConfig)
ReflexesSchema = _schema_of(Reflexes)
RewardSchema = _schema_of(RewardFunction, exclude=("batch_size", "n_cs", "dtype"))
MotorMapSchema = _schema_of(MotorMap, exclude=("batch_size", "input_dim", "dtype"))
ProtocolSchema = _schema_of(ProtocolConfig)
NavigationSchema = _schema_of(Navigation)
DesignedSchema = _schema_of(DesignedController)
LoggerSchema = _schema_of(LoggerConfig)
EvalSchema = _schema_of(SuiteConfig, name="EvalSchema")
EncoderSchema = _schema_of(Encoder)
"""``encoder``: what the motor map reads (``name``, ``neffer.perception.encoders.ENCODERS``)
and the ``random`` code's matrix seed."""


@dataclass
class SensingSchema:
    """``sensing``: the CSs the robot does without (``pruned``, names of
    ``neffer.sensing.CS_NAMES``, or of the world's ``cs_names`` where ``world.sensors`` adds
    sensors: their sensors read "none", their CNN cells stay 0, their RF weights stay 0), and
    the sensor-like inputs of the perception demo (``p_none``, ``neffer.sensing.sensor_like``).
    The eq. (1) gammas are the world's (``world.scaling``), derived from its sensor ranges."""

    pruned: list[str] = field(default_factory=list)
    p_none: float = 0.5


@dataclass
class ArenaSchema:
    """``arena``: a layout as plain data (``neffer.world.parse_layout`` validates it)."""

    size: list[float] = MISSING  # type: ignore[assignment]
    start: list[float] = MISSING  # type: ignore[assignment]
    obstacles: list[Any] = field(default_factory=list)
    targets: list[Any] = field(default_factory=list)
    name: str = "layout"
    description: str = ""


TuningSchema = _schema_of(TuningConfig, name="TuningSchema")
BlackBoxSchema = _schema_of(BlackBoxConfig, name="BlackBoxSchema")
EvolutionSchema = _schema_of(EvolutionConfig, name="EvolutionSchema")


@dataclass
class CNNSchema:
    """``cnn``: where the templates come from and what the motor map reads of their patterns.

    ``templates``: ``handset`` (the Turing templates of ``perception``, the paper's),
    ``tuned`` (those, tuned by gradient during phase 2 with the ``tuning`` options) or
    ``blackbox`` (Optuna trials over the Turing scalars during phase 2, the ``blackbox``
    options: the comparison's third arm) or ``random`` (Turing templates drawn from the run's
    seed in the Turing region about ``perception``'s: the comparison's null arm) or
    ``evolved`` (CMA-ES over the Turing region, scored by what robots learn with each
    candidate, the ``evolution`` options: ``neffer.evolution``); with tuned, blackbox and
    random templates each seed of a run has its own (``neffer.tuning.TunerBank``, a
    ``TemplateBank``). ``feature``:
    ``output`` (the paper's first-layer output), ``state`` or ``tanh``
    (``neffer.perception.features``)."""

    templates: str = "handset"
    feature: str = "output"
    tuning: Any = field(default_factory=TuningSchema)
    blackbox: Any = field(default_factory=BlackBoxSchema)
    evolution: Any = field(default_factory=EvolutionSchema)


@dataclass
class DemoSchema:
    """``task=demo``: the perception demo (settle sensor-like inputs, report the vocabulary)."""

    name: str = "demo"
    n_inputs: int = 2000
    chunk: int = 250
    gallery: int = 24
    top: int = 10


@dataclass
class ExperimentSchema:
    """``task=experiment``: the paper's two-phase experiment (``neffer.protocol``)."""

    name: str = "experiment"


SCHEMAS: dict[str, type] = {
    "perception": PerceptionSchema, "sensing": SensingSchema, "world": WorldSchema,
    "reflexes": ReflexesSchema, "arena": ArenaSchema, "reward": RewardSchema,
    "motor_map": MotorMapSchema, "protocol": ProtocolSchema, "cnn": CNNSchema,
    "navigation": NavigationSchema, "designed": DesignedSchema, "logger": LoggerSchema,
    "eval": EvalSchema, "encoder": EncoderSchema,
}
"""Config group -> schema; each is stored as ``base_<group>`` in its group."""

TASK_SCHEMAS: dict[str, type] = {"demo": DemoSchema, "experiment": ExperimentSchema}
"""Option of the ``task`` group -> schema; each is stored as ``base_<option>`` in ``task``."""


@dataclass
class RootSchema:
    """The top-level keys beside the groups."""

    task: Any = MISSING
    perception: Any = MISSING
    sensing: Any = MISSING
    world: Any = MISSING
    reflexes: Any = MISSING
    arena: Any = MISSING
    reward: Any = MISSING
    motor_map: Any = MISSING
    navigation: Any = MISSING
    designed: Any = MISSING
    protocol: Any = MISSING
    cnn: Any = MISSING
    encoder: Any = MISSING
    logger: Any = MISSING
    eval: Any = MISSING
    seed: Any = 0
    """An int, or a list of ints: robots run in lockstep, one per seed."""
    threads: int = 1
    """torch's intra-op threads for the run (``torch.set_num_threads``): 1 suits a sweep whose
    jobs share the cores (docs/performance.md)."""
    figures: bool = True
    """Write the run's figures (``rf_weights.png``, ``learning_curves.png``, the trajectories,
    ``evaluation_paths.png``); false: only its data files (the study scripts' runs, whose docs
    draw their own figures from the data)."""
    resume: Optional[str] = None  # noqa: UP045 - OmegaConf needs Optional
    """A run directory to continue from its last checkpoint, with the run's own overrides."""
