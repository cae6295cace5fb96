"""Structured configs: one schema per config group, registered in Hydra's ConfigStore.

Each group in ``neffer/conf/`` (perception, sensing, world, reflexes, arena, reward, motor_map,
protocol, cnn, task) is backed by a dataclass schema, so that composition rejects an unknown key
or a wrong type with the key named. The schemas are *generated* from the objects they configure
(the ``WorldConfig`` and ``Reflexes`` dataclasses, the constructors of ``RewardFunction`` and
``MotorMap``, the settle option objects, ``ProtocolConfig``): every default lives once, in the
code of the block it belongs to, and the YAML files only name the schema and set what differs
from it. Value ranges are checked by building the objects (:func:`build`), which every run does
at start-up, before it writes anything (``neffer.app``'s start callback).
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field
from typing import Any, Optional, Union

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf

from neffer.loop import Agent
from neffer.motor_map import MotorMap
from neffer.perception import RDCNN, FastSettle, OdeintSettle, TuringParams
from neffer.perception.features import FEATURES, feature_dim
from neffer.perception.rdcnn import check_settle_options
from neffer.protocol import ProtocolConfig
from neffer.reflexes import Reflexes
from neffer.reward import RewardFunction
from neffer.tuning import BlackBoxConfig, BlackBoxTuner, Tuner, TuningConfig
from neffer.world import Layout, WorldConfig, arena_names, load_arena, parse_layout

__all__ = ["Components", "ConfigError", "SCHEMAS", "build", "compose_config", "register_configs",
           "to_plain"]


class ConfigError(ValueError):
    """A config value outside its allowed range; the message starts with the full key."""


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
    """``perception.settle``: the keyword arguments of ``RDCNN.settle`` that every solver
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
RewardSchema = _schema_of(RewardFunction, exclude=("batch_size", "dtype"))
MotorMapSchema = _schema_of(MotorMap, exclude=("batch_size", "input_dim", "dtype"))
ProtocolSchema = _schema_of(ProtocolConfig)


@dataclass
class SensingSchema:
    """``sensing``: the sensor-like inputs of the perception demo (``neffer.sensing.sensor_like``);
    the eq. (1) gammas are the world's (``world.scaling``), derived from its sensor ranges."""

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


@dataclass
class CNNSchema:
    """``cnn``: where the templates come from and what the motor map reads of their patterns.

    ``templates``: ``handset`` (the Turing templates of ``perception``, the paper's),
    ``tuned`` (those, tuned by gradient during phase 2 with the ``tuning`` options) or
    ``blackbox`` (Optuna trials over the Turing scalars during phase 2, the ``blackbox``
    options: the comparison's third arm); the last two run one seed per run. ``feature``:
    ``output`` (the paper's first-layer output), ``state`` or ``tanh``
    (``neffer.perception.features``)."""

    templates: str = "handset"
    feature: str = "output"
    tuning: Any = field(default_factory=TuningSchema)
    blackbox: Any = field(default_factory=BlackBoxSchema)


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
}
"""Config group -> schema; each is stored as ``base_<group>`` in its group."""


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
    protocol: Any = MISSING
    cnn: Any = MISSING
    seed: Any = 0
    """An int, or a list of ints: robots run in lockstep, one per seed."""
    resume: Optional[str] = None  # noqa: UP045 - OmegaConf needs Optional
    """A run directory to resume from its last checkpoint (same config required)."""


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=RootSchema)
    for group, schema in SCHEMAS.items():
        cs.store(group=group, name=f"base_{group}", node=schema)
    cs.store(group="task", name="base_demo", node=DemoSchema)
    cs.store(group="task", name="base_experiment", node=ExperimentSchema)


def to_plain(cfg: Any) -> Any:
    """A DictConfig / ListConfig as plain Python containers (resolved); other values as given."""
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def checked(group: str, build: Callable[[], Any]) -> Any:
    """Run ``build`` and re-raise a ValueError/TypeError as :class:`ConfigError` prefixed with
    the config group, so the message names the full key."""
    try:
        return build()
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{group}: {exc}") from exc


# ------------------------------------------------------------------------------------ build
_TEMPLATE_SOURCES = ("handset", "tuned", "blackbox")
_SOLVERS = {"fast": FastSettle, "odeint": OdeintSettle}


@dataclass
class Components:
    """Every block of a run, built and validated from its config (:func:`build`)."""

    net: RDCNN
    settle: dict[str, Any]
    world: WorldConfig
    layout: Layout
    eval_layouts: dict[str, Layout]
    reflexes: Reflexes
    reward: dict[str, Any]
    motor_map: dict[str, Any]
    protocol: ProtocolConfig
    seeds: list[int]
    feature: str = "output"
    tuning: TuningConfig | BlackBoxConfig | None = None
    """The tuning options where ``cnn.templates`` is ``tuned`` or ``blackbox``, else None."""

    def make_agent(self, batch_size: int) -> Agent:
        """A fresh :class:`~neffer.loop.Agent` for ``batch_size`` robots (the reflexes are
        shared; the learners are new; with tuning, the RD-CNN is a copy that its tuner owns,
        tuning robot 0, else the shared hand-set one)."""
        net, tuner = self.net, None
        if self.tuning is not None:
            net = copy.deepcopy(self.net)
            tuner = _make_tuner(net, self.tuning, self.feature, self.settle, self.seeds[0])
        width = feature_dim(self.feature, net.size)
        return Agent(reflexes=self.reflexes, net=net, settle=self.settle,
                     reward=RewardFunction(batch_size=batch_size, **self.reward),
                     motor_map=MotorMap(batch_size=batch_size, input_dim=width,
                                        **self.motor_map),
                     feature=self.feature, tuner=tuner)


def _make_tuner(net: RDCNN, options: TuningConfig | BlackBoxConfig, feature: str,
                settle: dict[str, Any], seed: int) -> Tuner | BlackBoxTuner:
    """The tuner of robot 0 for ``options`` (gradient or black-box)."""
    if isinstance(options, BlackBoxConfig):
        return BlackBoxTuner(net, options, seed=seed, robot=0)
    return Tuner(net, options, feature=feature, settle=settle, seed=seed, robot=0)


def _group(cfg: Any, key: str) -> dict[str, Any]:
    node = cfg.get(key) if isinstance(cfg, (DictConfig, Mapping)) else None
    if node is None:
        raise ConfigError(f"{key}: missing config group")
    return to_plain(node)


def _tuples(d: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def _seeds(value: Any) -> list[int]:
    seeds = value if isinstance(value, (list, tuple)) else [value]
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**63
                            for s in seeds):
        raise ConfigError(f"seed must be an int >= 0 or a non-empty list of them, got {value!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seed: the seeds of one run must differ, got {list(seeds)}")
    return list(seeds)


def build_net(perception: Mapping[str, Any]) -> RDCNN:
    """The RD-CNN of the ``perception`` group (hand-set Turing templates)."""
    p = {k: v for k, v in perception.items() if k != "settle"}
    return checked("perception", lambda: RDCNN.from_turing(
        *(p[k] for k in ("mu", "eps", "s", "d1", "d2")), size=p["size"]))


def build_settle(settle: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of ``RDCNN.settle`` from ``perception.settle``: the shared ones and
    the option object of the named solver."""
    s = dict(settle)
    name = s.pop("solver")
    if name not in _SOLVERS:
        raise ConfigError(f"perception.settle.solver must be one of {sorted(_SOLVERS)}, "
                          f"got {name!r}")
    options = {k: s.pop(k) for k in _SOLVERS}
    solver = checked(f"perception.settle.{name}", lambda: _SOLVERS[name](**options[name]))
    checked("perception.settle", lambda: check_settle_options(solver, **s))
    return {"solver": solver, **s}


def build(cfg: Any) -> Components:
    """Build and validate every block that a run uses; a bad value raises
    :class:`ConfigError` naming the key and its allowed range."""
    cnn = _group(cfg, "cnn")
    if cnn["templates"] not in _TEMPLATE_SOURCES:
        raise ConfigError(f"cnn.templates must be one of {_TEMPLATE_SOURCES}, "
                          f"got {cnn['templates']!r}")
    if cnn["feature"] not in FEATURES:
        raise ConfigError(f"cnn.feature must be one of {tuple(FEATURES)}, "
                          f"got {cnn['feature']!r}")
    perception = _group(cfg, "perception")
    net = build_net(perception)
    settle = build_settle(perception["settle"])
    # the options are checked in every run (a typo fails even where they are unused)
    options = {"tuned": checked("cnn", lambda: TuningConfig(**cnn["tuning"])),
               "blackbox": checked("cnn", lambda: BlackBoxConfig(**_tuples(cnn["blackbox"])))}
    tuning = options.get(cnn["templates"])
    if tuning is not None:
        checked("cnn", lambda: _make_tuner(copy.deepcopy(net), tuning, cnn["feature"], settle,
                                           0))
    world = checked("world", lambda: WorldConfig(**_tuples(_group(cfg, "world"))))
    layout = checked("arena", lambda: parse_layout(_group(cfg, "arena"),
                                                   robot_side=world.robot_side))
    reflexes = checked("reflexes", lambda: Reflexes(**_tuples(_group(cfg, "reflexes"))))
    protocol = checked("protocol", lambda: ProtocolConfig(**_tuples(_group(cfg, "protocol"))))
    eval_layouts = {}
    for name in protocol.eval_arenas:
        if name not in arena_names():
            raise ConfigError(f"protocol.eval_arenas: unknown arena {name!r}; known: "
                              f"{arena_names()}")
        eval_layouts[name] = checked(f"protocol.eval_arenas[{name}]", lambda n=name: load_arena(
            n, robot_side=world.robot_side))
    reward = _tuples(_group(cfg, "reward"))
    motor_map = _tuples(_group(cfg, "motor_map"))
    checked("reward", lambda: RewardFunction(batch_size=1, **reward))
    checked("motor_map", lambda: MotorMap(batch_size=1, input_dim=feature_dim(
        cnn["feature"], net.size), **motor_map))
    lo, hi = motor_map["action_low"], motor_map["action_high"]
    limits = ((-world.max_turn, world.max_turn), (-world.max_back, world.max_forward))
    for k, (name, (wlo, whi)) in enumerate(zip(("turn", "forward"), limits, strict=True)):
        if lo[k] < wlo or hi[k] > whi:
            raise ConfigError(f"motor_map.action_low/action_high: the {name} range "
                              f"[{lo[k]:g}, {hi[k]:g}] must lie within the world's "
                              f"[{wlo:g}, {whi:g}] (world.max_turn, max_back, max_forward)")
    seeds = _seeds(to_plain(cfg.get("seed", 0)))
    if tuning is not None and len(seeds) > 1:
        raise ConfigError(f"seed: cnn={cnn['templates']} tunes one robot's templates, so it "
                          f"runs one seed per run (got {seeds}); sweep the seeds with "
                          f"-m seed=...")
    return Components(net=net, settle=settle, world=world, layout=layout,
                      eval_layouts=eval_layouts, reflexes=reflexes, reward=reward,
                      motor_map=motor_map, protocol=protocol, seeds=seeds,
                      feature=cnn["feature"], tuning=tuning)


def compose_config(*overrides: str) -> DictConfig:
    """The packaged config (``neffer/conf``) with command-line style overrides, composed as
    ``python -m neffer`` composes it (for scripts, notebooks and tests)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_module(config_module="neffer.conf", version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))
