"""The layer example (experiments/layer_example.py) on a tiny budget: the models train on the
project's own data, the free Turing network and the MLP have the same size, the region one keeps
Turing templates, and the doc is written."""

from __future__ import annotations

from conftest import load_experiment

layer_example = load_experiment("layer_example")


def test_tiny_run_trains_both_models_of_one_size_and_writes_the_doc(tmp_path):
    doc = tmp_path / "layer.md"
    results = layer_example.main(["--seeds", "1", "--robots", "4", "--steps", "40",
                                  "--epochs", "2", "--batch-size", "64", "--doc", str(doc)])
    tl, mlp = results["TuringLayer (free templates)"][0], results["MLP"][0]
    region = results["TuringLayer (Turing region)"][0]
    assert tl["params"] == mlp["params"] == 375 and region["params"] == 375 - 38 + 5
    assert tl["seen"] == region["seen"] == 2 * 160 and mlp["seen"] == 0
    for r in (tl, region, mlp):
        assert len(r["tests"]) == 2 and len(r["curve"]) == 2 * 3  # 160 samples / 64
        assert set(r["tests"][-1]) == set(layer_example.ARENAS)
        assert r["curve"][-1] < r["curve"][0]  # it learns
    text = doc.read_text()
    assert "| TuringLayer (free templates) | 375 |" in text and "| MLP | 375 |" in text
    assert (tmp_path / "figures" / "layer_curves.png").stat().st_size > 5000


def test_the_data_are_cs_and_the_designed_turn_in_range():
    x, y = layer_example.collect("training", robots=3, steps=20, seed=0)
    assert x.shape == (60, 9) and y.shape == (60, 1)
    assert (x >= 0).all() and (x <= 1).all() and (y.abs() <= 1).all()
    assert (y != 0).any()  # the controller turns somewhere along the walks
