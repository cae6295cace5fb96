"""What the motor map reads (``neffer.perception.encoders``): each code's width and values, the
loop without a settle, every ``encoder=`` option end to end, the random code's matrix, the
net of ``no_diffusion``, the refusals, and the stability measure."""

from __future__ import annotations

import json

import pytest
import torch
from conftest import TINY, compose_config

from neffer import ENCODERS, RDCNN, Encoder, Loop, Modes, RobotRNG, WorldBatch
from neffer.app import run_experiment
from neffer.config import ConfigError, build
from neffer.perception.encoders import perturb_cs, random_projection, winner_change_fraction
from neffer.perception.features import FEATURES, pattern_feature
from neffer.perception.settle import settle
from neffer.sensing import afferent_map

C, N = 9, 5
SETTLE = {"on_unsettled": "ignore"}  # the uncoupled cells of no_diffusion relax slowly
WIDTH = {"turing": {"output": 25, "state": 50, "tanh": 50},
         "afferent": dict.fromkeys(FEATURES, 2 * N * N),
         "cs": dict.fromkeys(FEATURES, C),
         "random": {"output": 25, "state": 50, "tanh": 50},
         "no_diffusion": {"output": 25, "state": 50, "tanh": 50}}


def _cs(n: int = 4, seed: int = 0) -> torch.Tensor:
    """CS vectors in [0, 1], some CSs at 0 (nothing sensed)."""
    g = torch.Generator().manual_seed(seed)
    cs = torch.rand(n, C, generator=g, dtype=torch.float64)
    return torch.where(torch.rand(n, C, generator=g, dtype=torch.float64) < 0.3, 0.0, cs)


def _net(name: str) -> RDCNN:
    return RDCNN.from_turing(-0.1, 1.1, 1.2, 0.0, 0.0) if ENCODERS[name].uncoupled else RDCNN()


def test_the_registry_is_the_table():
    assert set(ENCODERS) == set(WIDTH)
    assert [n for n, s in ENCODERS.items() if s.settles] == ["turing", "no_diffusion"]


@pytest.mark.parametrize("feature", list(FEATURES))
@pytest.mark.parametrize("name", list(ENCODERS))
def test_every_code_has_its_width(name, feature):
    enc, net, cs = Encoder(name), _net(name), _cs()
    assert enc.dim(feature, N, C) == WIDTH[name][feature]
    v = enc.encode(cs, net, feature=feature, settle=SETTLE)
    assert v.shape == (4, WIDTH[name][feature]) and torch.isfinite(v).all()


@pytest.mark.parametrize("feature", list(FEATURES))
def test_turing_is_the_pattern_feature(feature):
    cs, net = _cs(), RDCNN()
    x0 = afferent_map(cs, size=N, dtype=net.A.dtype)
    settled = settle(net, x0)
    assert torch.equal(Encoder()(cs, x0, settled, feature), pattern_feature(settled, feature))
    assert torch.equal(Encoder("afferent")(cs, x0), x0.reshape(4, -1))
    assert torch.equal(Encoder("cs")(cs, x0), cs)


def test_a_code_refuses_what_it_lacks():
    cs = _cs()
    with pytest.raises(ValueError, match="reads the settled pattern"):
        Encoder("turing")(cs, afferent_map(cs))
    with pytest.raises(ValueError, match="reads the afferent map's x0"):
        Encoder("random")(cs)
    with pytest.raises(ValueError, match=r"Encoder.name must be one of \('turing'"):
        Encoder("pixels")
    with pytest.raises(ValueError, match="Encoder.seed must be an int"):
        Encoder("random", seed=-1)


def _loop(name: str, feature: str = "output", seeds=(0, 1)) -> tuple[Loop, Modes]:
    parts = build(compose_config("navigation=paper", f"encoder={name}", f"cnn.feature={feature}"))
    agent = parts.make_agent(len(seeds))
    rng = RobotRNG(list(seeds))
    agent.reward.reset_parameters(uniform=rng.uniform(C))
    loop = Loop(WorldBatch(parts.layout, batch_size=len(seeds), config=parts.world), agent, rng)
    modes = Modes.fill(len(seeds), learn_rf=True, policy=agent.policy_index("motor_map"),
                       learn_mm=True, explore_mm=True)
    return loop, modes


def _code(name: str, cs: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
    """The code without dynamics, written out (in the dtype of its source)."""
    if name == "afferent":
        return x0.reshape(x0.shape[0], -1)
    return cs if name == "cs" else cs @ random_projection(0, C, 25).to(cs.dtype)


@pytest.mark.parametrize("name", ["afferent", "cs", "random"])
def test_a_code_without_dynamics_runs_no_settle(name, monkeypatch):
    loop, modes = _loop(name)

    def refuse(*args, **kwargs):
        raise AssertionError("settled")

    monkeypatch.setattr("neffer.loop.settle", refuse)
    used = 0
    for _ in range(30):
        it = loop.step(modes)
        assert it.pattern is None and it.settle_time is None and it.converged is None
        assert it.x0 is not None
        if it.used_mm.any():  # what the map read is the code of the iteration's reading
            want = _code(name, it.reading.cs, it.x0)
            assert torch.equal(loop.prev_v, want.to(loop.prev_v.dtype))
            used += 1
    assert used > 0
    assert loop.agent.motor_map.input_dim == WIDTH[name]["output"]


def test_the_loop_checks_the_maps_width_and_the_nets_coupling():
    loop, _ = _loop("cs")
    agent = loop.agent
    agent.encoder = Encoder("afferent")
    with pytest.raises(ValueError, match="reads 9 inputs, the 'afferent' code"):
        Loop(loop.world, agent, loop.rng)
    agent.encoder = Encoder("no_diffusion")
    with pytest.raises(ValueError, match="without spatial coupling"):
        Loop(loop.world, agent, loop.rng)


@pytest.mark.filterwarnings("ignore:.*did not settle by t_max:UserWarning")  # no_diffusion's
@pytest.mark.parametrize("name", list(ENCODERS))
def test_every_encoder_option_runs_an_experiment(name, tmp_path):
    summary = run_experiment(compose_config(*TINY, "eval=none", f"encoder={name}"), tmp_path,
                             progress_bar=False)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["templates"]["encoder"] == name
    run = summary["runs"][0]
    assert run["phase_2"]["iterations"] > 0 and run["phase_2"]["mm_updates"] > 0
    settles = ENCODERS[name].settles
    for seg in ("phase_1", "phase_2", "eval_training", "control"):
        for key in ("distinct_patterns", "settle_time_mean", "settle_time_max", "unsettled"):
            assert (run[seg][key] is not None) == settles, (seg, key)
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    settle = [r.split(",")[-1] for r in rows[1:]]
    assert all((s == "nan") != settles for s in settle)
    if name == "no_diffusion":
        assert on_disk["templates"]["turing"]["d1"] == on_disk["templates"]["turing"]["d2"] == 0


@pytest.mark.parametrize("name", list(ENCODERS))
def test_the_motor_map_is_as_wide_as_the_code(name):
    for feature in ("output", "tanh"):
        parts = build(compose_config(f"encoder={name}", f"cnn.feature={feature}"))
        assert parts.encoder == Encoder(name)
        assert parts.make_agent(2).motor_map.input_dim == WIDTH[name][feature]


def test_the_random_code_is_one_seeded_matrix_for_every_robot():
    w = random_projection(0, C, 25)
    assert torch.equal(w, random_projection(0, C, 25))
    assert not torch.equal(w, random_projection(1, C, 25))
    cs = _cs(6)
    x0 = afferent_map(cs)
    v = Encoder("random")(cs, x0)
    assert torch.equal(v, cs @ w)  # one matrix, every row
    for i in range(6):
        assert torch.allclose(Encoder("random")(cs[i:i + 1], x0[i:i + 1]), v[i:i + 1])
    assert not torch.equal(Encoder("random", seed=1)(cs, x0), v)
    assert build(compose_config("encoder=random", "encoder.seed=7")).encoder.seed == 7
    # entries N(0, 1/C): the code of a CS vector of ones has unit variance
    wide = random_projection(0, C, 20000)
    assert float(wide.std()) * C ** 0.5 == pytest.approx(1.0, rel=0.03)
    assert float(torch.ones(1, C, dtype=torch.float64).matmul(wide).var()) == pytest.approx(
        1.0, rel=0.05)


def test_no_diffusion_is_the_uncoupled_net():
    cfg = compose_config("encoder=no_diffusion", "perception=highgain")
    assert cfg.encoder.name == "no_diffusion"
    assert cfg.perception.d1 == cfg.perception.d2 == 0 and cfg.perception.eps == 6.0
    parts = build(cfg)
    off = parts.net.A.clone()
    off[..., 1, 1] = 0
    assert not off.any() and parts.net.A[0, 0, 1, 1] != 0  # each cell's own dynamics stay
    with pytest.raises(ConfigError, match=r"^perception.d1, perception.d2: encoder=no_diff"):
        build(compose_config("encoder=no_diffusion", "perception.d1=0.1"))


@pytest.mark.parametrize("cnn, name, why", [
    ("tuned", "cs", "reads no settled pattern"),
    ("blackbox", "afferent", "reads no settled pattern"),
    ("tuned", "no_diffusion", "move them off 0"),
])
def test_the_tuners_refuse_another_code(cnn, name, why):
    with pytest.raises(ConfigError, match=f"^encoder: cnn={cnn} tunes the templates through "
                                          f"the settled pattern.*{why}"):
        build(compose_config(f"cnn={cnn}", f"encoder={name}"))


def test_the_experiment_refuses_a_tuner_on_another_code():
    from neffer import Experiment

    parts = build(compose_config(*TINY, "cnn=tuned"))

    def make(batch_size: int):
        agent = parts.make_agent(batch_size)
        agent.encoder = Encoder("random")  # the turing code's width: only the code differs
        return agent

    with pytest.raises(ValueError, match="tunes the templates through the settled pattern"):
        Experiment(make_agent=make, world_config=parts.world, layout=parts.layout,
                   eval_layouts=parts.eval_layouts, seeds=parts.seeds, protocol=parts.protocol)


@pytest.mark.parametrize("override, key", [
    ("encoder.name=pixels", "encoder: Encoder.name must be one of ('turing', 'afferent', "),
    ("encoder.seed=-1", "encoder: Encoder.seed must be an int"),
])
def test_bad_encoder_values_name_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        build(compose_config(override))
    assert str(err.value).startswith(key)


def test_a_config_from_before_the_encoder_group_reads_the_pattern():
    from omegaconf import OmegaConf

    cfg = compose_config()
    OmegaConf.set_struct(cfg, False)
    del cfg["encoder"]
    assert build(cfg).encoder == Encoder()


# ---------------------------------------------------------------------------- stability
def test_sensor_noise_moves_only_what_is_sensed_and_stays_in_range():
    cs = _cs(200)
    noisy = perturb_cs(cs, 0.02, torch.Generator().manual_seed(1))
    assert torch.equal(noisy[cs == 0], cs[cs == 0])
    assert ((noisy >= 0) & (noisy <= 1)).all() and not torch.equal(noisy, cs)
    assert float((noisy - cs)[(cs > 0.1) & (cs < 0.9)].std()) == pytest.approx(0.02, rel=0.1)
    assert torch.equal(perturb_cs(cs, 0.0), cs)


@pytest.mark.parametrize("name", list(ENCODERS))
def test_no_noise_changes_no_winner(name):
    enc, net = Encoder(name), _net(name)
    w_in = torch.rand(16, enc.dim("output", N, C), generator=torch.Generator().manual_seed(2),
                      dtype=torch.float64) * 2 - 1
    args = (enc, w_in, _cs(12), net)
    assert winner_change_fraction(*args, settle=SETTLE, noise=0.0) == 0.0
    frac = winner_change_fraction(*args, settle=SETTLE, noise=0.02,
                                  generator=torch.Generator().manual_seed(3))
    assert 0.0 <= frac <= 1.0


def test_the_winner_changes_where_the_noise_crosses_between_two_units():
    # every reading senses one CS at 0.5, just on unit 0's side of the boundary between two
    # units that differ only there: the noisy winner is unit 1 exactly where the noise on
    # that CS carries it over the midpoint 0.5005, about half the readings
    cs = torch.zeros(500, C, dtype=torch.float64)
    cs[:, 0] = 0.5
    w_in = torch.zeros(2, C, dtype=torch.float64)
    w_in[0, 0], w_in[1, 0] = 0.5 - 1e-3, 0.5 + 2e-3
    noisy = perturb_cs(cs, 0.02, torch.Generator().manual_seed(4))
    expect = float((noisy[:, 0] > 0.5 + 0.5e-3).to(torch.float64).mean())
    frac = winner_change_fraction(Encoder("cs"), w_in, cs, RDCNN(),
                                  generator=torch.Generator().manual_seed(4))
    assert frac == expect and 0.3 < frac < 0.7
    # units far from every reading: 2% noise never moves the winner
    far = torch.stack([torch.full((C,), -5.0), torch.full((C,), 5.0)]).to(torch.float64)
    assert winner_change_fraction(Encoder("cs"), far, cs, RDCNN(), noise=0.02,
                                  generator=torch.Generator().manual_seed(4)) == 0.0


def test_the_stability_measure_checks_its_shapes():
    with pytest.raises(ValueError, match="w_in has 9 inputs, the 'turing' code 25"):
        winner_change_fraction(Encoder(), torch.zeros(4, C), _cs(), RDCNN())
    with pytest.raises(ValueError, match=r"cs must be \(n, C\)"):
        winner_change_fraction(Encoder("cs"), torch.zeros(4, C), torch.zeros(C), RDCNN())
