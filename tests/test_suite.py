"""Suites of evaluation episodes: the named arenas and procedural layouts, their start poses."""

from __future__ import annotations

import numpy as np
import pytest

from neffer import TRAINING_LAYOUT_SEEDS, WorldBatch, WorldConfig, load_arena
from neffer.evaluation import SuiteConfig, build_suite, spread_starts
from neffer.evaluation.suite import levels_of

WORLD = WorldConfig()


def _suite(**kw):
    return build_suite(SuiteConfig(**kw), WORLD, load_arena)


def test_the_light_suite_is_every_named_arena_and_level_from_each_start():
    eps = _suite()
    assert len(eps) == 3 * 2 + 2 * 2 * 2
    assert levels_of(eps) == ["training", "heldout_easy", "heldout_hard", "easy", "hard"]
    assert len({e.name for e in eps}) == len(eps) and len({e.key for e in eps}) == len(eps)
    assert eps[0].start == tuple(load_arena("training").start)  # the file's own start first
    again = _suite()
    assert [(e.name, e.start, e.layout) for e in again] == [(e.name, e.start, e.layout)
                                                            for e in eps]


def test_procedural_layouts_are_never_training_layouts_and_the_levels_differ():
    eps = _suite(arenas=(), layouts=4)
    seeds = {e.layout_seed for e in eps}
    assert all(s not in TRAINING_LAYOUT_SEEDS for s in seeds)
    n_obs = {lvl: {len(e.layout.obstacles) for e in eps if e.level == lvl}
             for lvl in ("easy", "hard")}
    assert n_obs == {"easy": {4}, "hard": {9}}


@pytest.mark.parametrize("name", ["training", "heldout_hard"])
def test_spread_starts_are_free_of_every_us_and_far_apart(name):
    layout = load_arena(name)
    starts = spread_starts(layout, 6, WORLD, seed=3)
    assert starts[0] == tuple(layout.start) and len(set(starts)) == 6
    world = WorldBatch([layout] * 6, config=WORLD)
    xs, ys, hs = np.array(starts).T
    world.place_robot(xs, ys, hs)
    reading = world.sense()
    assert not reading.contact.any() and not reading.target_proximity.any()
    xy = np.array(starts)[:, :2]
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(6, 1)]
    assert gaps.min() > 3 * WORLD.robot_side  # spread over the free space, not bunched


@pytest.mark.parametrize("kw, match", [
    ({"first_seed": 0}, "must not overlap the training layouts' seeds"),
    ({"first_seed": 2**31 - 10}, "must not overlap"),
    ({"starts": 0}, r"SuiteConfig.starts must be an int in \[1, 64\]"),
    ({"levels": {"easy": {"n_obstacles": 3, "size": 2}}}, "levels.easy: options are"),
    ({"arenas": "training"}, "arenas must be a list of arena names"),
])
def test_bad_suites_are_refused_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        SuiteConfig(**kw)


def test_an_empty_suite_is_none_and_an_unplaceable_level_says_so():
    assert SuiteConfig(arenas=(), layouts=0).empty
    with pytest.raises(ValueError, match="could not be placed"):
        _suite(arenas=(), layouts=1, levels={"crowded": {"n_obstacles": 0, "n_targets": 60}})
