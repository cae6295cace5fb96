"""The two-phase protocol: phase switch, control, evaluation, reproducibility, resume."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import compose_config

import neffer.loop as loop_module
from neffer import Experiment, Interrupted, ProtocolConfig
from neffer.app import strip_timing
from neffer.config import build
from neffer.protocol.config import RF_KEYS
from neffer.sensing import CS_NAMES

TINY = dict(phase1_rf_updates=3, phase1_max_iterations=300, phase2_iterations=120,
            eval_iterations=40, eval_arenas=("heldout_easy",), checkpoint_every=50,
            log_every=10)


def make(tmp_path=None, seeds=(0,), overrides=(), pruned=(), **protocol):
    parts = build(compose_config(*overrides))
    cfg = ProtocolConfig(**{**TINY, **protocol})
    return Experiment(make_agent=parts.make_agent, world_config=parts.world,
                      layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=list(seeds),
                      protocol=cfg, run_dir=tmp_path, fingerprint={"protocol": str(cfg)},
                      pruned=pruned)


def interrupt_at(monkeypatch, exp, stop_at):
    """Run ``exp`` until a SIGINT arrives at its ``stop_at``-th loop step: it stops there."""
    step = loop_module.Loop.step
    calls = {"n": 0}

    def counting(self, modes=None):
        calls["n"] += 1
        if calls["n"] == stop_at:
            exp._on_signal(2, None)  # SIGINT
        return step(self, modes)

    monkeypatch.setattr(loop_module.Loop, "step", counting)
    with pytest.raises(Interrupted):
        exp.run(progress_bar=False)
    monkeypatch.setattr(loop_module.Loop, "step", step)


def test_phase_switch_after_the_set_number_of_rf_updates():
    exp = make(phase1_rf_updates=4)
    (s,) = exp.run(progress_bar=False)
    assert s["phase1_reached_rf_updates"]
    assert s["phase_1"]["rf_updates"] == 4  # the fourth update ends phase 1
    assert s["phase_1"]["iterations"] == s["phase_switch_iteration"]
    assert s["phase_2"]["iterations"] == TINY["phase2_iterations"]
    assert s["phase_1"]["mm_updates"] == 0 and s["phase_2"]["mm_updates"] > 0
    # the control runs as long as its learner, on reflexes only
    assert s["control"]["iterations"] == s["phase_1"]["iterations"] + s["phase_2"]["iterations"]
    assert s["control"]["mm_updates"] == 0
    for arena in ("training", "heldout_easy"):
        assert s[f"eval_{arena}"]["iterations"] == TINY["eval_iterations"]
        assert s[f"eval_{arena}"]["rf_updates"] == 0  # learning frozen


def test_phase_1_cap_is_flagged():
    (s,) = make(phase1_rf_updates=10**6, phase1_max_iterations=60).run(progress_bar=False)
    assert not s["phase1_reached_rf_updates"] and s["phase_switch_iteration"] == 60


@pytest.mark.parametrize("navigation", ["paper", "target"])
def test_control_robot_never_uses_the_motor_map(tmp_path, navigation):
    # paper: the map acts wherever no US is sensed; target: where a target is sensed, which
    # the sampled rows of a short run meet too (phase 2 made longer for it)
    make(tmp_path, overrides=(f"navigation={navigation}",),
         phase2_iterations=120 if navigation == "paper" else 600).run(progress_bar=False)
    with (tmp_path / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    control = [r for r in rows if r["robot"] == "control"]
    learner2 = [r for r in rows if r["phase"] == "phase_2"]
    assert control and all(r["winner"] == "-1" for r in control)
    assert any(r["winner"] != "-1" for r in learner2)


def test_same_seed_same_result():
    a = make(seeds=(5,)).run(progress_bar=False)
    b = make(seeds=(5,)).run(progress_bar=False)
    c = make(seeds=(6,)).run(progress_bar=False)
    assert strip_timing(a) == strip_timing(b)
    assert a[0]["rf_weights"] != c[0]["rf_weights"]


def test_a_run_killed_by_sigkill_resumes_to_the_same_summary(tmp_path):
    # the run in a process of its own, killed (no handler runs) once a periodic checkpoint
    # of phase 2 is on disk; resumed here, it ends as the uninterrupted run
    kw = {"phase2_iterations": 600}
    reference = make(tmp_path / "ref", **kw).run(progress_bar=False)
    run = tmp_path / "run"
    script = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
              f"from test_protocol import make; make({str(run)!r}, "
              f"phase2_iterations=600).run(progress_bar=False)")
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            ckpt = run / "checkpoint.pt"
            if ckpt.exists():
                try:
                    t = torch.load(ckpt, weights_only=False)["progress"]["t"]
                except (EOFError, RuntimeError):  # pragma: no cover - replaced while read
                    t = 0
                if t >= 400:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        proc.kill()
    resumed = make(run, **kw).run(resume=True, progress_bar=False)
    assert strip_timing(resumed) == strip_timing(reference)
    assert (run / "metrics.csv").read_text() == (tmp_path / "ref" / "metrics.csv").read_text()


def test_taking_checkpoints_does_not_change_the_run(tmp_path):
    # checkpoints every 7 iterations (written, never read back) against a run with none
    frequent = make(tmp_path, checkpoint_every=7).run(progress_bar=False)
    none = make(None).run(progress_bar=False)
    assert strip_timing(frequent) == strip_timing(none)


@pytest.mark.parametrize("stop_at", [37, 260, 330])  # phase 1 / phase 2 / evaluation
def test_interrupted_run_resumes_to_the_same_summary(tmp_path, monkeypatch, stop_at):
    reference = make(tmp_path / "ref").run(progress_bar=False)
    interrupt_at(monkeypatch, make(tmp_path / "run"), stop_at)
    resumed = make(tmp_path / "run").run(resume=True, progress_bar=False)
    assert strip_timing(resumed) == strip_timing(reference)
    ref_rows = (tmp_path / "ref" / "metrics.csv").read_text()
    assert (tmp_path / "run" / "metrics.csv").read_text() == ref_rows


def test_resume_with_another_config_is_refused(tmp_path):
    make(tmp_path, eval_iterations=10).run(progress_bar=False)
    with pytest.raises(ValueError, match=r"config differs .* \['protocol'\]"):
        make(tmp_path, eval_iterations=20).run(resume=True, progress_bar=False)


def test_prune_lowest_prunes_the_smallest_weights_of_phase_1_for_the_rest():
    (s,) = make(seeds=(2,), prune_lowest=3).run(progress_bar=False)
    (plain,) = make(seeds=(2,)).run(progress_bar=False)
    assert s["phase1_rf_weights"] == plain["phase1_rf_weights"]  # phase 1 is the same robot
    w = s["phase1_rf_weights"]
    smallest = sorted(w, key=lambda k: abs(w[k]))[:3]
    names = dict(zip(RF_KEYS, CS_NAMES, strict=True))
    assert s["pruned"] == [names[k] for k in RF_KEYS if k in smallest]
    for k in smallest:  # fixed at 0 through phase 2's updates and decay
        assert s["rf_weights"][k] == 0.0 and s["control"]["rf_weights"][k] == 0.0
    assert s["phase_2"]["rf_updates"] > 0
    assert s["rf_weights"] != plain["rf_weights"]


def test_seeds_that_end_phase_1_apart_prune_each_their_own():
    # seed 0 ends phase 1 before seed 1: the later pruning leaves the earlier one's alone,
    # and five of nine pruned is allowed though the earlier robot has only four left
    runs = make(seeds=(0, 1), prune_highest=5, phase2_iterations=60).run(progress_bar=False)
    assert len({r["phase_switch_iteration"] for r in runs}) == 2
    for r in runs:
        w = r["phase1_rf_weights"]
        names = dict(zip(RF_KEYS, CS_NAMES, strict=True))
        assert r["pruned"] == [names[k] for k in RF_KEYS
                               if k in sorted(w, key=lambda k: -abs(w[k]))[:5]]
        assert all(r["rf_weights"][k] == 0.0 for k in RF_KEYS if names[k] in r["pruned"])


def test_a_robot_without_its_target_sensors_never_lets_the_target_navigator_act():
    # sensing.pruned from the start: T and O read none, so the map (which acts where a target
    # is sensed) never acts
    (s,) = make(seeds=(1,), pruned=("T", "O"), phase2_iterations=400).run(progress_bar=False)
    assert s["pruned"] == ["T", "O"]
    assert s["rf_weights"]["target_distance"] == s["rf_weights"]["target_orientation"] == 0.0
    assert s["phase1_rf_weights"]["target_distance"] == 0.0
    assert s["phase_2"]["mm_updates"] == 0 and s["eval_training"]["mm_updates"] == 0


def test_stable_stop_ends_phase_1_when_the_signature_held():
    (s,) = make(phase1_stop="stable", phase1_stable_window=4,
                phase1_max_iterations=2000).run(progress_bar=False)
    assert s["phase1_stop"] == "stable" and s["phase1_reached_rf_updates"]
    assert s["phase1_rf_update_count"] >= 5  # the one that set it, then four without a change
    (cap,) = make(phase1_stop="stable", phase1_stable_window=10**5,
                  phase1_max_iterations=80).run(progress_bar=False)
    assert not cap["phase1_reached_rf_updates"] and cap["phase_switch_iteration"] == 80


def test_run_with_pruning_and_stable_stop_resumes_to_the_same_summary(tmp_path, monkeypatch):
    kw = dict(prune_random=2, prune_draw=1, phase1_stop="stable", phase1_stable_window=4)
    reference = make(tmp_path / "ref", **kw).run(progress_bar=False)
    interrupt_at(monkeypatch, make(tmp_path / "run", **kw),
                 reference[0]["phase_switch_iteration"] + 60)  # in phase 2
    resumed = make(tmp_path / "run", **kw).run(resume=True, progress_bar=False)
    assert strip_timing(resumed) == strip_timing(reference)
    assert len(reference[0]["pruned"]) == 2


def test_a_robot_with_extra_sensors_prunes_them_by_weight_and_resumes(tmp_path, monkeypatch):
    kw = dict(overrides=("world/sensors=front_pair",), prune_lowest=3)
    reference = make(tmp_path / "ref", **kw).run(progress_bar=False)
    (r,) = reference
    assert list(r["rf_weights"])[7:9] == ["FML", "FMR"]
    assert set(r["phase_1"]["contacts_per_sensor"]) == {*CS_NAMES[:7], "FML", "FMR"}
    w = r["phase1_rf_weights"]
    cs = {"target_distance": "T", "target_orientation": "O"}
    assert sorted(r["pruned"]) == sorted(cs.get(k, k)
                                         for k in sorted(w, key=lambda k: abs(w[k]))[:3])
    header = (tmp_path / "ref" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "m_FML" in header and "m_FMR" in header
    interrupt_at(monkeypatch, make(tmp_path / "run", **kw), r["phase_switch_iteration"] + 60)
    resumed = make(tmp_path / "run", **kw).run(resume=True, progress_bar=False)
    assert strip_timing(resumed) == strip_timing(reference)


def test_pruning_more_than_is_left_names_the_fields():
    with pytest.raises(ValueError, match=r"protocol.prune_lowest: 2 .* only 1 .* sensing.pruned"):
        make(pruned=CS_NAMES[:8], prune_lowest=2)
    with pytest.raises(ValueError, match="sensing.pruned: unknown CS names"):
        make(pruned=("front",))


@pytest.mark.parametrize("field, value", [("phase2_iterations", -1), ("log_every", 0),
                                          ("eval_arenas", "heldout_easy"), ("control", 1),
                                          ("phase1_stop", "never"), ("prune_lowest", 65),
                                          ("phase1_stable_tol", 2.0)])
def test_bad_protocol_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"ProtocolConfig.{field}"):
        ProtocolConfig(**{field: value})


TUNED = {"tuned": ("cnn=tuned", "cnn.tuning.every=10", "cnn.tuning.min_samples=16"),
         "blackbox": ("cnn=blackbox", "cnn.blackbox.segment=20")}


@pytest.mark.parametrize("arm", sorted(TUNED))
def test_tuned_run_interrupted_in_phase_2_resumes_to_the_same_templates(tmp_path, monkeypatch,
                                                                        arm):
    kw = dict(overrides=TUNED[arm], phase2_iterations=200)
    ref = make(tmp_path / "ref", **kw)
    reference = ref.run(progress_bar=False)
    assert len(ref.agent.tuner.log) >= 5  # it did tune
    interrupt_at(monkeypatch, make(tmp_path / "run", **kw),
                 reference[0]["phase_switch_iteration"] + 130)
    again = make(tmp_path / "run", **kw)
    assert strip_timing(again.run(resume=True, progress_bar=False)) == strip_timing(reference)
    assert again.agent.tuner.log == ref.agent.tuner.log
    assert (again.agent.net.A == ref.agent.net.A).all()
    assert not (ref.agent.net.A == build(compose_config()).net.A).all()  # templates moved


UNSEEN = list(range(1000, 1010))
"""Seeds no study that chose a default ran on (make reproduce runs the same)."""


def navigator_pays(runs: list[dict]) -> dict[str, dict[str, float]]:
    """Per arena: the learner's and the control's mean frozen targets and collisions per 1000
    iterations and the seeds where the learner found more targets."""
    out = {}
    for a in ("training", "heldout_easy", "heldout_hard"):
        lt = [r[f"eval_{a}"]["targets_per_1000"] for r in runs]
        ct = [r[f"control_eval_{a}"]["targets_per_1000"] for r in runs]
        out[a] = {"targets": sum(lt) / len(lt), "control_targets": sum(ct) / len(ct),
                  "collisions": sum(r[f"eval_{a}"]["collisions_per_1000"] for r in runs)
                  / len(runs),
                  "control_collisions": sum(r[f"control_eval_{a}"]["collisions_per_1000"]
                                            for r in runs) / len(runs),
                  "seeds_more_targets": sum(x > y for x, y in zip(lt, ct, strict=True))}
    return out


@pytest.mark.slow
def test_the_default_navigator_finds_more_targets_than_its_control_on_unseen_seeds():
    """Slow (~10 min): the default config, frozen, over 10 unseen seeds: more targets than the
    reflex-only control on every arena (in at least 9 of 10 seeds on the two easier ones),
    collisions level with it (within 5% of the control's mean)."""
    parts = build(compose_config())
    exp = Experiment(make_agent=parts.make_agent, world_config=parts.world,
                     layout=parts.layout, eval_layouts=parts.eval_layouts, seeds=UNSEEN,
                     protocol=parts.protocol)
    pays = navigator_pays(exp.run(progress_bar=False))
    for arena, p in pays.items():
        assert p["targets"] > p["control_targets"], (arena, p)
        assert p["collisions"] <= 1.05 * p["control_collisions"], (arena, p)
    assert pays["training"]["seeds_more_targets"] >= 9
    assert pays["heldout_easy"]["seeds_more_targets"] >= 9


def test_a_checkpoint_loads_with_torchs_safe_loader_and_round_trips_numpy():
    from neffer.protocol.checkpoint import from_safe, to_safe

    state = {"a": np.arange(6, dtype=np.uint32).reshape(2, 3), "s": np.float32(1.5),
             "b": [np.array([True, False]), (np.int64(-3), "text")],
             "rng": np.random.default_rng(1).bit_generator.state, "t": torch.ones(2)}
    back = from_safe(to_safe(state))
    assert back["a"].dtype == np.uint32 and np.array_equal(back["a"], state["a"])
    assert type(back["s"]) is np.float32 and back["s"] == 1.5
    assert back["b"][0].dtype == bool and back["b"][1][0] == -3 and back["b"][1][1] == "text"
    assert back["rng"] == state["rng"] and torch.equal(back["t"], state["t"])
