"""neffer: learning efference in CNNs for perception-based navigation control, in PyTorch.

One module per block of the paper (Fig. 1):

- ``neffer.sensing``: eq. (1) scaling and the afferent map onto the CNN (§2.1-2.2, Fig. 2b)
- ``neffer.perception``: the two-layer RD-CNN, its settle and its gradients (§2.2), and what
  the motor map reads (``Encoder``: the settled pattern, the paper's, or a code without it)
- ``neffer.world``: the pymunk arena, the square robot and its sensors (§2.1, §3)
- ``neffer.reflexes``: the unconditioned responses (§2.3)
- ``neffer.learners``: the reward function the robot learns, eqs. (2)-(7) (``reward``), and
  the motor map that associates patterns with actions, §2.3 (``motor_map``)
- ``neffer.navigation``: where and how the motor map acts in phase 2, and what the afferent
  map shows of the target (the departures from the paper, docs/learners.md)
- ``neffer.designed``: the hand-designed controller, the ceiling learning is measured against
- ``neffer.policies``: what acts where no reflex fires (the motor map, the designed
  controller, a module of one's own), the face the loop and the evaluation ask
- ``neffer.loop``: one sensing-perception-action iteration of B robots (§2, Fig. 1)
- ``neffer.protocol``: the two-phase experiment, evaluation and control (§3)
- ``neffer.evaluation``: frozen robots on suites of many layouts and start poses, the
  normalised scores and the field's statistics (``python -m neffer.evaluate``)
- ``neffer.tuning``: gradient tuning of the RD-CNN's templates through the settled pattern,
  and the black-box (Optuna) arm it is compared with (docs/tuning.md)
- ``neffer.evolution``: templates evolved for learnability, CMA-ES over the Turing region
  scored by whole protocol runs (``cnn=evolved``)
- ``neffer.envs``: the task as a Gymnasium environment, on the same loop (docs/envs.md)
- ``neffer.viz``: pictures of the arena, runs, patterns and the summary plots
- ``neffer.config`` / ``neffer.app``: structured configs and the Hydra entry point
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what the names are, for type checkers and readers
    from neffer._rng import (
        RobotRNG,
    )
    from neffer.config.arenas import arena_names, load_arena
    from neffer.designed import (
        DesignedController,
    )
    from neffer.evaluation import (
        Entrant,
        Episode,
        Evaluation,
        SuiteConfig,
        build_suite,
        evaluate_experiment,
        load_run,
        run_suite,
    )
    from neffer.evolution import Evolution, EvolutionConfig, EvolutionResult
    from neffer.learners.motor_map import (
        MotorMap,
    )
    from neffer.learners.reward import (
        RewardFunction,
    )
    from neffer.loop import (
        Agent,
        Iteration,
        Loop,
        Modes,
        Perception,
    )
    from neffer.navigation import (
        MAP_ACTS,
        Navigation,
    )
    from neffer.perception import (
        DEFAULT_TURING,
        ENCODERS,
        RDCNN,
        Encoder,
        FastSettle,
        NotSettledError,
        OdeintSettle,
        Settled,
        TemplateBank,
        TemplateError,
        TuringLayer,
        TuringParams,
        TuringRegion,
        TuringReport,
        region_scalars,
        region_theta,
        turing_analysis,
        turing_templates,
        winner_change_fraction,
    )
    from neffer.perception.features import (
        FEATURES,
        feature_dim,
        pattern_feature,
    )
    from neffer.perception.settle import settle
    from neffer.policies import (
        NO_POLICY,
        Decision,
        DesignedPolicy,
        ModulePolicy,
        MotorMapPolicy,
        Observation,
        Policy,
        ScriptedPolicy,
    )
    from neffer.protocol import (
        CLAIMS,
        PRUNE_RULES,
        RF_KEYS,
        STOP_RULES,
        Experiment,
        Interrupted,
        ProtocolConfig,
        ResumeError,
        claims_hold,
    )
    from neffer.protocol.summary import RunRecord, SegmentRecord, Summary, SummaryError
    from neffer.reflexes import (
        US_NONE,
        US_PROXIMITY,
        ReflexAction,
        Reflexes,
    )
    from neffer.sensing import (
        AFFERENT_CELLS,
        AFFERENT_MODES,
        CS_NAMES,
        OBSTACLE_SENSORS,
        TARGET_SENSORS,
        TARGET_WEIGHTS,
        Scaling,
        afferent_map,
        cs_vector,
        pruned_mask,
        scale,
        scale_readings,
        sensor_like,
    )
    from neffer.tuning import (
        BlackBoxConfig,
        BlackBoxTuner,
        FullTemplates,
        PolicyObjective,
        ProbeObjective,
        ReadoutObjective,
        RegionScalars,
        ReplayBuffer,
        Tuner,
        TunerBank,
        TuningConfig,
        TuringScalars,
        load_templates,
        save_templates,
    )
    from neffer.world import (
        SENSOR_PLACES,
        TRAINING_LAYOUT_SEEDS,
        LayoutError,
        Reading,
        StepResult,
        World,
        WorldBatch,
        WorldConfig,
        parse_layout,
        random_layout,
    )

_EXPORTS: dict[str, str] = {
    "RobotRNG": "neffer._rng",
    "DesignedController": "neffer.designed",
    "Entrant": "neffer.evaluation",
    "Episode": "neffer.evaluation",
    "Evaluation": "neffer.evaluation",
    "SuiteConfig": "neffer.evaluation",
    "build_suite": "neffer.evaluation",
    "evaluate_experiment": "neffer.evaluation",
    "load_run": "neffer.evaluation",
    "run_suite": "neffer.evaluation",
    "MotorMap": "neffer.learners.motor_map",
    "RewardFunction": "neffer.learners.reward",
    "Agent": "neffer.loop",
    "Iteration": "neffer.loop",
    "Loop": "neffer.loop",
    "Modes": "neffer.loop",
    "Perception": "neffer.loop",
    "MAP_ACTS": "neffer.navigation",
    "Navigation": "neffer.navigation",
    "DEFAULT_TURING": "neffer.perception",
    "ENCODERS": "neffer.perception",
    "RDCNN": "neffer.perception",
    "TemplateBank": "neffer.perception",
    "Encoder": "neffer.perception",
    "FastSettle": "neffer.perception",
    "NotSettledError": "neffer.perception",
    "OdeintSettle": "neffer.perception",
    "Settled": "neffer.perception",
    "settle": "neffer.perception.settle",
    "TemplateError": "neffer.perception",
    "TuringLayer": "neffer.perception",
    "TuringParams": "neffer.perception",
    "TuringRegion": "neffer.perception",
    "region_scalars": "neffer.perception",
    "region_theta": "neffer.perception",
    "TuringReport": "neffer.perception",
    "turing_analysis": "neffer.perception",
    "turing_templates": "neffer.perception",
    "winner_change_fraction": "neffer.perception",
    "FEATURES": "neffer.perception.features",
    "feature_dim": "neffer.perception.features",
    "pattern_feature": "neffer.perception.features",
    "NO_POLICY": "neffer.policies",
    "Decision": "neffer.policies",
    "DesignedPolicy": "neffer.policies",
    "ModulePolicy": "neffer.policies",
    "MotorMapPolicy": "neffer.policies",
    "Observation": "neffer.policies",
    "Policy": "neffer.policies",
    "ScriptedPolicy": "neffer.policies",
    "CLAIMS": "neffer.protocol",
    "PRUNE_RULES": "neffer.protocol",
    "RF_KEYS": "neffer.protocol",
    "STOP_RULES": "neffer.protocol",
    "Experiment": "neffer.protocol",
    "Interrupted": "neffer.protocol",
    "ProtocolConfig": "neffer.protocol",
    "ResumeError": "neffer.protocol",
    "claims_hold": "neffer.protocol",
    "RunRecord": "neffer.protocol.summary",
    "SegmentRecord": "neffer.protocol.summary",
    "Summary": "neffer.protocol.summary",
    "SummaryError": "neffer.protocol.summary",
    "US_NONE": "neffer.reflexes",
    "US_PROXIMITY": "neffer.reflexes",
    "ReflexAction": "neffer.reflexes",
    "Reflexes": "neffer.reflexes",
    "AFFERENT_CELLS": "neffer.sensing",
    "AFFERENT_MODES": "neffer.sensing",
    "CS_NAMES": "neffer.sensing",
    "OBSTACLE_SENSORS": "neffer.sensing",
    "TARGET_SENSORS": "neffer.sensing",
    "TARGET_WEIGHTS": "neffer.sensing",
    "Scaling": "neffer.sensing",
    "afferent_map": "neffer.sensing",
    "cs_vector": "neffer.sensing",
    "pruned_mask": "neffer.sensing",
    "scale": "neffer.sensing",
    "scale_readings": "neffer.sensing",
    "sensor_like": "neffer.sensing",
    "BlackBoxConfig": "neffer.tuning",
    "Evolution": "neffer.evolution",
    "EvolutionConfig": "neffer.evolution",
    "EvolutionResult": "neffer.evolution",
    "BlackBoxTuner": "neffer.tuning",
    "FullTemplates": "neffer.tuning",
    "PolicyObjective": "neffer.tuning",
    "ReadoutObjective": "neffer.tuning",
    "ProbeObjective": "neffer.tuning",
    "RegionScalars": "neffer.tuning",
    "ReplayBuffer": "neffer.tuning",
    "Tuner": "neffer.tuning",
    "TunerBank": "neffer.tuning",
    "TuningConfig": "neffer.tuning",
    "TuringScalars": "neffer.tuning",
    "load_templates": "neffer.tuning",
    "save_templates": "neffer.tuning",
    "SENSOR_PLACES": "neffer.world",
    "TRAINING_LAYOUT_SEEDS": "neffer.world",
    "LayoutError": "neffer.world",
    "Reading": "neffer.world",
    "StepResult": "neffer.world",
    "World": "neffer.world",
    "WorldBatch": "neffer.world",
    "WorldConfig": "neffer.world",
    "arena_names": "neffer.config.arenas",
    "load_arena": "neffer.config.arenas",
    "parse_layout": "neffer.world",
    "random_layout": "neffer.world",
}
"""Public name -> the module it lives in. The names load on first use (PEP 562), so that
``python -m neffer --version`` and ``--help`` answer without importing torch."""

__version__ = "0.1.0"

__all__ = [
    # sensing
    "OBSTACLE_SENSORS", "TARGET_SENSORS", "TARGET_WEIGHTS", "CS_NAMES", "AFFERENT_CELLS",
    "AFFERENT_MODES", "Scaling", "scale",
    "cs_vector", "scale_readings", "afferent_map", "sensor_like", "pruned_mask",
    # perception
    "RDCNN", "TemplateBank", "settle", "Settled", "NotSettledError", "TemplateError",
    "TuringParams",
    "TuringReport", "DEFAULT_TURING", "turing_analysis", "turing_templates", "FastSettle",
    "OdeintSettle",
    "FEATURES", "feature_dim", "pattern_feature", "TuringLayer", "Encoder", "ENCODERS",
    "winner_change_fraction", "TuringRegion", "region_scalars", "region_theta",
    # world
    "World", "WorldBatch", "WorldConfig", "Reading", "StepResult", "SENSOR_PLACES",
    "LayoutError", "load_arena", "parse_layout", "random_layout", "arena_names",
    "TRAINING_LAYOUT_SEEDS",
    # reflexes
    "Reflexes", "ReflexAction", "US_NONE", "US_PROXIMITY",
    # reward function and motor map
    "RewardFunction", "MotorMap",
    # navigation and the designed controller
    "Navigation", "MAP_ACTS", "DesignedController",
    # policies and evaluation
    "Policy", "Decision", "Observation", "MotorMapPolicy", "ScriptedPolicy", "DesignedPolicy",
    "ModulePolicy", "NO_POLICY", "SuiteConfig", "Episode", "Entrant", "Evaluation",
    "build_suite", "run_suite", "evaluate_experiment", "load_run",
    # loop and protocol
    "Agent", "Iteration", "Loop", "Modes", "Perception", "RobotRNG", "Experiment", "ProtocolConfig",
    "Interrupted", "ResumeError", "CLAIMS", "RF_KEYS", "claims_hold", "PRUNE_RULES",
    "STOP_RULES", "Summary", "RunRecord", "SegmentRecord", "SummaryError",
    # tuning
    "Tuner", "TuningConfig", "FullTemplates", "TuringScalars", "RegionScalars", "PolicyObjective",
    "ReadoutObjective", "ProbeObjective", "ReplayBuffer", "BlackBoxTuner", "BlackBoxConfig",
    "TunerBank", "save_templates", "load_templates",
    # evolution
    "Evolution", "EvolutionConfig", "EvolutionResult",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
