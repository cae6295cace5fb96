"""Gradient tuning (neffer.tuning): the loss falls on a fixed replay buffer and the templates
move, in every gradient mode and both parametrisations; the modes agree; the all-zero input and
unsettled samples are left out and counted; templates save and load back into RDCNN."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from neffer import RDCNN, MotorMap
from neffer.perception import FastSettle, turing_analysis, turing_templates
from neffer.perception.settle import settle
from neffer.sensing import afferent_map
from neffer.tuning import (
    BlackBoxConfig,
    BlackBoxTuner,
    ProbeObjective,
    RegionScalars,
    Tuner,
    TuningConfig,
    TuringScalars,
    load_templates,
    save_templates,
    unstable_modes,
)
from neffer.tuning.objectives import SIDES

MODES = ["implicit", "unrolled", "adjoint"]


def _buffer(n: int = 48, seed: int = 0):
    """A fixed replay batch: sensor-like inputs (the first all zero), actions, DRFs."""
    g = torch.Generator().manual_seed(seed)
    cs = torch.rand(n, 9, generator=g, dtype=torch.float64)
    cs *= torch.rand(n, 9, generator=g) < 0.5
    cs[0] = 0.0
    u = torch.stack([torch.rand(n, generator=g) * 180 - 90,
                     torch.rand(n, generator=g) * 14 - 4], 1).double()
    return afferent_map(cs), u, torch.randn(n, generator=g, dtype=torch.float64)


def _tuner(par: str, obj: str, grad: str, lr: float = 0.003):
    net = RDCNN().double()
    x0, u, drf = _buffer()
    mm = MotorMap(batch_size=1, input_dim=50)
    with torch.no_grad():  # units where the patterns are, as after some phase-2 learning
        mm.w_in[0, :32] = torch.tanh(settle(net, x0[:32]).state.reshape(32, -1))
    cfg = TuningConfig(parametrisation=par, objective=obj, lr=lr, batch_size=64,
                       min_samples=1)
    tuner = Tuner(net, cfg, feature="tanh", settle={"solver": FastSettle(), "grad": grad})
    tuner.record(x0, u, drf)
    return net, mm, tuner


# the region's map comes before the templates: one gradient mode suffices for it (the modes
# agree on it too: test_the_three_modes_give_the_same_gradient)
@pytest.mark.parametrize("par, grad", [(par, grad) for par in ("turing", "full") for grad in MODES]
                         + [("region", "implicit")])
@pytest.mark.parametrize("obj", ["policy", "readout"])
def test_loss_decreases_and_templates_move(par, obj, grad):
    net, mm, tuner = _tuner(par, obj, grad)
    a0 = net.A.detach().clone()
    steps = 6 if grad == "implicit" else 3  # the other two modes cost 10-20x more
    losses = [tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])["loss"] for _ in range(steps)]
    assert losses[-1] < losses[0]
    assert float((net.A.detach() - a0).abs().max()) > 1e-3
    # the all-zero input settles on the unstable uniform state: left out, counted (until
    # tuned biases z make the uniform state no longer an equilibrium)
    first = tuner.log[0]
    assert first["unstable"] == 1 and first["used"] == 47 - first["unsettled"]
    assert tuner.totals["unstable"] == sum(e["unstable"] for e in tuner.log) >= 1


@pytest.mark.parametrize("par", ["turing", "full", "region"])
def test_the_three_modes_give_the_same_gradient(par):
    grads = {}
    for grad in MODES:
        net, mm, tuner = _tuner(par, "policy", grad)
        tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
        grads[grad] = torch.cat([p.grad.flatten() for p in tuner.param.parameters()])
    scale = float(grads["implicit"].abs().max())
    assert scale > 0
    for grad in ("unrolled", "adjoint"):
        torch.testing.assert_close(grads[grad], grads["implicit"], rtol=1e-4, atol=1e-5 * scale)


@pytest.mark.parametrize("grad", MODES)
def test_the_all_zero_input_is_detected_as_unstable(grad):
    # the uniform state is an exact equilibrium of the Turing templates, and unstable: the
    # adjoint ODE used to fail on it with "underflow in dt"
    net = RDCNN().double()
    x0 = _buffer(4)[0]
    res = settle(net, x0, grad=grad)
    assert res.converged.all() and res.stable.tolist() == [False, True, True, True]
    (res.state[1:].square().sum()).backward()
    assert torch.isfinite(net.A.grad).all() and net.A.grad.abs().max() > 0
    with torch.no_grad():
        assert settle(net, x0).stable is None  # not differentiable: not checked


def test_unsettled_samples_are_counted():
    net, mm, tuner = _tuner("full", "policy", "implicit")
    tuner.settle_kwargs["t_max"] = 0.5  # too short for any pattern to settle
    entry = tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
    assert entry["unsettled"] == entry["samples"] - entry["unstable"] > 40
    assert entry["used"] == 0 and entry["loss"] != entry["loss"]  # NaN: nothing to learn from
    assert tuner.totals["unsettled"] == entry["unsettled"]


def test_turing_scalars_are_the_handset_templates_and_the_penalty_holds_the_regime():
    net = RDCNN().double()
    par = TuringScalars(net)
    a, z = par.templates()
    assert torch.allclose(a, net.A) and torch.equal(z, torch.zeros(2, dtype=torch.float64))
    assert float(par.penalty()) == 0.0 and par.turing()["conditions_ok"] == 1.0
    with torch.no_grad():
        par.theta[0] = 0.3  # mu > 0: the homogeneous state is unstable without diffusion
    assert float(par.penalty()) > 0 and par.turing()["conditions_ok"] == 0.0
    other = RDCNN(*turing_templates(-0.1, 1.1, 1.2, 0.1, 3.0))
    other.A.data[0, 0, 0, 0] = 0.5
    with pytest.raises(ValueError, match="parametrisation=full"):
        TuringScalars(other)
    assert unstable_modes(net) > 0


def test_region_scalars_start_hand_set_and_every_step_keeps_a_turing_template_that_settles():
    net, mm, tuner = _tuner("region", "policy", "implicit", lr=0.5)  # steps far too long
    assert isinstance(tuner.param, RegionScalars) and float(tuner.param.penalty()) == 0.0
    assert tuner.param.turing()["d2"] == pytest.approx(3.0) and tuner.log == []
    tuner.config = dataclasses.replace(tuner.config, guard_samples=0)  # no guard's help
    for _ in range(8):
        entry = tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
        scalars = [entry[k] for k in ("mu", "eps", "s", "d1", "d2")]
        assert all(list(turing_analysis(*scalars).conditions.values())[:4]), scalars
        assert entry["unsettled"] == 0
    assert tuner.param.turing()["d1"] != pytest.approx(0.1)  # it moved
    with pytest.raises(ValueError, match="parametrisation=region: .*Turing form"):
        RegionScalars(RDCNN(torch.ones(2, 2, 3, 3)))


def test_saved_templates_load_back(tmp_path):
    net, mm, tuner = _tuner("full", "policy", "implicit", lr=0.01)
    for _ in range(3):
        tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
    save_templates(net, tmp_path / "templates.pt", parametrisation="full")
    back = load_templates(tmp_path / "templates.pt")
    assert torch.equal(back.A, net.A) and torch.equal(back.z, net.z)
    x0 = _buffer(8)[0]
    with torch.no_grad():
        assert torch.equal(settle(back, x0).state, settle(net, x0).state)


def test_checkpoint_continues_bit_for_bit():
    net, mm, tuner = _tuner("turing", "readout", "implicit")
    tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
    state = tuner.checkpoint()
    a = [tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])["loss"] for _ in range(2)]
    a_templates = net.A.detach().clone()
    tuner.restore(state)
    b = [tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])["loss"] for _ in range(2)]
    assert a == b and torch.equal(net.A.detach(), a_templates)


@pytest.mark.parametrize("field, value, match", [
    ("parametrisation", "scalars", "tuning.parametrisation must be one of"),
    ("objective", "mse", "tuning.objective must be one of"),
    ("lr", 0.0, "tuning.lr must be a finite number > 0"),
    ("every", 0, "tuning.every must be an int >= 1"),
    ("min_samples", 10**6, "tuning.min_samples"),
])
def test_bad_tuning_options_are_refused(field, value, match):
    with pytest.raises(ValueError, match=match):
        TuningConfig(**{field: value})


def test_the_saturated_output_feature_is_refused():
    with pytest.raises(ValueError, match="perception.feature must be 'state' or 'tanh'"):
        Tuner(RDCNN(), TuningConfig(), feature="output", settle={})


def test_the_guard_undoes_a_step_that_stops_the_settling():
    net, mm, tuner = _tuner("turing", "policy", "implicit", lr=0.5)  # a wild step
    tuner.config = TuningConfig(parametrisation="turing", lr=0.5, batch_size=64, min_samples=1,
                                min_settled=1.0, max_settle_growth=1.0)
    a0 = net.A.detach().clone()
    entry = tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])
    assert entry["undone"] == 1 and tuner.totals["undone"] == 1
    assert torch.equal(net.A.detach(), a0)  # the templates before the step


@pytest.mark.parametrize("segment", [5, 11])
def test_blackbox_trials_score_the_rf_and_keep_the_best(segment):
    net = RDCNN().double()
    bb = BlackBoxTuner(net, BlackBoxConfig(segment=segment), seed=3)
    a_handset = net.A.detach().clone()
    scores = []
    for _ in range(8 * segment):
        rf = torch.tensor([float(net.A[0, 0, 1, 1])])  # a score that depends on the templates
        entry = bb.tick(None, rf)
        if entry is not None:
            scores.append(entry["score"])
    assert len(bb.log) == 8 and bb.log[0]["mu"] == pytest.approx(-0.1, abs=1e-6)  # hand-set
    assert not torch.equal(net.A.detach(), a_handset)  # later trials settle with others
    for e in bb.log:
        assert turing_analysis(*(e[k] for k in ("mu", "eps", "s", "d1", "d2"))).ok
    bb.finish()
    best = max(bb.log, key=lambda e: e["score"])
    assert float(bb.param.theta[0]) == pytest.approx(best["mu"])
    assert bb.describe()["best_score"] == pytest.approx(best["score"])


def test_blackbox_options_are_checked():
    with pytest.raises(ValueError, match="blackbox.segment must be an int >= 1"):
        BlackBoxConfig(segment=0)
    with pytest.raises(ValueError, match="blackbox.ranges.mu must be"):
        BlackBoxConfig(ranges={"mu": (0.0, -1.0), "eps": (0.7, 1.5), "s": (0.8, 1.6),
                               "d1": (0.02, 0.3), "d2": (1.5, 5.0)})


# ------------------------------------------------------------------ the probe objective
def test_the_probe_reads_side_distance_and_sector_from_the_afferent_map():
    cs = torch.zeros(4, 9, dtype=torch.float64)
    cs[1, 7], cs[1, 1] = 0.6, 0.3  # a target, FL near
    cs[2, 7], cs[2, 4] = 0.9, 0.8  # a target, R nearest
    cs[3, 0] = 0.2  # F only
    side = torch.tensor([0.0, 10.0, -5.0, 0.0], dtype=torch.float64)
    x0 = afferent_map(cs, side=side)
    probe = ProbeObjective(50)
    sides, distance, sector = probe.labels(x0)
    assert [SIDES[i] for i in sides] == ["none", "left", "right", "none"]
    assert distance.tolist() == [0.0, 0.6, 0.9, 0.0]
    assert sector.tolist() == [0, 2, 5, 1]  # none, FL, R, F (1 + the sensor's index)
    assert SIDES[probe.labels(afferent_map(cs[1:2]))[0][0]] == "both"  # the symmetric map
    wide = ProbeObjective(2 * 49, size=7).labels(afferent_map(cs, size=7, side=side))
    assert all(torch.equal(a, b) for a, b in zip(wide, (sides, distance, sector), strict=True))
    noisy = probe.noisy(x0, torch.Generator().manual_seed(0))
    assert torch.equal(noisy == 0, x0 == 0) and torch.equal(noisy[:, 1], x0[:, 1])
    assert 0 < float((noisy - x0).abs().max()) < 0.1 and noisy.max() <= 1


def test_the_probe_objective_trains_the_templates_and_its_probe_and_counts_noisy_copies():
    net, mm, tuner = _tuner("region", "probe", "implicit", lr=0.02)
    probe0 = tuner.objective.probe.weight.detach().clone()
    a0 = net.A.detach().clone()
    losses = [tuner.step(mm.w_in[0], mm.w_out[0], mm.amp[0])["loss"] for _ in range(6)]
    assert losses[-1] < losses[0]
    assert not torch.equal(tuner.objective.probe.weight.detach(), probe0)
    assert float((net.A.detach() - a0).abs().max()) > 1e-4
    # the all-zero input (and its copy, also zero) sits on the unstable uniform state
    assert tuner.log[0]["unstable"] >= 1 and tuner.log[0]["used"] <= 47


@pytest.mark.parametrize("kwargs, match", [({"basin": -1.0}, "tuning.probe.basin"),
                                           ({"noise": float("nan")}, "tuning.probe.noise")])
def test_bad_probe_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ProbeObjective(50, **kwargs)
