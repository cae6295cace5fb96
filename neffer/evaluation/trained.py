"""A trained run's robots on a suite: the learner, its reflex-only control and its designed
robot of every seed, frozen, on the same episodes; what goes into ``evaluation.json``.

:func:`evaluate_experiment` runs them (one lockstep batch, ``neffer.evaluation.run_suite``);
:func:`report` turns the records into the normalised scores, the primary endpoint and the
verdict per level; :func:`load_run` brings back a finished run's robots from its directory
(``python -m neffer.evaluate``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from neffer.evaluation.runner import Entrant, Evaluation, run_suite
from neffer.evaluation.scores import MIN_GAP, normalise, primary_endpoint, t_interval
from neffer.evaluation.suite import Episode, SuiteConfig, build_suite, levels_of
from neffer.loop import Agent

__all__ = ["EVALUATION", "GROUP_POLICY", "TrainedRun", "evaluate_experiment",
           "experiment_entrants", "frozen_agents", "load_run", "report", "shown_episodes",
           "suite_episodes",
           "table_lines", "verdict_lines", "write_outputs", "write_report"]

EVALUATION = "evaluation.json"

GROUP_POLICY: dict[str, str | None] = {"learner": "motor_map", "control": None,
                                       "designed": "designed"}
"""The policy each robot of an experiment acts by, frozen (the control: none, the explorative
move); the learner's is the run's ``navigation.policy`` (:func:`experiment_entrants`'s
``learner``), the motor map by default."""


REFERENCES = ("control", "designed")
"""The robots every suite is scored against (:mod:`neffer.evaluation.scores`)."""


def experiment_entrants(seeds: Sequence[int], groups: Sequence[str],
                        learner: str | None = None) -> list[Entrant]:
    """The entrants of an experiment's batch: robot ``g * n + i`` is group ``groups[g]`` of
    ``seeds[i]``; then, per seed, each reference robot (:data:`REFERENCES`) the run did not
    train, of no row (neither reads what a run learns, so one that did not train is the same
    robot as one that did). ``learner``: the policy the learner acts by
    (``Agent.learner_policy``; default :data:`GROUP_POLICY`'s, the motor map)."""
    n = len(seeds)
    policy = dict(GROUP_POLICY) if learner is None else {**GROUP_POLICY, "learner": learner}
    trained = [Entrant(group, int(seed), g * n + i, policy[group])
               for g, group in enumerate(groups) for i, seed in enumerate(seeds)]
    return trained + [Entrant(group, int(seed), None, policy[group])
                      for group in REFERENCES if group not in groups for seed in seeds]


def frozen_agents(parts: Any, net: torch.nn.Module) -> Callable[[int], Agent]:
    """``make_agent(B)`` for frozen robots of a run built from ``parts``
    (:class:`~neffer.config.Components`) whose RD-CNN is ``net`` (the hand-set one, or the
    templates a tuner left): nothing tunes."""
    frozen = dataclasses.replace(parts, tuning=None, net=net)
    return frozen.make_agent


def suite_episodes(parts: Any, suite: SuiteConfig | None = None,
                   arenas: Mapping[str, Any] | None = None) -> list[Episode]:
    """The episodes of ``suite`` (default the run's ``eval``) in the run's world."""
    suite = parts.suite if suite is None else suite
    arenas = parts.suite_arenas if arenas is None else arenas
    return build_suite(suite, parts.world, lambda name: arenas[name])


def shown_episodes(episodes: Sequence[Episode], levels: int = 4) -> set[int]:
    """The indices of the first episode of each of the first ``levels`` levels: the episodes
    whose paths the evaluation keeps for its picture."""
    first: dict[str, int] = {}
    for e, ep in enumerate(episodes):
        first.setdefault(ep.level, e)
    return set(list(first.values())[:levels])


def evaluate_experiment(parts: Any, agent: Agent, pruned: torch.Tensor | None,
                        seeds: Sequence[int], groups: Sequence[str],
                        episodes: Sequence[Episode], *, paths: int = 4,
                        progress_bar: bool = False) -> Evaluation:
    """Every robot of a trained experiment (its ``agent``, the CSs each does without) on
    ``episodes``, frozen; the paths of the first seed's robots are kept on the first episode
    of up to ``paths`` levels. The learner acts by the policy it trained by
    (``Agent.learner_policy``)."""
    shown = shown_episodes(episodes, paths)
    entrants = experiment_entrants(seeds, groups, agent.learner_policy)
    index = {id(ep): e for e, ep in enumerate(episodes)}
    return run_suite(frozen_agents(parts, agent.net), entrants, episodes, parts.world,
                     trained=agent, pruned=pruned,
                     keep_paths=lambda i, ep: (entrants[i].seed == seeds[0]
                                               and index[id(ep)] in shown),
                     progress_bar=progress_bar)


def _level_verdict(records: Sequence[Mapping[str, Any]], scores: Mapping[tuple, Any],
                   gaps: Mapping[str, Any], level: str) -> dict[str, Any]:
    """The learner's normalised score on one level: the t interval over seeds (the mean of
    the level's layouts per seed), or with one seed over the level's episodes (each the
    learner's targets minus its control's on the same episode, over the layout's gap)."""
    learner = [r for r in records if r["agent"] == "learner" and r["level"] == level]
    seeds = sorted({r["seed"] for r in learner})
    if len(seeds) >= 2:
        per_seed = []
        for s in seeds:
            vals = [v for (a, seed, lay), v in scores.items()
                    if a == "learner" and seed == s and gaps[lay]["level"] == level
                    and v is not None]
            if vals:
                per_seed.append(sum(vals) / len(vals))
        est, over = t_interval(per_seed), "seeds"
    else:
        control = {(r["seed"], r["layout"], r["start"]): r for r in records
                   if r["agent"] == "control" and r["level"] == level}
        diffs = []
        for r in learner:
            c = control.get((r["seed"], r["layout"], r["start"]))
            gap = gaps[r["layout"]]["gap"]
            if c is not None and gap >= MIN_GAP:
                diffs.append((r["targets_per_1000"] - c["targets_per_1000"]) / gap)
        est, over = t_interval(diffs), "episodes"
    return {**est, "over": over}


def report(evaluation: Evaluation, suite: SuiteConfig) -> dict[str, Any]:
    """What ``evaluation.json`` holds: the suite, its episodes, the policy each agent acted
    by (``policies``: the name in ``Agent.policies``, None for the explorative move), one
    record per entrant x episode (with the normalised scores of its seed and layout), the
    denominators, the primary endpoint (on the procedural levels) and per level and agent
    the means and the learner's normalised score with its interval (:func:`_level_verdict`)."""
    records = [dict(r) for r in evaluation.records]
    episodes = [{"layout": ep.layout.name, "level": ep.level, "start": ep.start_index,
                 "pose": list(ep.start), "iterations": ep.iterations,
                 "layout_seed": ep.layout_seed} for ep in evaluation.episodes]
    levels = levels_of(evaluation.episodes)
    procedural = list(dict.fromkeys(ep.level for ep in evaluation.episodes
                                    if ep.layout_seed is not None))
    agents = list(dict.fromkeys(r["agent"] for r in records))
    policies = {en.agent: en.policy for en in evaluation.entrants}
    out: dict[str, Any] = {"suite": dataclasses.asdict(suite), "episodes": episodes,
                           "agents": agents, "policies": policies, "levels": levels,
                           "procedural_levels": procedural}
    by_level: dict[str, Any] = {}
    for level in levels:
        rows = [r for r in records if r["level"] == level]
        by_level[level] = {}
        for a in agents:
            mine = [r for r in rows if r["agent"] == a]
            by_level[level][a] = {
                **{m: sum(r[m] for r in mine) / max(1, len(mine))
                   for m in ("targets_per_1000", "collisions_per_1000", "cells_visited")},
                # the counts the rates come from: what a reader weighs a verdict by
                "episodes": len(mine), **{m: sum(r[m] for r in mine)
                                          for m in ("iterations", "targets", "collisions")}}
    if {"control", "designed"} <= set(agents):
        norm = normalise(records)
        score = {(s["agent"], s["seed"], s["layout"]): s for s in norm["scores"]}
        for r in records:
            s = score[(r["agent"], r["seed"], r["layout"])]
            r["targets_score"], r["collision_ratio"] = s["targets_score"], s["collision_ratio"]
        out["scores"] = norm["scores"]
        out["denominators"] = norm["denominators"]
        out["fallback_layouts"] = norm["fallback_layouts"]
        out["collision_fallback_layouts"] = norm["collision_fallback_layouts"]
        if "learner" in agents:
            targets = {k: v["targets_score"] for k, v in score.items()}
            ratio = {k: v["collision_ratio"] for k, v in score.items()}
            for level in levels:
                by_level[level]["learner_score"] = _level_verdict(
                    records, targets, norm["denominators"], level)
                ratios = [v for (a, _, lay), v in ratio.items() if a == "learner"
                          and norm["denominators"][lay]["level"] == level and v is not None]
                by_level[level]["learner_collision_ratio"] = (
                    sum(ratios) / len(ratios) if ratios else None)
            if procedural:
                out["primary_endpoint"] = primary_endpoint(norm["scores"], procedural)
    out["by_level"] = by_level
    out["records"] = records
    return out


OUTCOMES = ("learning paid", "learning cost targets", "no effect shown", "no score")
"""What :func:`verdict` says per level: the learner's score interval above 0, below 0,
containing 0, or no score (the designed controller finds no more targets than the reflexes)."""


def _counts(v: Mapping[str, Any], agent: str) -> str:
    c = v.get(agent) or {}
    if "iterations" not in c:
        return ""
    return (f"{agent} {c['targets']} targets and {c['collisions']} collisions in "
            f"{c['iterations']} iterations")


def verdict(rep: Mapping[str, Any]) -> dict[str, Any]:
    """The verdict of a run on its suite (``rep``: :func:`report`), saved in ``summary.json``
    (``verdict``) and printed: per level the learner's normalised targets score with its 95%
    t interval, its collisions relative to its control's, the outcome (:data:`OUTCOMES`) and
    the reason, with the counts it rests on (episodes, iterations, targets and collisions of
    the learner, its control and the designed controller)."""
    levels: dict[str, Any] = {}
    for level in rep["levels"]:
        v = rep["by_level"][level]
        est = v.get("learner_score")
        if est is None:
            continue
        counts = "; ".join(c for c in (_counts(v, a) for a in ("learner", "control",
                                                                  "designed")) if c)
        if est["n"] == 0:
            levels[level] = {"outcome": "no score", "score": None, "lo": None, "hi": None,
                             "n": 0, "over": est["over"], "collision_ratio": None,
                             "reason": "the designed controller finds no more targets than "
                                       f"the reflexes here ({counts})", "counts": {}}
            continue
        lo, hi = est["lo"], est["hi"]
        if lo == lo and lo > 0:
            outcome, why = "learning paid", "the score's interval lies above 0"
        elif hi == hi and hi < 0:
            outcome, why = "learning cost targets", "the score's interval lies below 0"
        elif lo == lo:
            outcome, why = "no effect shown", "the score's interval contains 0"
        else:
            outcome, why = "no effect shown", f"one {est['over'][:-1]}: no interval"
        ratio = v.get("learner_collision_ratio")
        levels[level] = {
            "outcome": outcome, "score": est["mean"], "lo": lo, "hi": hi, "n": est["n"],
            "over": est["over"], "collision_ratio": ratio,
            "reason": f"{why} ({counts})" if counts else why,
            "counts": {a: {k: v[a][k] for k in ("episodes", "iterations", "targets",
                                                  "collisions")}
                       for a in ("learner", "control", "designed")
                       if a in v and "iterations" in v[a]}}
    return {"suite": rep["suite"]["name"], "episodes": len(rep["episodes"]), "levels": levels}


def verdict_lines(rep: Mapping[str, Any]) -> list[str]:
    """:func:`verdict` as lines: per level the score with its interval, the collisions
    relative to the control's, the outcome, and the reason with its counts."""
    lines = []
    for level, v in verdict(rep)["levels"].items():
        if v["score"] is None:
            lines.append(f"  {level:<16} no score: {v['reason']}")
            continue
        lo, hi = v["lo"], v["hi"]
        ratio = v["collision_ratio"]
        col = f"; collisions {ratio:.2f}x the control's" if ratio is not None else ""
        interval = f"[{lo:+.2f}, {hi:+.2f}]" if lo == lo else "[n/a]"
        lines.append(f"  {level:<16} score {v['score']:+.2f} {interval} over {v['n']} "
                     f"{v['over']}{col}: {v['outcome']}")
        lines.append(f"  {'':<16} because {v['reason']}")
    return lines


def write_report(path: Path, rep: Mapping[str, Any]) -> Path:
    """Write ``rep`` as strict JSON (a statistic without data is ``null``)."""
    from neffer.protocol.summary import strict_json

    path.write_text(json.dumps(strict_json(dict(rep)), indent=1, allow_nan=False))
    return path


@dataclass
class TrainedRun:
    """A finished run's robots, brought back from its directory (:func:`load_run`)."""

    run_dir: Path
    config: Any
    """The run's composed config (its ``.hydra/config.yaml``)."""
    parts: Any
    """Its blocks (:class:`~neffer.config.Components`)."""
    agent: Agent
    """The trained agent of the whole batch (learners, controls, designed robots)."""
    pruned: torch.Tensor | None
    """(B, C) the CSs each robot does without."""
    seeds: list[int]
    groups: list[str]


def load_run(run_dir: str | Path, overrides: Sequence[str] = ()) -> TrainedRun:
    """The trained robots of the finished run in ``run_dir`` (its ``checkpoint.pt``, its
    ``.hydra/config.yaml`` and, for tuned templates, its ``templates.pt``); ``overrides``
    (``eval=full``, ``eval.starts=2``) change the run's ``eval`` group only. Raises
    ``FileNotFoundError`` naming what is missing, ``ValueError`` for a run that has not
    finished training."""
    from omegaconf import OmegaConf

    from neffer.config import CONF_DIR, build, compose_config
    from neffer.perception import TemplateBank
    from neffer.protocol.checkpoint import CHECKPOINT, read_checkpoint
    from neffer.tuning import load_templates
    from neffer.tuning.bank import TEMPLATES_DIR

    run_dir = Path(run_dir)
    config_file = run_dir / ".hydra" / "config.yaml"
    if not run_dir.is_dir():
        raise FileNotFoundError(f"neffer.evaluate: no such run directory {run_dir}")
    for f in (config_file, run_dir / CHECKPOINT):
        if not f.is_file():
            raise FileNotFoundError(f"neffer.evaluate: {run_dir} has no {f.relative_to(run_dir)}"
                                    f" (not a run directory of python -m neffer)")
    bad = [o for o in overrides if not o.split("=", 1)[0].lstrip("+").startswith("eval")]
    if bad:
        raise ValueError(f"neffer.evaluate: only the eval group can be overridden (eval=NAME, "
                         f"eval.KEY=VALUE), got {bad}")
    cfg = OmegaConf.load(config_file)
    choice = [o for o in overrides if o.startswith("eval=")]
    known = sorted(p.name[:-len(".yaml")] for p in (CONF_DIR / "eval").iterdir()
                   if p.name.endswith(".yaml"))
    for c in choice:
        if c[len("eval="):] not in known:
            raise ValueError(f"{c}: no such suite; the eval group's options are {known}")
    keys = [o for o in overrides if not o.startswith("eval=")]
    base = choice or ([] if "eval" in cfg else ["eval=light"])
    if base or keys:
        composed = compose_config(*base, *keys) if base else None
        if composed is None:
            composed_eval = OmegaConf.merge(cfg.eval, OmegaConf.from_dotlist(
                [k[len("eval."):] for k in keys]))
        else:
            composed_eval = composed.eval
        OmegaConf.set_struct(cfg, False)
        cfg.eval = composed_eval
    parts = build(cfg)
    state = read_checkpoint(run_dir / CHECKPOINT)
    seeds = [int(s) for s in state["seeds"]]
    groups = (["learner"] + (["control"] if parts.protocol.control else [])
              + (["designed"] if parts.protocol.designed else []))
    progress = state["progress"]
    end = progress["end"]
    stages = 1 + len(parts.eval_layouts) + 1  # train, the protocol's evaluations
    if int(progress["stage"]) < 1 or (end < 0).any():
        raise ValueError(f"neffer.evaluate: the run in {run_dir} has not finished training "
                         f"(stage {int(progress['stage'])} of {stages}); resume it first")
    net = parts.net
    if parts.tuning is not None or parts.evolution is not None:  # the templates it ended with
        own = [run_dir / TEMPLATES_DIR / f"seed{s}.pt" for s in seeds]
        if len(seeds) > 1 and parts.tuning is not None:  # each seed tuned its own
            for f in own:
                if not f.is_file():
                    raise FileNotFoundError(f"neffer.evaluate: {run_dir} has no "
                                            f"{f.relative_to(run_dir)} (its training has "
                                            "not finished)")
            net = TemplateBank([load_templates(f) for f in own], torch.arange(len(seeds)))
        else:
            net = load_templates(run_dir / "templates.pt")
    agent = frozen_agents(parts, net)(len(seeds) * len(groups))
    learners = state.get("learners") or {
        "reward": state["loop"]["reward"], "motor_map": state["loop"]["motor_map"]}
    agent.reward.load_state_dict(learners["reward"])
    agent.motor_map.load_state_dict(learners["motor_map"])
    pruned = progress.get("pruned")
    return TrainedRun(run_dir, cfg, parts, agent, pruned, seeds, groups)


def table_lines(rep: Mapping[str, Any]) -> list[str]:
    """The evaluation's table: per level and agent, targets and collisions per 1000 and cells
    visited (means over seeds x episodes), the learner's normalised score."""
    lines = [f"  {'level':<16}{'agent':<12}{'targets/1000':>14}{'collisions/1000':>17}"
             f"{'cells':>8}"]
    for level in rep["levels"]:
        v = rep["by_level"][level]
        for a in rep["agents"]:
            m = v[a]
            lines.append(f"  {level:<16}{a:<12}{m['targets_per_1000']:>14.2f}"
                         f"{m['collisions_per_1000']:>17.2f}{m['cells_visited']:>8.0f}")
    return lines


def write_outputs(out_dir: Path, evaluation: Evaluation, rep: Mapping[str, Any],
                  world: Any, figures: bool = True) -> list[Path]:
    """``evaluation.json`` and, with ``figures``, ``evaluation_paths.png`` (the kept paths:
    one row per episode, one panel per robot) in ``out_dir``; returns the files written."""
    from neffer.viz.plots import episodes_png

    written = [write_report(out_dir / EVALUATION, rep)]
    if not figures:
        return written
    rows: dict[int, dict[str, Any]] = {}
    for (i, e), track in sorted(evaluation.paths.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        rows.setdefault(e, {})[evaluation.entrants[i].agent] = track
    if rows:
        eps = evaluation.episodes
        written.append(episodes_png(
            out_dir / "evaluation_paths.png",
            [(eps[e].layout, paths, f"{eps[e].level}: {eps[e].name}, seed "
                             f"{evaluation.entrants[0].seed}") for e, paths in rows.items()],
            world))
    return written
