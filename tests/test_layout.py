"""Tests of layout parsing/validation, the arena configs and the random layout generator."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from neffer import arena_names, load_arena
from neffer.world import LayoutError, World, WorldBatch, parse_layout, random_layout

BASE = {"size": [400, 300], "obstacles": [{"box": [100, 100, 50, 50]}], "targets": [[300, 200]],
        "start": [50, 50, 0]}


def with_(**changes):
    return {**BASE, **changes}


BAD = [
    ("overlapping boxes",
     with_(obstacles=[{"box": [100, 100, 50, 50]}, {"box": [140, 140, 30, 30]}]),
     r"obstacles\[1\] \(box \[140, 140, 30, 30\]\) overlaps obstacles\[0\]"),
    ("circle overlapping box",
     with_(obstacles=[{"box": [100, 100, 50, 50]}, {"circle": [160, 125, 15]}]),
     r"obstacles\[1\] \(circle \[160, 125, 15\]\) overlaps obstacles\[0\]"),
    ("polygon overlapping circle",
     with_(obstacles=[{"circle": [200, 200, 30]}, {"polygon": [[220, 200], [260, 200],
                                                               [240, 240]]}]),
     r"obstacles\[1\] \(polygon .*\) overlaps obstacles\[0\] \(circle"),
    ("target inside obstacle", with_(targets=[[300, 200], [120, 120]]),
     r"targets\[1\] \[120, 120\] is inside obstacles\[0\]"),
    ("robot spawned inside obstacle", with_(start=[110, 110, 0]),
     r"start \[110, 110, 0\]: robot \(side 20\) overlaps obstacles\[0\]"),
    ("robot spawned across the wall", with_(start=[5, 50, 0]),
     r"start \[5, 50, 0\]: robot \(side 20\) lies outside the arena"),
    ("obstacle out of bounds", with_(obstacles=[{"box": [380, 100, 50, 50]}]),
     r"obstacles\[0\] \(box \[380, 100, 50, 50\]\) lies outside the arena \[0, 400\] x \[0, 300\]"),
    ("circle out of bounds", with_(obstacles=[{"circle": [10, 100, 20]}]),
     r"obstacles\[0\] \(circle \[10, 100, 20\]\) lies outside the arena"),
    ("target out of bounds", with_(targets=[[500, 10]]), r"targets\[0\] \[500, 10\] lies outside"),
    ("negative box size", with_(obstacles=[{"box": [100, 100, -50, 50]}]),
     r"obstacles\[0\] \(box \[100, 100, -50, 50\]\): width and height must be > 0"),
    ("negative radius", with_(obstacles=[{"circle": [100, 100, -5]}]),
     r"obstacles\[0\] \(circle \[100, 100, -5\]\): radius must be > 0"),
    ("negative arena size", with_(size=[-400, 300]), r"size \[-400, 300\]: width and height"),
    ("concave polygon",
     with_(obstacles=[{"polygon": [[200, 200], [260, 200], [230, 220], [260, 260], [200, 260]]}]),
     r"obstacles\[0\] \(polygon .*\): polygon must be convex"),
    ("two-point polygon", with_(obstacles=[{"polygon": [[200, 200], [260, 200]]}]),
     r"obstacles\[0\] \(polygon .*\): a polygon needs at least 3 points"),
    ("too thin", with_(obstacles=[{"box": [200, 200, 1, 50]}]), r"obstacles\[0\] .* thinner than"),
    ("unknown shape", with_(obstacles=[{"square": [1, 2, 3]}]), r"obstacles\[0\]: expected one of"),
    ("wrong count", with_(obstacles=[{"box": [1, 2, 3]}]), r"obstacles\[0\] \(box\): expected 4"),
    ("not a number", with_(targets=[["a", 2]]), r"targets\[0\]: expected a number"),
    ("unknown key", with_(obstacle=[]), r"unknown layout keys \['obstacle'\]"),
    ("missing start", {k: v for k, v in BASE.items() if k != "start"}, r"missing 'start'"),
]


@pytest.mark.parametrize("data,message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_layout_rejected_naming_item(data, message):
    with pytest.raises(LayoutError, match=message):
        parse_layout(data, robot_side=20.0)
    with pytest.raises(ValueError, match=message):  # LayoutError is a ValueError; World checks too
        World(data)


def test_touching_shapes_are_fine():
    lay = parse_layout(with_(obstacles=[{"box": [100, 100, 50, 50]}, {"box": [150, 100, 50, 50]},
                                        {"box": [0, 250, 50, 50]}]), robot_side=20)
    assert len(lay.obstacles) == 3


def test_dictconfig_and_roundtrip():
    lay = parse_layout(OmegaConf.create(BASE), robot_side=20)
    again = parse_layout(lay.to_dict(), robot_side=20)
    assert again.obstacles == lay.obstacles and again.targets == lay.targets
    assert again.start == lay.start


@pytest.mark.parametrize("name", ["training", "heldout_easy", "heldout_hard"])
def test_arena_configs_are_valid(name):
    lay = load_arena(name, robot_side=20)
    assert lay.name == name and len(lay.targets) >= 3 and len(lay.obstacles) >= 3
    assert name in arena_names()


def test_training_approximates_fig3():
    lay = load_arena("training")
    assert len(lay.obstacles) >= 5 and len(lay.targets) >= 4


def test_unknown_arena():
    with pytest.raises(FileNotFoundError, match="no arena layout"):
        load_arena("nope")


@pytest.mark.parametrize("seed", range(6))
def test_random_layout_valid_and_deterministic(seed):
    a, b = random_layout(seed), random_layout(seed)
    assert a == b
    assert len(a.obstacles) == 8 and len(a.targets) == 4
    World(a)  # the start pose is valid for the default robot


def test_random_layouts_differ_and_options():
    assert random_layout(0) != random_layout(1)
    lay = random_layout(3, n_obstacles=3, n_targets=2, kinds=["circle"])
    assert {o.kind for o in lay.obstacles} == {"circle"} and len(lay.targets) == 2
    with pytest.raises(LayoutError, match="could not place"):
        random_layout(0, size=(100, 100), n_obstacles=20)
    with pytest.raises(ValueError, match="kinds"):
        random_layout(0, kinds=["star"])


def test_the_world_knows_layouts_not_the_config_tree():
    # the named arenas are the config layer's (neffer.config.arenas): the world is given
    # layouts or their files, and imports nothing of neffer.config
    import ast
    from pathlib import Path

    import neffer.world

    for path in Path(neffer.world.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.startswith("neffer.config") for n in names), path.name
    with pytest.raises(ValueError, match=r"a named arena is neffer.load_arena\('training'\)"):
        WorldBatch("training")


def test_a_layout_file_is_read_by_its_path(tmp_path):
    from neffer.config.arenas import arena_path

    (tmp_path / "room.yaml").write_text(arena_path("training").read_text())
    read = WorldBatch(tmp_path / "room.yaml").layouts[0]
    assert read.obstacles == load_arena("training").obstacles
    with pytest.raises(FileNotFoundError, match="no arena layout 'nope'"):
        load_arena("nope")
