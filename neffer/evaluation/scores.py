"""Normalised scores of an evaluation and the primary endpoint.

Per entrant, seed and layout (the mean of the layout's start poses):

- **targets score** ``(agent - control) / gap``: 0 is the reflexes alone, 1 the hand-designed
  ceiling. ``gap`` is the layout's designed-minus-control targets per 1000, averaged over the
  seeds; where that is below :data:`MIN_GAP` (a layout where the designed controller finds
  hardly more than the reflexes: the ratio would be noise over noise), the gap of the layout's
  level (the mean over its layouts) stands in, and the layout is counted in
  ``fallback_layouts``;
- **collision ratio** ``agent / control``: the agent's collisions per 1000 over its control's
  (the layout's mean over seeds; below :data:`MIN_COLLISIONS` the level's).

The **primary endpoint** of a document is the paired t interval over seeds of the learner's
mean targets score on the procedural layouts (learner and control run the same episodes, so
the score is already a paired difference); with one seed, the t interval is over the layouts.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["MIN_COLLISIONS", "MIN_GAP", "normalise", "per_seed", "primary_endpoint",
           "t_interval"]

MIN_GAP = 1.0
"""Targets per 1000: the smallest designed-minus-control gap a layout's score is divided by."""
MIN_COLLISIONS = 1.0
"""Collisions per 1000: the smallest control collision rate a layout's ratio is divided by."""


def _mean(values: Iterable[float]) -> float:
    vals = list(values)
    return sum(vals) / len(vals) if vals else math.nan


def _by(records: Iterable[Mapping[str, Any]], *keys: str, value: str) -> dict[tuple, float]:
    """The mean of ``value`` over the records of each ``keys`` combination."""
    groups: dict[tuple, list[float]] = defaultdict(list)
    for r in records:
        groups[tuple(r[k] for k in keys)].append(float(r[value]))
    return {k: _mean(v) for k, v in groups.items()}


def normalise(records: Sequence[Mapping[str, Any]], control: str = "control",
              designed: str = "designed") -> dict[str, Any]:
    """The normalised scores of an evaluation's ``records`` (``Evaluation.records``).

    Returns ``{"scores": [...], "denominators": {layout: {...}}, "fallback_layouts": [...],
    "collision_fallback_layouts": [...]}``: one score per (agent, seed, layout) with
    ``targets_score`` and ``collision_ratio`` (None for the control and designed rows where
    the normaliser is missing); raises ValueError if no record is the ``control``'s or the
    ``designed``'s."""
    agents = {r["agent"] for r in records}
    for role in (control, designed):
        if role not in agents:
            raise ValueError(f"normalise: no records of agent {role!r} (agents {sorted(agents)}): "
                             f"the scores are relative to the control and the designed robot")
    tg = _by(records, "agent", "seed", "layout", value="targets_per_1000")
    co = _by(records, "agent", "seed", "layout", value="collisions_per_1000")
    level = {r["layout"]: r["level"] for r in records}
    seeds = sorted({r["seed"] for r in records if r["agent"] == control})
    gap, col = {}, {}
    for lay in level:
        gap[lay] = _mean(tg[(designed, s, lay)] - tg[(control, s, lay)] for s in seeds
                         if (designed, s, lay) in tg and (control, s, lay) in tg)
        col[lay] = _mean(co[(control, s, lay)] for s in seeds if (control, s, lay) in co)
    by_level_gap = _by([{"level": level[k], "v": v} for k, v in gap.items()], "level", value="v")
    by_level_col = _by([{"level": level[k], "v": v} for k, v in col.items()], "level", value="v")
    denominators, fallback, col_fallback = {}, [], []
    for lay in level:
        g, c = gap[lay], col[lay]
        g_src = c_src = "layout"
        if not g >= MIN_GAP:
            g, g_src = by_level_gap[(level[lay],)], "level"
            fallback.append(lay)
        if not c >= MIN_COLLISIONS:
            c, c_src = by_level_col[(level[lay],)], "level"
            col_fallback.append(lay)
        denominators[lay] = {"level": level[lay], "layout_gap": gap[lay], "gap": g,
                             "gap_from": g_src, "layout_control_collisions": col[lay],
                             "control_collisions": c, "collisions_from": c_src}
    scores = []
    for (agent, seed, lay), t in sorted(tg.items(), key=lambda kv: tuple(map(str, kv[0]))):
        d = denominators[lay]
        ct = tg.get((control, seed, lay))
        ok_t = ct is not None and d["gap"] >= MIN_GAP
        ok_c = d["control_collisions"] >= MIN_COLLISIONS
        scores.append({"agent": agent, "seed": seed, "layout": lay, "level": level[lay],
                       "targets_per_1000": t,
                       "collisions_per_1000": co[(agent, seed, lay)],
                       "targets_score": (t - ct) / d["gap"] if ok_t else None,
                       "collision_ratio": co[(agent, seed, lay)] / d["control_collisions"]
                       if ok_c else None})
    return {"scores": scores, "denominators": denominators, "fallback_layouts": fallback,
            "collision_fallback_layouts": col_fallback}


def per_seed(scores: Iterable[Mapping[str, Any]], agent: str, levels: Sequence[str],
             key: str = "targets_score") -> dict[int, float]:
    """Seed -> the mean of ``key`` over the layouts of ``levels`` of ``agent``."""
    groups: dict[int, list[float]] = defaultdict(list)
    for s in scores:
        if s["agent"] == agent and s["level"] in levels and s[key] is not None:
            groups[s["seed"]].append(float(s[key]))
    return {seed: _mean(v) for seed, v in sorted(groups.items())}


def t_interval(x: Sequence[float], alpha: float = 0.05) -> dict[str, float]:
    """Mean and two-sided ``1 - alpha`` t interval of ``x`` (``n`` values; nan bounds for
    n < 2)."""
    from scipy.special import stdtrit  # the t quantile scipy.stats.t.ppf is, without the
    # second of importing scipy.stats

    a = np.asarray(list(x), dtype=float)
    n = len(a)
    mean = float(a.mean()) if n else math.nan
    if n < 2:
        return {"mean": mean, "lo": math.nan, "hi": math.nan, "n": n}
    half = float(stdtrit(n - 1, 1 - alpha / 2) * a.std(ddof=1) / math.sqrt(n))
    return {"mean": mean, "lo": mean - half, "hi": mean + half, "n": n}


def primary_endpoint(scores: Sequence[Mapping[str, Any]], levels: Sequence[str],
                     agent: str = "learner") -> dict[str, Any]:
    """The primary endpoint: the t interval over seeds of ``agent``'s mean targets score on
    the layouts of ``levels`` (the procedural ones); with one seed, over those layouts (then
    ``over`` says so)."""
    seeds = per_seed(scores, agent, levels)
    if len(seeds) >= 2:
        return {**t_interval(list(seeds.values())), "over": "seeds", "agent": agent,
                "levels": list(levels)}
    values = [float(s["targets_score"]) for s in scores
              if s["agent"] == agent and s["level"] in levels and s["targets_score"] is not None]
    return {**t_interval(values), "over": "layouts", "agent": agent, "levels": list(levels)}
