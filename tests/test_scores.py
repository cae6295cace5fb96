"""Normalised scores (0 the reflexes alone, 1 the designed ceiling) and the primary endpoint."""

from __future__ import annotations

import math

import pytest

from neffer.evaluation import normalise, primary_endpoint
from neffer.evaluation.scores import per_seed, t_interval


def _rec(agent, seed, layout, level, targets, collisions=10.0, start=0):
    return {"agent": agent, "seed": seed, "layout": layout, "level": level, "start": start,
            "targets_per_1000": targets, "collisions_per_1000": collisions}


def _records():
    rows = []
    for s in (0, 1, 2):
        for lay, level, c, d, lr in (("a", "easy", 2.0, 12.0, 7.0 + s),
                                     ("b", "easy", 4.0, 8.0, 5.0),
                                     ("flat", "hard", 3.0, 3.5, 4.0)):
            rows += [_rec("control", s, lay, level, c), _rec("designed", s, lay, level, d, 0.0),
                     _rec("learner", s, lay, level, lr, 5.0)]
    return rows


def test_control_scores_0_designed_1_and_the_learner_between():
    out = normalise(_records())
    score = {(s["agent"], s["seed"], s["layout"]): s for s in out["scores"]}
    for seed in (0, 1, 2):
        assert score[("control", seed, "a")]["targets_score"] == 0.0
        assert score[("designed", seed, "a")]["targets_score"] == pytest.approx(1.0)
    assert score[("learner", 0, "a")]["targets_score"] == pytest.approx(0.5)
    assert score[("learner", 0, "a")]["collision_ratio"] == pytest.approx(0.5)


def test_a_layout_whose_gap_is_too_small_takes_its_levels_and_is_counted():
    out = normalise(_records())
    assert out["fallback_layouts"] == ["flat"]
    d = out["denominators"]["flat"]
    assert d["gap_from"] == "level" and d["layout_gap"] == pytest.approx(0.5)
    # the hard level has no other layout: its gap is the layout's own, too small to divide by
    flat = [s for s in out["scores"] if s["layout"] == "flat"]
    assert all(s["targets_score"] is None for s in flat)


def test_the_primary_endpoint_is_a_t_interval_over_seeds():
    out = normalise(_records())
    pe = primary_endpoint(out["scores"], ["easy"])
    seeds = per_seed(out["scores"], "learner", ["easy"])
    assert pe["over"] == "seeds" and pe["n"] == 3
    assert pe["mean"] == pytest.approx(sum(seeds.values()) / 3)
    assert pe["lo"] < pe["mean"] < pe["hi"]
    one = primary_endpoint([s for s in out["scores"] if s["seed"] == 0], ["easy"])
    assert one["over"] == "layouts" and one["n"] == 2


def test_t_interval_matches_the_textbook_and_needs_two_values():
    est = t_interval([1.0, 2.0, 3.0, 4.0])
    assert est["mean"] == 2.5
    assert est["hi"] - 2.5 == pytest.approx(3.182446 * math.sqrt(5 / 3) / 2, rel=1e-5)
    assert math.isnan(t_interval([1.0])["lo"])


def test_scores_need_the_control_and_the_designed_robot():
    with pytest.raises(ValueError, match="no records of agent 'designed'"):
        normalise([r for r in _records() if r["agent"] != "designed"])
