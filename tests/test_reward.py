"""The reward function of eqs. (2)-(6): hand-computed learning, decay, timing, checkpoints."""

from __future__ import annotations

import copy

import pytest
import torch

from neffer.learners.reward import WEIGHT_NAMES, RewardFunction
from neffer.sensing import CS_NAMES

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
F, L, R, TAR, ORI = (CS_NAMES.index(n) for n in ("F", "L", "R", "T", "O"))


def _readings() -> tuple[torch.Tensor, list[tuple[bool, bool]], list[tuple[bool, bool]]]:
    """8 iterations for 2 robots: readings (8, 2, 9), per-iteration (collision, found) pairs.

    Robot 0 varies F, T, O (the other CSs stay at 0.25); robot 1 varies L and R (others 0).
    All values are dyadic, so every sum below is exact in binary floating point.
    """
    y = torch.zeros(8, 2, 9, dtype=torch.float64)
    y[:, 0] = 0.25
    y[:, 0, F] = torch.tensor([0, 0.25, 0.5, 1.0, 0.5, 0.25, 0.5, 1.0])
    y[:, 0, TAR] = torch.tensor([0, 0.5, 0.5, 0.75, 1.0, 0.0, 0.25, 0.5])
    y[:, 0, ORI] = torch.tensor([0, 0.5, 1.0, 1.0, 1.0, 0.0, 0.5, 0.5])
    y[:, 1, L] = torch.tensor([0.5, 1.0, 0.5, 0, 0, 0.25, 0.5, 0.5])
    y[:, 1, R] = torch.tensor([0, 0.5, 1.0, 0.5, 0, 0.5, 0.25, 0.25])
    #            t:  0      1      2      3      4      5      6      7
    col0 = [False, False, False, True, False, False, False, True]
    fnd0 = [False, False, False, False, False, True, False, True]
    col1 = [False, False, True, False, False, False, False, False]
    fnd1 = [False, False, False, False, False, False, True, False]
    return y, list(zip(col0, col1, strict=True)), list(zip(fnd0, fnd1, strict=True))


@pytest.mark.parametrize("device", DEVICES)
def test_hand_computed_sequence(device):
    # S(t) = (y(t) - y(t-1)) * max(y(t), y(t-1)), dt = 1, S(0) = 0 (first reading).
    # Robot 0:
    #   S_F = [0, .25*.25=.0625, .25*.5=.125, .5*1=.5, -.5*1=-.5, -.25*.5=-.125, .25*.5=.125,
    #          .5*1=.5]
    #   S_T = [0, .5*.5=.25, 0, .25*.75=.1875, .25*1=.25, -1*1=-1, .25*.25=.0625, .25*.5=.125]
    #   S_O = [0, .5*.5=.25, .5*1=.5, 0, 0, -1*1=-1, .5*.5=.25, 0]
    #   t=3 collision, c=1, S_hat = S(2)+S(1)+S(0):
    #       F .125+.0625+0=.1875, T 0+.25+0=.25, O .5+.25+0=.75
    #   t=5 found, c=-10, S_hat = S(4)+S(3)+S(2):
    #       F -.5+.5+.125=.125 -> -1.25, T .25+.1875+0=.4375 -> -4.375, O 0+0+.5=.5 -> -5
    #   t=7 both, c=1-10=-9, S_hat = S(6)+S(5)+S(4):
    #       F .125-.125-.5=-.5 -> 4.5, T .0625-1+.25=-.6875 -> 6.1875, O .25-1+0=-.75 -> 6.75
    #   m starts at 0 (uniform 0.5): F = .1875-1.25+4.5 = 3.4375, T = .25-4.375+6.1875 = 2.0625,
    #   O = .75-5+6.75 = 2.5; the constant CSs have S = 0 and keep m = 0.
    # Robot 1 (m starts at 0.25 * (2 * 0.75 - 1) = 0.125 everywhere):
    #   S_L = [0, .5*1=.5, -.5*1=-.5, -.5*.5=-.25, 0, .25*.25=.0625, .25*.5=.125, 0]
    #   S_R = [0, .5*.5=.25, .5*1=.5, -.5*1=-.5, -.5*.5=-.25, .5*.5=.25, -.25*.5=-.125, 0]
    #   t=2 collision, c=1, only S(1), S(0) exist: L .5 -> .625, R .25 -> .375
    #   t=6 found, c=-10, S(5)+S(4)+S(3): L .0625+0-.25=-.1875 -> +1.875 = 2.5,
    #       R .25-.25-.5=-.5 -> +5 = 5.375
    y, col, fnd = _readings()
    rf = RewardFunction(batch_size=2, window=3, init_range=0.25).to(device)
    rf.reset_parameters(uniform=torch.tensor([[0.5] * 9, [0.75] * 9]))
    assert torch.equal(rf.m.cpu(), torch.tensor([[0.0] * 9, [0.125] * 9], dtype=torch.float64))
    expected_after = {}
    for t in range(8):
        rf.observe(y[t].to(device))
        upd = rf.learn(torch.tensor(col[t], device=device), torch.tensor(fnd[t], device=device))
        assert upd.cpu().tolist() == [col[t][0] or fnd[t][0], col[t][1] or fnd[t][1]]
        expected_after[t] = rf.m.cpu().clone()
    m0 = torch.zeros(9, dtype=torch.float64)
    m0[[F, TAR, ORI]] = torch.tensor([0.1875, 0.25, 0.75], dtype=torch.float64)
    assert torch.equal(expected_after[3][0], m0)
    m0[[F, TAR, ORI]] += torch.tensor([-1.25, -4.375, -5.0], dtype=torch.float64)
    assert torch.equal(expected_after[5][0], m0)
    m0[[F, TAR, ORI]] += torch.tensor([4.5, 6.1875, 6.75], dtype=torch.float64)
    assert m0[[F, TAR, ORI]].tolist() == [3.4375, 2.0625, 2.5]
    m1 = torch.full((9,), 0.125, dtype=torch.float64)
    m1[[L, R]] = torch.tensor([0.625, 0.375], dtype=torch.float64)
    assert torch.equal(expected_after[2][1], m1)
    m1[[L, R]] = torch.tensor([2.5, 5.375], dtype=torch.float64)
    assert torch.equal(rf.m.cpu(), torch.stack([m0, m1]))
    assert rf.n_updates.cpu().tolist() == [3, 2]
    assert rf.quiet.cpu().tolist() == [0, 1]
    assert rf.n_s.cpu().tolist() == [8, 8]
    w = rf.weights_dict(0)
    assert list(w) == ["F", "FL", "FR", "L", "R", "BL", "BR", "target_distance",
                       "target_orientation"] == list(WEIGHT_NAMES)
    assert (w["F"], w["target_distance"], w["target_orientation"]) == (3.4375, 2.0625, 2.5)


def test_weights_of_a_robot_with_more_sensors_go_by_its_names():
    rf = RewardFunction(batch_size=1, n_cs=11)
    keys = tuple(WEIGHT_NAMES[:7]) + ("FML", "FMR") + tuple(WEIGHT_NAMES[7:])
    assert list(rf.weights_dict(0, keys)) == list(keys)
    with pytest.raises(ValueError, match=r"9 names for 11 weights.*WorldConfig.rf_keys"):
        rf.weights_dict(0)


def test_first_observation_and_eq3():
    rf = RewardFunction(batch_size=1, dt=0.5)
    y0 = torch.full((1, 9), 0.25, dtype=torch.float64)
    assert torch.equal(rf.observe(y0), torch.zeros(1, 9, dtype=torch.float64))
    y1 = torch.full((1, 9), 0.75, dtype=torch.float64)
    # (0.75 - 0.25) / 0.5 * max(0.75, 0.25) = 0.75
    assert torch.equal(rf.observe(y1), torch.full((1, 9), 0.75, dtype=torch.float64))
    assert torch.equal(rf.y_prev, y1)
    assert torch.equal(rf.s_hist[:, 0], torch.full((1, 9), 0.75, dtype=torch.float64))


def test_value_and_delta_use_current_weights():
    rf = RewardFunction(batch_size=2, init_range=0.5)
    rf.reset_parameters(uniform=torch.tensor([[0.75] * 9, [0.25] * 9]))  # m = +0.25, -0.25
    y = torch.full((2, 9), 0.5, dtype=torch.float64)
    assert rf.value(y).tolist() == [-9 * 0.125, 9 * 0.125]  # eq. (2): -(m * y).sum
    yp = torch.zeros(2, 9, dtype=torch.float64)
    assert torch.equal(rf.delta(y, yp), rf.value(y) - rf.value(yp))
    # without y_prev: the stored reading; no stored reading yet -> 0
    assert rf.delta(y).tolist() == [0.0, 0.0]
    rf.observe(yp)
    assert torch.equal(rf.delta(y), rf.value(y) - rf.value(yp))


def test_decay_starts_after_exactly_ten_quiet_iterations():
    rf = RewardFunction(batch_size=1)
    rf.reset_parameters(generator=torch.Generator().manual_seed(3))
    y = torch.full((1, 9), 0.5, dtype=torch.float64)  # constant: S = 0, a US changes nothing
    no = torch.tensor([False])
    yes = torch.tensor([True])
    m0 = rf.m.clone()
    for _ in range(2):  # before and after a US resets the count
        for it in range(1, 11):
            rf.observe(y)
            rf.learn(no, no)
            assert rf.quiet.item() == it
            assert torch.equal(rf.m, m0), f"decayed at quiet iteration {it}"
        rf.observe(y)
        rf.learn(no, no)  # the 11th quiet iteration decays
        assert torch.equal(rf.m, m0 * 0.9999)
        rf.observe(y)
        rf.learn(no, no)  # and so does every later one
        assert torch.equal(rf.m, m0 * 0.9999 * 0.9999)
        m0 = rf.m.clone()
        rf.observe(y)
        rf.learn(yes, no)  # US with S_hat = 0: weights kept, count reset, no decay
        assert rf.quiet.item() == 0
        assert torch.equal(rf.m, m0)


def test_inactive_robots_do_not_change():
    rf = RewardFunction(batch_size=2, quiet_before_decay=0)
    rf.reset_parameters(generator=torch.Generator().manual_seed(1))
    g = torch.Generator().manual_seed(2)
    active = torch.tensor([True, False])
    for _ in range(3):
        rf.observe(torch.rand(2, 9, dtype=torch.float64, generator=g))
    before = {k: v.clone() for k, v in rf.state_dict().items()}
    rf.observe(torch.rand(2, 9, dtype=torch.float64, generator=g), active=active)
    upd = rf.learn(torch.tensor([True, True]), torch.tensor([False, True]), active=active)
    assert upd.tolist() == [True, False]
    rf.observe(torch.rand(2, 9, dtype=torch.float64, generator=g), active=active)
    rf.learn(torch.tensor([False, False]), torch.tensor([False, False]), active=active)
    after = rf.state_dict()
    for k in before:
        assert torch.equal(after[k][1], before[k][1]), k
    assert not torch.equal(after["m"][0], before["m"][0])
    # learn alone (observe for all robots, learning frozen for robot 1) keeps robot 1's weights
    m1 = rf.m[1].clone()
    rf.observe(torch.rand(2, 9, dtype=torch.float64, generator=g))
    rf.learn(torch.tensor([True, True]), torch.tensor([True, True]), active=active)
    assert torch.equal(rf.m[1], m1)


def test_include_us_reading_switches_the_window():
    y, col, fnd = _readings()
    got = {}
    for include in (False, True):
        rf = RewardFunction(batch_size=2, window=3, init_range=0.0,
                            include_us_reading=include)
        for t in range(4):  # robot 0 collides at t = 3
            rf.observe(y[t])
            rf.learn(torch.tensor(col[t]), torch.tensor(fnd[t]))
        got[include] = rf.m[0, F].item()
    assert got[False] == 0.125 + 0.0625 + 0.0  # S(2) + S(1) + S(0)
    assert got[True] == 0.5 + 0.125 + 0.0625  # S(3) + S(2) + S(1)


def test_find_with_dropped_target_readings_keeps_h_and_p_negative():
    # Approach a target (y_tar, y_or rise), find it, the target is disabled: readings drop to 0.
    ys = [0.0, 0.25, 0.5, 0.75, 1.0, 0.0]
    for include, sign in ((False, -1.0), (True, 1.0)):
        rf = RewardFunction(batch_size=1, init_range=0.0, include_us_reading=include)
        for i, v in enumerate(ys):
            y = torch.zeros(1, 9, dtype=torch.float64)
            y[0, TAR] = y[0, ORI] = v
            rf.observe(y)
            found = torch.tensor([i == len(ys) - 1])
            rf.learn(torch.tensor([False]), found)
        assert torch.sign(rf.h).item() == sign and torch.sign(rf.p).item() == sign


def test_proximity_us_with_the_literal_window_learns_negative_h_and_p():
    # appetitive="proximity": the US comes while the target is still read (y_tar, y_or rise
    # during the approach), so eq. (4) taken literally, S(t) included, gives h, p < 0
    rf = RewardFunction(batch_size=1, init_range=0.0, include_us_reading=True,
                        appetitive="proximity")
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = torch.zeros(1, 9, dtype=torch.float64)
        y[0, TAR] = y[0, ORI] = v
        rf.observe(y)
        rf.learn(torch.tensor([False]), torch.tensor([v >= 0.5]))  # revealed from 0.5 on
    assert rf.h.item() < 0 and rf.p.item() < 0
    assert int(rf.n_updates[0]) == 3


def test_state_dict_round_trip_continues_bit_identically():
    def run(rf, g, n):
        for _ in range(n):
            rf.observe(torch.rand(3, 9, dtype=torch.float64, generator=g))
            us = torch.rand(2, 3, generator=g) < 0.2
            rf.learn(us[0], us[1], active=torch.rand(3, generator=g) < 0.9)

    a = RewardFunction(batch_size=3, quiet_before_decay=2, decay=0.9)
    a.reset_parameters(generator=torch.Generator().manual_seed(5))
    g = torch.Generator().manual_seed(6)
    run(a, g, 30)
    saved = copy.deepcopy(a.state_dict())
    g_state = g.get_state()
    assert set(saved) == {"m", "y_prev", "has_prev", "s_hist", "n_s", "quiet", "n_updates"}
    run(a, g, 40)
    b = RewardFunction(batch_size=3, quiet_before_decay=2, decay=0.9)
    b.reset_parameters(generator=torch.Generator().manual_seed(99))
    b.load_state_dict(saved)
    g.set_state(g_state)
    run(b, g, 40)
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k


def test_dtype_and_per_robot_uniform():
    rf = RewardFunction(batch_size=2, dtype=torch.float32)
    assert rf.m.dtype == rf.s_hist.dtype == torch.float32
    assert rf.observe(torch.zeros(2, 9)).dtype == torch.float32
    assert rf.m.abs().max() <= 0.01
    u = torch.tensor([[0.0] * 9, [0.999] * 9])
    rf.reset_parameters(uniform=u)
    assert torch.allclose(rf.m[0], torch.tensor(-0.01)) and (rf.m[1] > 0.0099).all()
    with pytest.raises(ValueError, match="uniform"):
        rf.reset_parameters(uniform=torch.zeros(3, 9))
    with pytest.raises(ValueError, match="shape"):
        rf.observe(torch.zeros(2, 8))


@pytest.mark.parametrize("field, value", [
    ("batch_size", 0), ("batch_size", 2.0), ("batch_size", True),
    ("window", 0), ("window", 101), ("window", 2.5),
    ("c_collision", float("nan")), ("c_collision", "1"),
    ("c_target", float("inf")),
    ("init_range", -0.1),
    ("decay", 0.0), ("decay", 1.5),
    ("quiet_before_decay", -1), ("quiet_before_decay", 1.0),
    ("dt", 0.0), ("dt", -1.0),
    ("include_us_reading", 1),
    ("appetitive", "contact"), ("appetitive", 1),
    ("dtype", torch.int64),
])
def test_bad_constructor_values_raise_naming_the_field(field, value):
    kwargs = {"batch_size": 2, field: value}
    with pytest.raises(ValueError, match=rf"RewardFunction\.{field} must be"):
        RewardFunction(**kwargs)


@pytest.mark.parametrize("kw", [{}, {"dt": 0.5, "window": 3, "quiet_before_decay": 2,
                                     "decay": 0.9}, {"dtype": torch.float32}])
def test_one_robot_matches_the_batch_bit_for_bit(kw):
    # B = 1 takes its decisions in Python; a batch must do what as many lone robots do
    batch = 4
    big = RewardFunction(batch_size=batch, **kw)
    big.reset_parameters(generator=torch.Generator().manual_seed(1))
    singles = [RewardFunction(batch_size=1, **kw) for _ in range(batch)]
    for i, rf in enumerate(singles):
        rf.load_state_dict({k: x[i:i + 1] for k, x in big.state_dict().items()})
    g = torch.Generator().manual_seed(2)
    for it in range(200):
        y = torch.rand(batch, 9, generator=g, dtype=torch.float64)
        us = torch.rand(2, batch, generator=g) < (0.5 if it % 9 == 0 else 0.05)
        active = None if it % 3 else torch.rand(batch, generator=g) < 0.8
        outs = [big.value(y), big.delta(y, big.y_prev), big.observe(y, active=active),
                big.learn(us[0], us[1], active=active)]
        for i, rf in enumerate(singles):
            a = None if active is None else active[i:i + 1]
            one = [rf.value(y[i:i + 1]), rf.delta(y[i:i + 1], rf.y_prev),
                   rf.observe(y[i:i + 1], active=a), rf.learn(us[0, i:i + 1], us[1, i:i + 1],
                                                              active=a)]
            for x, z in zip(outs, one, strict=True):
                assert torch.equal(x[i:i + 1], z) and x.dtype == z.dtype, it
    assert big.n_updates.min() > 0 and (big.quiet > 2).any()
    for k, x in big.state_dict().items():
        assert torch.equal(x, torch.cat([rf.state_dict()[k] for rf in singles])), k


def test_step_reads_float32_readings_as_their_float64_values():
    # the loop hands step() the CS vector as sensed (float32): the same numbers as the
    # float64 values of those readings
    a, b = RewardFunction(batch_size=3), RewardFunction(batch_size=3)
    a.reset_parameters(generator=torch.Generator().manual_seed(5))
    b.load_state_dict(a.state_dict())
    g = torch.Generator().manual_seed(6)
    for it in range(200):
        y = torch.rand(3, 9, generator=g)
        col, fnd, act = (torch.rand(3, 3, generator=g) < torch.tensor([[0.1], [0.05], [0.9]]))
        got, want = a.step(y, col, fnd, act), b.step(y.double(), col, fnd, act)
        for x, z in zip(got, want, strict=True):
            assert torch.equal(x, z), it
    assert int(a.n_updates.min()) > 0
    for k, x in a.state_dict().items():
        assert torch.equal(x, b.state_dict()[k]), k


def test_step_gives_the_hand_computed_weights():
    y, col, fnd = _readings()
    rf = RewardFunction(batch_size=2, window=3, init_range=0.25)
    rf.reset_parameters(uniform=torch.tensor([[0.5] * 9, [0.75] * 9]))
    for t in range(8):
        _, drf, upd = rf.step(y[t], torch.tensor(col[t]), torch.tensor(fnd[t]))
        assert upd.tolist() == [col[t][0] or fnd[t][0], col[t][1] or fnd[t][1]]
        if t == 0:
            assert drf.tolist() == [0.0, 0.0]  # no previous reading
    assert rf.m[0, [F, TAR, ORI]].tolist() == [3.4375, 2.0625, 2.5]
    assert rf.m[1, [L, R]].tolist() == [2.5, 5.375]
    assert rf.n_updates.tolist() == [3, 2] and rf.quiet.tolist() == [0, 1]


def test_step_refuses_a_wrong_shape():
    rf = RewardFunction(batch_size=2)
    with pytest.raises(ValueError, match=r"y must have shape"):
        rf.step(torch.zeros(3, 9, dtype=torch.float64), torch.zeros(2, dtype=torch.bool),
                torch.zeros(2, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"collision must have shape"):
        rf.step(torch.zeros(2, 9, dtype=torch.float64), torch.zeros(3, dtype=torch.bool),
                torch.zeros(2, dtype=torch.bool))


def test_step_follows_buffers_replaced_by_assign():
    # load_state_dict(assign=True) puts new tensors in the buffers: step() uses them
    rf, other = RewardFunction(batch_size=2), RewardFunction(batch_size=2)
    other.reset_parameters(generator=torch.Generator().manual_seed(7))
    y, hit = torch.rand(2, 9, dtype=torch.float64), torch.tensor([True, False])
    rf.step(y, hit, ~hit)
    rf.load_state_dict({k: v.clone() for k, v in other.state_dict().items()}, assign=True)
    for _ in range(3):
        got, want = rf.step(y, hit, ~hit), other.step(y, hit, ~hit)
        assert all(torch.equal(a, b) for a, b in zip(got, want, strict=True))
    assert torch.equal(rf.m, other.m) and rf.m.data_ptr() != other.m.data_ptr()


def test_pruned_weights_are_zero_and_stay_zero_while_their_cs_reads_zero():
    y, col, fnd = _readings()
    rf = RewardFunction(batch_size=2, quiet_before_decay=1)
    for t in range(4):  # some history first, with both CSs seen
        rf.step(y[t], torch.tensor(col[t]), torch.tensor(fnd[t]))
    pruned = torch.zeros(2, 9, dtype=torch.bool)
    pruned[0, [F, TAR]] = True
    before = rf.m.clone()
    rf.prune(pruned)
    assert (rf.m[0, [F, TAR]] == 0).all() and torch.equal(rf.m[1], before[1])
    for t in range(4, 8):  # from now on the loop gives the pruned CSs as 0
        rf.step(y[t].masked_fill(pruned, 0.0), torch.tensor(col[t]), torch.tensor(fnd[t]))
    assert (rf.m[0, [F, TAR]] == 0).all() and rf.n_updates[0] > 2
    assert (rf.m[0, [ORI]] != before[0, [ORI]]).all()
    with pytest.raises(ValueError, match=r"pruned must be a \(2, 9\) bool tensor"):
        rf.prune(torch.zeros(2, 7, dtype=torch.bool))
