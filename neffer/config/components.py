"""Every block of a run, built and validated from the composed config.

:func:`build` builds the RD-CNN, the settle options, the encoder (what the motor map reads),
the world, the arenas, the reflexes, the learners' options, the protocol, the logger, the seeds
and the tuning options of a config, and raises :class:`ConfigError` naming the key where a
value is out of range; every run does it at start-up, before it writes anything
(``neffer.app``'s start callback).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from neffer.config.arenas import arena_names, load_arena
from neffer.config.groups import to_plain
from neffer.designed import DesignedController
from neffer.evaluation.suite import SuiteConfig
from neffer.evolution import EvolutionConfig
from neffer.learners.motor_map import MotorMap
from neffer.learners.reward import RewardFunction
from neffer.loop import Agent
from neffer.navigation import Navigation
from neffer.perception import RDCNN, Encoder, FastSettle, OdeintSettle, TemplateBank
from neffer.perception.features import FEATURES
from neffer.perception.settle import check_settle_options
from neffer.perception.turing import random_region_scalars, read_turing
from neffer.protocol import LoggerConfig, ProtocolConfig
from neffer.protocol.loggers import require_tensorboard
from neffer.reflexes import Reflexes
from neffer.sensing import pruned_mask
from neffer.tuning import BlackBoxConfig, BlackBoxTuner, Tuner, TunerBank, TuningConfig
from neffer.world import Layout, WorldConfig, parse_layout

__all__ = ["Components", "ConfigError", "build", "build_net", "build_settle", "checked",
           "default_components"]


class ConfigError(ValueError):
    """A config value outside its allowed range; the message starts with the full key."""


def checked(group: str, build: Callable[[], Any]) -> Any:
    """Run ``build`` and re-raise a ValueError/TypeError as :class:`ConfigError` prefixed with
    the config group, so the message names the full key."""
    try:
        return build()
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{group}: {exc}") from exc


_TEMPLATE_SOURCES = ("handset", "tuned", "blackbox", "random", "evolved")
_TUNED = ("tuned", "blackbox", "evolved")
"""The template sources that tune the templates (through the settled pattern)."""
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
    navigation: Navigation
    designed: DesignedController
    protocol: ProtocolConfig
    seeds: list[int]
    feature: str = "output"
    encoder: Encoder = field(default_factory=Encoder)
    """What the motor map reads (``encoder``)."""
    tuning: TuningConfig | BlackBoxConfig | None = None
    """The tuning options where ``cnn.templates`` is ``tuned`` or ``blackbox``, else None."""
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    """Where the metrics go (``logger=csv`` or ``logger=tensorboard``)."""
    pruned: tuple[str, ...] = ()
    """The CSs every robot does without (``sensing.pruned``)."""
    suite: SuiteConfig = field(default_factory=lambda: SuiteConfig(name="none", arenas=(),
                                                                   layouts=0))
    """The suite the trained robots are evaluated on (``eval``)."""
    suite_arenas: dict[str, Layout] = field(default_factory=dict)
    """The suite's named arenas, loaded."""
    threads: int = 1
    """torch's intra-op threads (``threads``)."""
    figures: bool = True
    """Whether the run writes its figures (``figures``)."""
    templates: str = "handset"
    """Where the templates come from (``cnn.templates``)."""
    evolution: EvolutionConfig | None = None
    """The search's options where ``cnn.templates`` is ``evolved`` (``neffer.evolution``): the
    run's ``net`` is its start until the search has run."""

    def make_agent(self, batch_size: int) -> Agent:
        """A fresh :class:`~neffer.loop.Agent` for ``batch_size`` robots (the reflexes are
        shared; the learners are new). With tuning, each learner's RD-CNN is a copy that its
        own tuner owns (seeded by its seed; several seeds: a :class:`~neffer.tuning.TunerBank`
        and the bank of their nets). A ``net`` that is a ``TemplateBank`` of K robots (one
        per seed: random templates of several seeds; or trained robots' own) repeats over
        the batch: robot ``j`` perceives as the bank's robot ``j % K``, as the protocol
        repeats its seeds over its groups. Else every robot perceives with the shared
        ``net``."""
        net, tuner, n = self.net, None, len(self.seeds)
        if self.tuning is not None:
            tuners = [_make_tuner(copy.deepcopy(self.net), self.tuning, self.feature,
                                  self.settle, seed, self.world.afferent_cells, robot=i)
                      for i, seed in enumerate(self.seeds)]
            tuner = tuners[0] if n == 1 else TunerBank(tuners, torch.arange(batch_size) % n)
            net = tuner.net
        elif isinstance(net, TemplateBank) and net.batch_size != batch_size:
            net = net.select(torch.arange(batch_size) % net.batch_size)
        width = self.encoder.dim(self.feature, net.size, len(self.world.cs_names))
        return Agent(reflexes=self.reflexes, net=net, settle=self.settle,
                     reward=RewardFunction(batch_size=batch_size,
                                           n_cs=len(self.world.cs_names), **self.reward),
                     motor_map=MotorMap(batch_size=batch_size, input_dim=width,
                                        **self.motor_map),
                     feature=self.feature, encoder=self.encoder, tuner=tuner,
                     navigation=self.navigation, designed=self.designed)


def _make_tuner(net: RDCNN, options: TuningConfig | BlackBoxConfig, feature: str,
                settle: dict[str, Any], seed: int,
                cells: dict[str, Any] | None = None, robot: int = 0) -> Tuner | BlackBoxTuner:
    """The tuner of robot ``robot`` for ``options`` (gradient or black-box); ``cells``: the
    robot's afferent cells where they are not the paper's."""
    if isinstance(options, BlackBoxConfig):
        return BlackBoxTuner(net, options, seed=seed, robot=robot)
    return Tuner(net, options, feature=feature, settle=settle, seed=seed, robot=robot,
                 cells=cells)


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


def random_net(net: RDCNN, seed: int) -> RDCNN:
    """An RD-CNN with Turing templates drawn from ``seed`` in the Turing region about
    ``net``'s (``cnn.templates=random``, the null arm of the comparison:
    ``neffer.perception.turing.random_region_scalars``), from a generator of its own (the
    run's other random streams are untouched)."""
    reference = read_turing(net.A, net.z, owner="cnn.templates=random").tensor()
    drawn = random_region_scalars(reference, torch.Generator().manual_seed(seed))
    return RDCNN.from_turing(*drawn.tolist(), size=net.size).to(net.A.dtype)


def build_settle(settle: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of ``settle(net, x0)`` from ``perception.settle``: the shared ones and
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


def _check_encoder(encoder: Encoder, templates: str, perception: Mapping[str, Any]) -> None:
    """The encoder fits the run: ``no_diffusion`` reads an RD-CNN without diffusion, and the
    tuners tune the templates through the settled pattern the motor map reads."""
    if encoder.spec.uncoupled and (perception["d1"] != 0 or perception["d2"] != 0):
        raise ConfigError(f"perception.d1, perception.d2: encoder={encoder.name} reads an "
                          f"RD-CNN without spatial coupling, so both must be 0 (the option "
                          f"sets them; leave them unset), got d1={perception['d1']!r}, "
                          f"d2={perception['d2']!r}")
    if templates in _TUNED and encoder.name != "turing":
        why = ("both tuners tune D1 and D2 too, which would move them off 0"
               if encoder.needs_settle else
               "this code reads no settled pattern, so the templates would change nothing "
               "the motor map reads")
        raise ConfigError(f"encoder: cnn={templates} tunes the templates through the settled "
                          f"pattern the motor map reads (encoder=turing); with "
                          f"encoder={encoder.name} {why}. Use cnn=handset with this encoder")


def _arena_file(name: str, config_dirs: Sequence[str | Path],
                key: str = "protocol.eval_arenas") -> str | Path:
    """Where the arena ``name`` of ``protocol.eval_arenas`` is: a shipped arena's name as
    given, else ``<dir>/arena/<name>.yaml`` of the first extra config directory that has it
    (the order of Hydra's search path, where the shipped tree comes first)."""
    if name in arena_names():
        return name
    for d in config_dirs:
        path = Path(d) / "arena" / f"{name}.yaml"
        if path.is_file():
            return path
    dirs = ", ".join(str(Path(d) / "arena") for d in config_dirs)
    also = f" and the .yaml files in {dirs}" if dirs else ""
    raise ConfigError(f"{key}: unknown arena {name!r}; known: "
                      f"{arena_names()}{also}")


@functools.lru_cache(maxsize=64)
def _arena(where: str | Path, robot_side: float, mtime: float) -> Layout:
    """An arena file, loaded once per file, version (``mtime``) and robot size: every run
    builds its arenas at start-up, and a sweep or a test session builds many runs."""
    return load_arena(where, robot_side=robot_side)


def _load_arena(where: str | Path, robot_side: float) -> Layout:
    path = Path(where) if not isinstance(where, str) or where not in arena_names() else None
    mtime = path.stat().st_mtime if path is not None and path.exists() else 0.0
    return _arena(where, robot_side, mtime)


def build(cfg: Any, *, config_dirs: Sequence[str | Path] = ()) -> Components:
    """Build and validate every block that a run uses; a bad value raises
    :class:`ConfigError` naming the key and its allowed range. ``config_dirs``: the run's
    extra config directories (``--config-dir``), whose ``arena/`` files
    ``protocol.eval_arenas`` may name beside the shipped arenas."""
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
    # a run's config from before the encoder group had none: it read the settled pattern
    encoder = checked("encoder", lambda: Encoder(**_group(cfg, "encoder"))) if (
        "encoder" in cfg) else Encoder()
    _check_encoder(encoder, cnn["templates"], perception)
    # the options are checked in every run (a typo fails even where they are unused)
    options = {"tuned": checked("cnn", lambda: TuningConfig(**cnn["tuning"])),
               "blackbox": checked("cnn", lambda: BlackBoxConfig(**_tuples(cnn["blackbox"])))}
    evolution = checked("cnn.evolution", lambda: EvolutionConfig(**cnn.get("evolution", {})))
    tuning = options.get(cnn["templates"])
    if tuning is not None:
        checked("cnn", lambda: _make_tuner(copy.deepcopy(net), tuning, cnn["feature"], settle,
                                           0))
    world = checked("world", lambda: WorldConfig(**_tuples(_group(cfg, "world"))))
    layout = checked("arena", lambda: parse_layout(_group(cfg, "arena"),
                                                   robot_side=world.robot_side))
    reflexes = checked("reflexes", lambda: Reflexes(**_tuples(_group(cfg, "reflexes"))))
    protocol = checked("protocol", lambda: ProtocolConfig(**_tuples(_group(cfg, "protocol"))))
    navigation = checked("navigation", lambda: Navigation(**_group(cfg, "navigation")))
    if navigation.policy == "scripted" and navigation.scripted_turn > world.max_turn:
        # the world would clip it: the arm would turn less than it says
        raise ConfigError(f"navigation.scripted_turn: {navigation.scripted_turn:g} degrees "
                          f"exceeds the world's largest turn, world.max_turn="
                          f"{world.max_turn:g}")
    designed = checked("designed", lambda: DesignedController(**_group(cfg, "designed")))
    eval_layouts = {}
    for name in protocol.eval_arenas:
        where = _arena_file(name, config_dirs)
        eval_layouts[name] = checked(f"protocol.eval_arenas[{name}]", lambda w=where: _load_arena(
            w, world.robot_side))
    suite = checked("eval", lambda: SuiteConfig(**_tuples(_group(cfg, "eval")))) if (
        "eval" in cfg) else SuiteConfig(name="none", arenas=(), layouts=0)
    suite_arenas = {}
    for name in suite.arenas:
        where = _arena_file(name, config_dirs, key="eval.arenas")
        suite_arenas[name] = checked(f"eval.arenas[{name}]", lambda w=where: _load_arena(
            w, world.robot_side))
    logger = checked("logger", lambda: LoggerConfig(**_group(cfg, "logger")))
    if logger.name == "tensorboard":
        try:
            require_tensorboard()
        except ImportError as exc:
            raise ConfigError(f"logger: {exc}") from exc
    reward = _tuples(_group(cfg, "reward"))
    motor_map = _tuples(_group(cfg, "motor_map"))
    checked("reward", lambda: RewardFunction(batch_size=1, **reward))
    checked("motor_map", lambda: MotorMap(batch_size=1, input_dim=encoder.dim(
        cnn["feature"], net.size, len(world.cs_names)), **motor_map))
    lo, hi = motor_map["action_low"], motor_map["action_high"]
    limits = ((-world.max_turn, world.max_turn), (-world.max_back, world.max_forward))
    for k, (name, (wlo, whi)) in enumerate(zip(("turn", "forward"), limits, strict=True)):
        if lo[k] < wlo or hi[k] > whi:
            raise ConfigError(f"motor_map.action_low/action_high: the {name} range "
                              f"[{lo[k]:g}, {hi[k]:g}] must lie within the world's "
                              f"[{wlo:g}, {whi:g}] (world.max_turn, max_back, max_forward)")
    pruned = tuple(_group(cfg, "sensing").get("pruned", ()))
    try:
        pruned_mask(pruned, cs_names=world.cs_names)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    seeds = _seeds(to_plain(cfg.get("seed", 0)))
    threads = cfg.get("threads", 1)
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 256:
        raise ConfigError(f"threads must be an int in [1, 256] (torch's intra-op threads), "
                          f"got {threads!r}")
    figures = cfg.get("figures", True)
    if not isinstance(figures, bool):
        raise ConfigError(f"figures must be true or false (write the run's figures), "
                          f"got {figures!r}")
    if cnn["templates"] == "evolved":
        checked("cnn.evolution", lambda: evolution.check_apart(seeds, suite))
        try:
            evolution.require_cmaes()
        except ImportError as exc:
            raise ConfigError(f"cnn: {exc}") from exc
    else:
        evolution = None
    if cnn["templates"] == "random":  # a template set per seed, drawn from the seed
        nets = [random_net(net, seed) for seed in seeds]
        net = nets[0] if len(nets) == 1 else TemplateBank(nets, torch.arange(len(nets)))
    return Components(net=net, settle=settle, world=world, layout=layout,
                      eval_layouts=eval_layouts, reflexes=reflexes, reward=reward,
                      motor_map=motor_map, navigation=navigation, designed=designed,
                      protocol=protocol, seeds=seeds,
                      feature=cnn["feature"], encoder=encoder, tuning=tuning, logger=logger,
                      pruned=pruned,
                      suite=suite, suite_arenas=suite_arenas, threads=threads,
                      figures=figures, templates=cnn["templates"], evolution=evolution)


@functools.cache
def _default_config() -> DictConfig:
    from omegaconf import OmegaConf

    from neffer.config.groups import compose_config

    cfg = compose_config()
    OmegaConf.set_readonly(cfg, True)  # shared by every call: nothing may change it
    return cfg


def default_components() -> Components:
    """The blocks of the packaged experiment config (``python -m neffer`` with no overrides),
    built anew at each call (its own RD-CNN, world config, options), for code that takes built
    blocks and has no config of its own (``neffer.envs.NavigationOptions``). The composition
    runs once per process (about a second); a build takes tens of milliseconds."""
    return build(_default_config())

