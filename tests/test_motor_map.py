"""The Ritter-Schulten motor map of §2.3: winner, gated neighbourhood update, noise, schedules;
its compiled CPU path against the torch code."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from neffer.learners.motor_map import GATES, MotorMap

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def _line_map(batch_size=1, device="cpu", **kw) -> MotorMap:
    """A 1 x 4 lattice over 3-d inputs with hand-set input weights."""
    kw = {"input_dim": 3, "rows": 1, "cols": 4, **kw}
    mm = MotorMap(batch_size=batch_size, **kw).to(device)
    w = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=torch.float64)
    mm.w_in.copy_(w.to(mm.w_in.device).expand_as(mm.w_in))
    return mm


@pytest.mark.parametrize("device", DEVICES)
def test_winner_is_the_nearest_input_weight_lowest_index_on_ties(device):
    mm = _line_map(batch_size=4, device=device)
    v = torch.tensor([[0.1, 0, 0], [0.9, 0.2, 0], [0, 0.2, 0.9], [0.75, 0.75, 0]],
                     dtype=torch.float64, device=device)
    # the last one is equidistant from units 1 and 2 (and farther from 0 and 3): lowest index
    assert mm.winner(v).cpu().tolist() == [0, 1, 3, 1]
    assert mm.winner(v).dtype == torch.int64


def _sq_dist(v, w_in):
    """(B, N) squared distances of ``v`` (B, D) to every unit of ``w_in`` (B, N, D)."""
    return (v[:, None] - w_in).pow(2).sum(-1)


def _reference_winner(v, w_in):
    """The plain rule the winner must follow: the argmin of those distances."""
    return _sq_dist(v, w_in).argmin(-1)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("batch, shape", [(1, {}), (8, {}), (64, {}), (512, {}),
                                          (7, {"input_dim": 3, "rows": 1, "cols": 4}),
                                          (5, {"input_dim": 50, "rows": 3, "cols": 5})])
@pytest.mark.parametrize("scale", [1.0, 1e-4, 1e4])
@pytest.mark.parametrize("seed", range(3))
def test_winner_is_the_plain_distance_argmin_on_random_draws(device, batch, shape, scale, seed):
    g = torch.Generator().manual_seed(seed)
    mm = MotorMap(batch_size=batch, **shape).to(device)
    w = torch.randn(mm.w_in.shape, generator=g, dtype=torch.float64) * scale
    v = (torch.rand(batch, mm.input_dim, generator=g, dtype=torch.float64) * 2 - 1) * scale
    mm.w_in.copy_(w.to(device))
    v = v.to(device)
    assert torch.equal(mm.winner(v), _reference_winner(v, mm.w_in))
    # v near one unit of each robot: the nearest distance far below the others
    pick = torch.randint(mm.n_units, (batch,), generator=g)
    near = w[torch.arange(batch), pick] + 1e-6 * scale * torch.randn(batch, mm.input_dim,
                                                                     generator=g,
                                                                     dtype=torch.float64)
    s = mm.winner(near.to(device))
    assert torch.equal(s, _reference_winner(near.to(device), mm.w_in))
    assert torch.equal(s.cpu(), pick)


@pytest.mark.parametrize("n_patterns", [1, 2, 8, 200])
@pytest.mark.parametrize("kind", ["pm1", "mixed"])
@pytest.mark.parametrize("gate", GATES)
def test_winner_is_the_plain_distance_argmin_on_a_learning_map(n_patterns, kind, gate):
    # settled patterns lie in [-1, 1], most entries exactly +-1; with few patterns the units
    # converge onto them (distances down to ~1e-30 against |w|^2 ~ 25), where an expanded
    # |w|^2 - 2 v.w winner is wrong on most steps
    batch = 16
    g = torch.Generator().manual_seed(n_patterns)
    mm = MotorMap(batch_size=batch, t_max=500, gate=gate)
    mm.reset_parameters(generator=g)
    pats = torch.where(torch.rand(n_patterns, 25, generator=g) < 0.5, -1.0, 1.0).double()
    if kind == "mixed":  # about a third of the entries not saturated
        free = torch.rand(n_patterns, 25, generator=g) < 0.3
        pats = torch.where(free, torch.rand(n_patterns, 25, generator=g).double() * 2 - 1, pats)
    for step in range(400):
        v = pats[torch.randint(n_patterns, (batch,), generator=g)]
        s = mm.winner(v)
        assert torch.equal(s, _reference_winner(v, mm.w_in)), step
        u, s_act = mm.act(v, generator=g)
        assert torch.equal(s_act, s), step
        drf = torch.rand(batch, generator=g, dtype=torch.float64) - 0.2
        mm.learn(v, u, s, drf)
    # (batch, n_patterns): each map's nearest unit to each pattern
    d_min = (pats[None, :, None] - mm.w_in[:, None]).pow(2).sum(-1).amin(-1)
    if n_patterns <= 2:  # converged: down to the ~1e-14 rounding of |w|^2 - 2 v.w
        assert d_min.median() < 1e-14
    # on the patterns themselves, after learning
    v = pats[torch.arange(batch) % n_patterns]
    assert torch.equal(mm.winner(v), _reference_winner(v, mm.w_in))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("units", [(0, 1), (0, 63), (40, 17), (62, 63), (27, 9, 3),
                                   tuple(range(64))])
@pytest.mark.parametrize("offset", [0.0, 1e-3, 0.5])
def test_exact_ties_go_to_the_lowest_index(device, units, offset):
    g = torch.Generator().manual_seed(len(units))
    batch = 6
    mm = MotorMap(batch_size=batch).to(device)
    mm.reset_parameters(generator=g)
    v = torch.where(torch.rand(batch, 25, generator=g) < 0.5, -1.0, 1.0).double()
    v[-1] = torch.rand(25, generator=g, dtype=torch.float64) * 2 - 1  # one not saturated
    # identical copies of one unit, nearer to v than every other unit (offset 0: on v)
    copy_ = v + offset * torch.randn(batch, 25, generator=g, dtype=torch.float64) / 5
    for r in units:
        mm.w_in[:, r] = copy_.to(device)
    v = v.to(device)
    assert mm.winner(v).cpu().tolist() == [min(units)] * batch
    assert torch.equal(mm.winner(v), _reference_winner(v, mm.w_in))


@pytest.mark.parametrize("dtype, rtol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
@pytest.mark.parametrize("scale", [0.1, 1e-3, 1e-100])
@pytest.mark.parametrize("seed", range(5))
def test_near_ties_differ_only_by_rounding(dtype, rtol, scale, seed):
    # units whose differences from v are permutations of one another are at one distance in
    # exact arithmetic; summed in another order they round apart, so which of them wins is
    # rounding: the winner must be within rounding of the reference's nearest distance
    g = torch.Generator().manual_seed(seed)
    batch, d = 64, 25
    mm = MotorMap(batch_size=batch, dtype=dtype)
    mm.reset_parameters(generator=g)
    v = torch.where(torch.rand(batch, d, generator=g) < 0.5, -1.0, 1.0).to(dtype)
    diff = (scale * torch.randn(batch, d, generator=g, dtype=torch.float64)).to(dtype)
    group = torch.randperm(mm.n_units, generator=g)[:16]
    for r in group.tolist():
        mm.w_in[:, r] = v - diff[:, torch.randperm(d, generator=g)]
    s, ref = mm.winner(v), _reference_winner(v, mm.w_in)
    d2 = _sq_dist(v, mm.w_in)
    rows = torch.arange(batch)
    assert torch.isin(s, group).all()
    assert (d2[rows, s] - d2[rows, ref] <= rtol * d2[rows, ref]).all()
    if scale == 0.1:  # the group's distances did round apart, so this tested something
        assert (d2[:, group].amax(-1) > d2[:, group].amin(-1)).any()


def _one_step(device, drf, active=None):
    mm = _line_map(batch_size=2, eps=(0.5, 0.5), eps_out=(0.25, 0.25), sigma=(1.0, 1.0),
                   sigma_out=(2.0, 2.0), device=device)
    mm.w_out.copy_(torch.tensor([[-40.0, 0], [-20, 2], [20, 4], [40, 6]],
                                dtype=torch.float64, device=device).expand_as(mm.w_out))
    v = torch.tensor([[1.0, 0.5, 0.0]] * 2, dtype=torch.float64, device=device)
    u = torch.tensor([[-10.0, 8.0]] * 2, dtype=torch.float64, device=device)
    s = mm.winner(v)
    before = copy.deepcopy(mm.state_dict())
    upd = mm.learn(v, u, s, torch.tensor(drf, dtype=torch.float64, device=device),
                   active=None if active is None else torch.tensor(active, device=device))
    return mm, before, v, u, s, upd


@pytest.mark.parametrize("device", DEVICES)
def test_one_step_matches_hand_computed_values(device):
    mm, before, v, u, s, upd = _one_step(device, [1.0, 0.5])
    assert s.cpu().tolist() == [1, 1] and upd.cpu().tolist() == [True, True]
    w_in0 = before["w_in"][0].cpu()
    w_out0 = before["w_out"][0].cpu()
    for r in range(4):
        d2 = (r - 1) ** 2  # lattice distance to the winner (unit 1) on the 1 x 4 line
        h = math.exp(-d2 / (2 * 1.0 ** 2))
        h_out = math.exp(-d2 / (2 * 2.0 ** 2))
        exp_in = w_in0[r] + 0.5 * h * (v[0].cpu() - w_in0[r])
        exp_out = w_out0[r] + 0.25 * h_out * (u[0].cpu() - w_out0[r])
        torch.testing.assert_close(mm.w_in[0, r].cpu(), exp_in, rtol=1e-14, atol=1e-14)
        torch.testing.assert_close(mm.w_out[0, r].cpu(), exp_out, rtol=1e-14, atol=1e-14)
    # the winner, e.g.: w_in_1 = (1,0,0) + 0.5 * ((1,.5,0) - (1,0,0)) = (1, .25, 0)
    assert mm.w_in[0, 1].cpu().tolist() == [1.0, 0.25, 0.0]
    # w_out_1 = (-20, 2) + 0.25 * ((-10, 8) - (-20, 2)) = (-17.5, 3.5)
    assert mm.w_out[0, 1].cpu().tolist() == [-17.5, 3.5]
    # the winner moves a larger fraction of its way to v than its neighbours, which move more
    # than the far unit 3
    old = before["w_in"][0].cpu()
    frac = ((mm.w_in[0].cpu() - old).norm(dim=-1) / (v[0].cpu() - old).norm(dim=-1))
    assert frac[1] > frac[0] > 0 and frac[1] > frac[2] > frac[3] > 0
    torch.testing.assert_close(frac, 0.5 * torch.exp(-torch.tensor([1.0, 0, 1, 4]) / 2).double())
    assert mm.t.cpu().tolist() == [1, 1]
    assert mm.wins[0].cpu().tolist() == [0, 1, 0, 0]


@pytest.mark.parametrize("drf, active, expect", [
    ([1.0, 1.0], None, [True, True]),
    ([0.0, -1.0], None, [False, False]),  # DRF > 0 strictly
    ([1e-12, -1e-12], None, [True, False]),
    ([1.0, 1.0], [False, True], [False, True]),  # inactive robots never learn
])
def test_update_only_when_drf_positive_and_active(drf, active, expect):
    mm, before, v, u, s, upd = _one_step("cpu", drf, active)
    assert upd.tolist() == expect
    after = mm.state_dict()
    for i, changed in enumerate(expect):
        for k in ("w_in", "w_out", "amp", "t", "wins"):
            same = torch.equal(after[k][i], before[k][i])
            assert same != changed, (k, i)


def test_noise_bounds_greedy_and_limits():
    g = torch.Generator().manual_seed(0)
    mm = MotorMap(batch_size=400, noise_init=0.75)
    mm.reset_parameters(generator=g)
    v = torch.where(torch.rand(400, 25, generator=g) < 0.5, -1.0, 1.0).double()
    noise = torch.rand(400, 2, generator=g, dtype=torch.float64)
    u, s = mm.act(v, noise)
    rows = torch.arange(400)
    base, amp = mm.w_out[rows, s], mm.amp[rows, s]
    low = torch.tensor(mm.action_low, dtype=torch.float64)
    high = torch.tensor(mm.action_high, dtype=torch.float64)
    assert torch.equal(amp, (0.75 * (high - low) / 2).expand_as(amp))
    assert (u >= base - amp).all() and (u <= base + amp).all()
    assert (u >= low).all() and (u <= high).all()
    assert ((u == low) | (u == high)).any()  # some actions were clipped
    torch.testing.assert_close(u, (base + amp * (2 * noise - 1)).clamp(low, high))
    greedy, s2 = mm.act(v, explore=False)
    assert torch.equal(s2, s) and torch.equal(greedy, base)
    # noise 0 gives the lower edge w_out - amp (clipped); a generator may replace the tensor
    u0, _ = mm.act(v, torch.zeros(400, 2, dtype=torch.float64))
    assert torch.equal(u0, torch.maximum(base - amp, low))
    ug, _ = mm.act(v, generator=torch.Generator().manual_seed(1))
    un, _ = mm.act(v, torch.rand(400, 2, generator=torch.Generator().manual_seed(1),
                                 dtype=torch.float64))
    assert torch.equal(ug, un)
    with pytest.raises(ValueError, match="noise"):
        mm.act(v)


def test_schedules():
    mm = MotorMap(batch_size=4, t_max=1000)
    mm.t.copy_(torch.tensor([0, 500, 1000, 5000]))
    r = mm.rates()
    for name, (x_i, x_f) in (("eps", (0.5, 0.01)), ("eps_out", (0.5, 0.05)),
                             ("sigma", (2.0, 0.5)), ("sigma_out", (2.0, 0.5))):
        expect = torch.tensor([x_i, math.sqrt(x_i * x_f), x_f, x_f], dtype=torch.float64)
        torch.testing.assert_close(r[name], expect, rtol=1e-12, atol=0)
        assert r[name][0].item() == x_i


def test_amplitude_decays_on_wins_down_to_the_floor():
    mm = _line_map(noise_init=0.5, noise_floor=0.1, noise_decay=0.5)
    half = torch.tensor([90.0, 7.0], dtype=torch.float64)  # (high - low) / 2 of the defaults
    v = torch.tensor([[1.0, 0, 0]], dtype=torch.float64)
    u = torch.tensor([[0.0, 0.0]], dtype=torch.float64)
    expected = [0.25, 0.125, 0.1, 0.1]  # 0.5 * 0.5^k, floored at 0.1 (fractions of half range)
    for frac in expected:
        s = mm.winner(v)
        assert s.item() == 1
        mm.learn(v, u, s, torch.tensor([1.0], dtype=torch.float64))
        torch.testing.assert_close(mm.amp[0, 1], frac * half, rtol=1e-15, atol=0)
    # the other units keep their initial amplitude; a rejected step does not shrink it
    assert torch.equal(mm.amp[0, [0, 2, 3]], (0.5 * half).expand(3, 2))
    mm.learn(v, u, torch.tensor([0]), torch.tensor([-1.0], dtype=torch.float64))
    assert torch.equal(mm.amp[0, 0], 0.5 * half)
    assert mm.wins[0].tolist() == [0, 4, 0, 0] and mm.distinct_winners().tolist() == [1]


def test_baseline_gate():
    mm = _line_map(batch_size=2, gate="baseline", baseline_rate=0.1)
    v = torch.tensor([[1.0, 0, 0]] * 2, dtype=torch.float64)
    u = torch.zeros(2, 2, dtype=torch.float64)
    s = mm.winner(v)  # unit 1 for both robots
    d = lambda *x: torch.tensor(x, dtype=torch.float64)  # noqa: E731
    # b_1 = 0: DRF 0.5 > 0 passes, b_1 -> 0 + 0.1 * 0.5 = 0.05; robot 1 is inactive
    upd = mm.learn(v, u, s, d(0.5, 0.5), active=torch.tensor([True, False]))
    assert upd.tolist() == [True, False]
    torch.testing.assert_close(mm.b[:, 1], d(0.05, 0.0), rtol=1e-15, atol=0)
    # DRF 0.04 > 0 but not > b_1 = 0.05: rejected, b_1 still tracks it: 0.05 + 0.1 * (-0.01)
    upd = mm.learn(v, u, s, d(0.04, 0.04))
    assert upd.tolist() == [False, True]
    torch.testing.assert_close(mm.b[:, 1], d(0.049, 0.004), rtol=1e-12, atol=0)
    assert mm.t.tolist() == [1, 1]
    # the positive gate leaves the baselines alone
    mp = _line_map(gate="positive")
    mp.learn(v[:1], u[:1], s[:1], d(0.5))
    assert torch.equal(mp.b, torch.zeros_like(mp.b))


def test_state_dict_round_trip_continues_bit_identically():
    def run(mm, g, n):
        for _ in range(n):
            v = torch.where(torch.rand(3, 25, generator=g) < 0.5, -1.0, 1.0).double()
            u, s = mm.act(v, generator=g)
            drf = torch.randn(3, generator=g, dtype=torch.float64)
            mm.learn(v, u, s, drf, active=torch.rand(3, generator=g) < 0.8)

    kw = {"batch_size": 3, "gate": "baseline", "t_max": 50}
    a = MotorMap(**kw)
    a.reset_parameters(generator=torch.Generator().manual_seed(1))
    g = torch.Generator().manual_seed(2)
    run(a, g, 30)
    saved = copy.deepcopy(a.state_dict())
    assert set(saved) == {"w_in", "w_out", "amp", "b", "t", "wins", "grid"}
    g_state = g.get_state()
    run(a, g, 40)
    b = MotorMap(**kw)
    b.reset_parameters(generator=torch.Generator().manual_seed(7))
    b.load_state_dict(saved)
    g.set_state(g_state)
    run(b, g, 40)
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k


def test_reset_parameters_ranges_and_uniform():
    mm = MotorMap(batch_size=2, rows=2, cols=3, input_dim=4)
    assert mm.grid.tolist() == [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2]]
    assert mm.w_in.min() >= -1 and mm.w_in.max() <= 1
    low = torch.tensor(mm.action_low, dtype=torch.float64)
    high = torch.tensor(mm.action_high, dtype=torch.float64)
    assert (mm.w_out >= low).all() and (mm.w_out <= high).all()
    n = 6 * (4 + 2)
    uni = torch.zeros(2, n, dtype=torch.float64)
    uni[1] = 0.5
    mm.reset_parameters(uniform=uni)
    assert (mm.w_in[0] == -1).all() and (mm.w_in[1] == 0).all()
    assert torch.equal(mm.w_out[0], low.expand(6, 2))
    assert torch.equal(mm.w_out[1], ((low + high) / 2).expand(6, 2))
    with pytest.raises(ValueError, match="uniform"):
        mm.reset_parameters(uniform=torch.zeros(2, n - 1))
    m32 = MotorMap(batch_size=1, dtype=torch.float32)
    assert m32.w_in.dtype == m32.w_out.dtype == m32.amp.dtype == torch.float32
    assert m32.act(torch.ones(1, 25), explore=False)[0].dtype == torch.float32


@pytest.mark.parametrize("seed", range(5))
def test_toy_contextual_bandit_learns_the_turn_signs(seed):
    # 2 input patterns; DRF = +1 when the turn has the sign wanted for the pattern, else -1.
    # noise_init = 1: every unit can try both signs, so the positive gate cannot lock a unit
    # whose initial turn is wrong (with 0.5 a unit farther than 45 degrees on the wrong side
    # never sees DRF > 0 unless a neighbour's updates drag it across).
    g = torch.Generator().manual_seed(seed)
    mm = MotorMap(batch_size=1, noise_init=1.0)
    mm.reset_parameters(generator=g)
    pats = torch.ones(2, 25, dtype=torch.float64)
    pats[1, 1::2] = -1.0
    want = torch.tensor([1.0, -1.0], dtype=torch.float64)
    for i in range(300):
        k = i % 2
        u, s = mm.act(pats[k:k + 1], generator=g)
        drf = torch.where(torch.sign(u[:, 0]) == want[k], 1.0, -1.0).double()
        mm.learn(pats[k:k + 1], u, s, drf)
    assert mm.t.item() > 150
    for k in range(2):
        u, s = mm.act(pats[k:k + 1], explore=False)
        assert torch.sign(mm.w_out[0, s.item(), 0]) == want[k] == torch.sign(u[0, 0])


@pytest.mark.parametrize("field, value", [
    ("batch_size", 0), ("input_dim", 0), ("rows", 0), ("cols", 1.5),
    ("action_low", (-90.0,)), ("action_low", (float("nan"), 0.0)),
    ("action_high", (-100.0, 10.0)),  # not above action_low
    ("eps", (0.0, 0.1)), ("eps", (0.5, 1.5)), ("eps", 0.5),
    ("eps_out", (0.5, -0.1)),
    ("sigma", (0.0, 1.0)), ("sigma_out", (2.0, float("inf"))),
    ("t_max", 0), ("t_max", 10.0),
    ("noise_init", -0.1), ("noise_init", 1.5),
    ("noise_floor", 0.6),  # above noise_init
    ("noise_decay", 0.0), ("noise_decay", 1.01),
    ("gate", "greedy"),
    ("baseline_rate", 0.0),
    ("dtype", torch.int32),
])
def test_bad_args_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"MotorMap\.{field} must"):
        MotorMap(**{"batch_size": 2, field: value})


@pytest.mark.parametrize("t_max", [1000, 100_000])  # tabulated schedule / computed per step
def test_rates_are_the_one_robot_schedule_in_any_batch(t_max):
    # every robot gets the values anneal gives a lone robot, bit for bit, whatever the batch
    t = torch.tensor([0, 1, 7, 333, 999, 1000, 1001, 5000, t_max - 1, t_max, 3 * t_max] * 6)
    mm = MotorMap(batch_size=len(t), t_max=t_max)
    mm.t.copy_(t)
    r = mm.rates()
    for name in ("eps", "eps_out", "sigma", "sigma_out"):
        alone = torch.cat([MotorMap.anneal(getattr(mm, name), t[i:i + 1], t_max)
                           for i in range(len(t))])
        assert torch.equal(r[name], alone), name


def _run_maps(maps, batch, steps, seed, **act_kw):
    """Drive ``maps`` (a list: one map of ``batch`` robots, or ``batch`` one-robot maps) with
    the same random inputs; inactive robots are given winner -1, as the loop does."""
    g = torch.Generator().manual_seed(seed)
    d = maps[0].input_dim
    for _ in range(steps):
        v = torch.rand(batch, d, generator=g, dtype=torch.float64) * 2 - 1
        noise = torch.rand(batch, 2, generator=g, dtype=torch.float64)
        drf = torch.randn(batch, generator=g, dtype=torch.float64)
        active = torch.rand(batch, generator=g) < 0.7
        if len(maps) == 1:
            u, s = maps[0].act(v, noise, **act_kw)
            maps[0].learn(v, u, torch.where(active, s, -1), drf, active=active)
            continue
        for i, mm in enumerate(maps):
            u, s = mm.act(v[i:i + 1], noise[i:i + 1], **act_kw)
            mm.learn(v[i:i + 1], u, torch.where(active[i:i + 1], s, -1), drf[i:i + 1],
                     active=active[i:i + 1])


@pytest.mark.parametrize("gate", ["positive", "baseline"])
@pytest.mark.parametrize("kw", [{}, {"rows": 3, "cols": 5, "input_dim": 4, "t_max": 40},
                                {"t_max": 100_000}, {"dtype": torch.float32}])
def test_one_robot_maps_match_the_batched_map_bit_for_bit(gate, kw):
    # a batch of robots must do exactly what as many lone robots do (the compiled path, and
    # the torch code for float32)
    batch = 5
    kw = {"gate": gate, "noise_init": 1.0, **kw}
    big = MotorMap(batch_size=batch, **kw)
    big.reset_parameters(generator=torch.Generator().manual_seed(3))
    singles = [MotorMap(batch_size=1, **kw) for _ in range(batch)]
    for i, mm in enumerate(singles):
        mm.load_state_dict({k: x[i:i + 1] if k != "grid" else x
                            for k, x in big.state_dict().items()})
    for explore in (True, False):
        _run_maps([big], batch, 60, seed=4, explore=explore)
        _run_maps(singles, batch, 60, seed=4, explore=explore)
    assert big.t.min() > 0
    for k, x in big.state_dict().items():
        if k != "grid":
            assert torch.equal(x, torch.cat([mm.state_dict()[k] for mm in singles])), k


def _drive(mm, batch, steps, seed, explore=True, masks=True):
    """``steps`` act/learn steps of ``mm`` on random inputs (inactive robots given winner -1,
    as the loop does): the (action, winner, applied) of each step."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(steps):
        v = torch.rand(batch, mm.input_dim, generator=g, dtype=torch.float64) * 2 - 1
        noise = torch.rand(batch, 2, generator=g, dtype=torch.float64)
        drf = torch.randn(batch, generator=g, dtype=torch.float64)
        active = torch.rand(batch, generator=g) < 0.7 if masks else None
        u, s = mm.act(v, noise, explore=explore)
        upd = mm.learn(v, u, s if active is None else torch.where(active, s, -1), drf,
                       active=active)
        out.append((u, s, upd))
    return out


def _reference_step(mm, w, v, u, s, drf, active):
    """The rule of §2.3 for one robot in plain Python (the reference of the batched code):
    ``w`` its state as nested lists (``w_in``, ``w_out``, ``amp``, ``b``, ``t``, ``wins``),
    updated in place; returns whether it learned."""
    if not active:
        return False
    s %= mm.n_units
    if mm.gate == "baseline":
        passed = drf > w["b"][s]
        w["b"][s] += mm.baseline_rate * (drf - w["b"][s])
    else:
        passed = drf > 0
    if not passed:
        return False
    t = min(w["t"], mm.t_max) / mm.t_max
    eps, eps_out, sig, sig_out = (x_i * math.pow(x_f / x_i, t) for x_i, x_f in
                                  (mm.eps, mm.eps_out, mm.sigma, mm.sigma_out))
    si, sj = divmod(s, mm.cols)
    for r in range(mm.n_units):
        ri, rj = divmod(r, mm.cols)
        d2 = (ri - si) ** 2 + (rj - sj) ** 2
        h, h_out = math.exp(-d2 / (2 * sig ** 2)), math.exp(-d2 / (2 * sig_out ** 2))
        w["w_in"][r] = [x + eps * h * (a - x) for x, a in zip(w["w_in"][r], v, strict=True)]
        w["w_out"][r] = [x + eps_out * h_out * (a - x)
                         for x, a in zip(w["w_out"][r], u, strict=True)]
    half = [(hi - lo) / 2 for lo, hi in zip(mm.action_low, mm.action_high, strict=True)]
    w["amp"][s] = [max(a * mm.noise_decay, mm.noise_floor * h)
                   for a, h in zip(w["amp"][s], half, strict=True)]
    w["t"] += 1
    w["wins"][s] += 1
    return True


def _reference_act(mm, w, v, noise, explore):
    dist = [sum((a - x) ** 2 for a, x in zip(v, row, strict=True)) for row in w["w_in"]]
    s = dist.index(min(dist))
    u = list(w["w_out"][s])
    if explore:
        u = [x + a * (2 * n - 1) for x, a, n in zip(u, w["amp"][s], noise, strict=True)]
    u = [min(max(x, lo), hi) for x, lo, hi in zip(u, mm.action_low, mm.action_high,
                                                   strict=True)]
    return u, s


@pytest.mark.parametrize("gate", GATES)
@pytest.mark.parametrize("kw", [{"rows": 3, "cols": 5, "input_dim": 4, "t_max": 40},
                                {"rows": 1, "cols": 4, "input_dim": 3},
                                {"input_dim": 50, "t_max": 100_000}])  # rates per step
@pytest.mark.parametrize("explore", [True, False])
def test_act_and_learn_follow_the_rule_of_section_2_3(gate, kw, explore):
    # the batched tensor code against the rule written out robot by robot, unit by unit
    batch = 4
    mm = MotorMap(batch_size=batch, gate=gate, noise_init=1.0, **kw)
    mm.reset_parameters(generator=torch.Generator().manual_seed(3))
    ref = [{k: getattr(mm, k)[i].tolist() for k in ("w_in", "w_out", "amp", "b", "t", "wins")}
           for i in range(batch)]
    g = torch.Generator().manual_seed(4)
    learned = 0
    for _ in range(60):
        v = torch.rand(batch, mm.input_dim, generator=g, dtype=torch.float64) * 2 - 1
        noise = torch.rand(batch, 2, generator=g, dtype=torch.float64)
        drf = torch.randn(batch, generator=g, dtype=torch.float64)
        active = torch.rand(batch, generator=g) < 0.7
        u, s = mm.act(v, noise, explore=explore)
        upd = mm.learn(v, u, torch.where(active, s, -1), drf, active=active)
        for i in range(batch):
            ru, rs = _reference_act(mm, ref[i], v[i].tolist(), noise[i].tolist(), explore)
            assert int(s[i]) == rs
            assert u[i].tolist() == pytest.approx(ru, abs=1e-12)
            rl = _reference_step(mm, ref[i], v[i].tolist(), u[i].tolist(),
                                 rs if active[i] else -1, float(drf[i]), bool(active[i]))
            assert bool(upd[i]) == rl
            learned += rl
    assert 0 < learned < 60 * batch  # both sides of the gate
    for i in range(batch):
        for k, x in ref[i].items():
            want = torch.tensor(x, dtype=getattr(mm, k).dtype)
            torch.testing.assert_close(getattr(mm, k)[i], want, rtol=1e-10, atol=1e-12)




def test_the_collision_penalty_is_taken_off_drf_where_the_action_ended_in_a_contact():
    drf = torch.tensor([1.5, -0.5, 2.0], dtype=torch.float64)
    hit = torch.tensor([True, False, True])
    assert torch.equal(MotorMap(batch_size=3).reinforcement(drf, hit), drf)  # the paper's
    got = MotorMap(batch_size=3, collision_penalty=100.0).reinforcement(drf, hit)
    assert got.tolist() == [-98.5, -0.5, -98.0]
    with pytest.raises(ValueError, match="MotorMap.collision_penalty"):
        MotorMap(batch_size=1, collision_penalty=-1.0)
