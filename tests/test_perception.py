"""The RD-CNN perception core: patterns, symmetry, settle paths, gradients, Turing check, errors."""

from __future__ import annotations

import ast
import importlib.util
import math

import numpy as np
import pytest
import torch
from _perception_reference import dense_rk3

from neffer import (
    DEFAULT_TURING,
    RDCNN,
    FastSettle,
    NotSettledError,
    OdeintSettle,
    TemplateError,
    afferent_map,
    sensor_like,
    turing_analysis,
)
from neffer.perception import (
    TuringParams,
    TuringRegion,
    region_scalars,
    region_theta,
    stability_bound,
)
from neffer.perception.settle import settle
from neffer.perception.turing import (
    REGION_FACTORS,
    _coordinates,
    turing_form,
    turing_templates,
)


def inputs(n: int, seed: int = 0, dtype=torch.float32) -> torch.Tensor:
    return afferent_map(sensor_like(n, torch.Generator().manual_seed(seed))).to(dtype)


@pytest.fixture(scope="module")
def net() -> RDCNN:
    return RDCNN()


@pytest.fixture(scope="module")
def settled_batch(net):
    x0 = inputs(256)
    with torch.no_grad():
        return x0, settle(net, x0)


# ------------------------------------------------------------------------------ patterns
def test_turing_patterns_form_from_sensor_like_inputs(settled_batch):
    x0, res = settled_batch
    assert res.converged.all()
    first = res.pattern
    # Turing patterns: first-layer cells saturate, in both signs, and the inputs map onto many
    # different patterns (the paper's "enormous number").
    assert (first.abs() == 1).float().mean() > 0.95
    assert (first == 1).any() and (first == -1).any()
    distinct = len(set(map(tuple, first.sign().reshape(len(first), -1).tolist())))
    assert distinct >= 100
    assert res.state.shape == res.output.shape == x0.shape
    assert torch.equal(res.output, res.state.clamp(-1, 1))


def test_settled_state_is_an_equilibrium(net, settled_batch):
    _, res = settled_batch
    residual = net(0.0, res.state).abs().amax()
    assert residual < 1e-4


def test_all_zero_input_stays_zero(net):
    res = settle(net, torch.zeros(3, 2, 5, 5))
    assert res.converged.all()
    assert torch.equal(res.state, torch.zeros(3, 2, 5, 5))


@pytest.mark.parametrize("op", ["flip_rows", "flip_cols", "rot90", "rot180", "transpose"])
def test_zero_flux_cnn_is_equivariant_to_grid_symmetries(net, settled_batch, op):
    x0, res = settled_batch
    g = {
        "flip_rows": lambda t: t.flip(-2),
        "flip_cols": lambda t: t.flip(-1),
        "rot90": lambda t: t.rot90(1, (-2, -1)),
        "rot180": lambda t: t.rot90(2, (-2, -1)),
        "transpose": lambda t: t.transpose(-2, -1),
    }[op]
    with torch.no_grad():
        moved = settle(net, g(x0[:64]))
    assert torch.equal(moved.pattern.sign(), g(res.pattern[:64]).sign())
    torch.testing.assert_close(moved.state, g(res.state[:64]), atol=1e-5, rtol=0)


def test_sample_settles_the_same_alone_and_in_a_batch(net, settled_batch):
    x0, res = settled_batch
    for i in (0, 7, 100):
        alone = settle(net, x0[i:i + 1])
        assert torch.equal(alone.pattern.sign(), res.pattern[i:i + 1].sign())
        torch.testing.assert_close(alone.state, res.state[i:i + 1], atol=1e-5, rtol=0)
        assert alone.time.item() == pytest.approx(res.time[i].item())


@pytest.mark.parametrize("batch", [1, 32])  # the compiled loop, and the batched torch loop
def test_same_input_same_result_bit_for_bit(net, batch):
    x0 = inputs(batch, seed=5)
    a, b = settle(net, x0), settle(net, x0)
    assert torch.equal(a.state, b.state) and torch.equal(a.time, b.time)


@pytest.mark.parametrize("method", ["dopri5", "rk4"])
def test_torchdiffeq_path_gives_the_fast_paths_patterns(net, method):
    x0 = inputs(24, seed=1, dtype=torch.float64)
    fast = settle(net, x0)
    ref = settle(net, x0, solver=OdeintSettle(method=method), t_max=40.0)
    assert ref.converged.all()
    assert torch.equal(fast.pattern.sign(), ref.pattern.sign())
    torch.testing.assert_close(fast.state, ref.state, atol=1e-6, rtol=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_and_torch_loops_give_the_same_patterns(net, dtype):
    x0 = inputs(40, seed=4, dtype=dtype)
    a = settle(net, x0, solver=FastSettle(kernel="torch"))
    b = settle(net, x0, solver=FastSettle(kernel="numba"))
    assert a.converged.all() and b.converged.all()
    assert torch.equal(a.pattern.sign(), b.pattern.sign())
    torch.testing.assert_close(a.state, b.state, atol=1e-5, rtol=0)
    torch.testing.assert_close(a.time, b.time)


def test_compiled_and_torch_loops_agree_on_hundreds_of_sensor_like_inputs(net):
    x0 = inputs(300, seed=8)
    with torch.no_grad():
        a = settle(net, x0, solver=FastSettle(kernel="torch"))
        b = settle(net, x0, solver=FastSettle(kernel="numba"))
    assert torch.equal(a.converged, b.converged) and b.converged.float().mean() >= 0.99
    assert torch.equal(a.pattern.sign(), b.pattern.sign())
    assert torch.equal(a.time, b.time)
    torch.testing.assert_close(a.state, b.state, atol=1e-5, rtol=0)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("templates", ["turing", "full 3x3"])
def test_compiled_settle_of_a_sample_does_not_depend_on_the_batch_beside_it(dtype, templates):
    # a robot's perception must not depend on the robots beside it: alone (the compiled
    # loop's steps along the cells) and in a batch of 40 (its blocks across the samples) a
    # sample settles to the same bits, time and flag
    gen = torch.Generator().manual_seed(13)
    net = RDCNN() if templates == "turing" else RDCNN(
        0.3 * torch.randn(2, 2, 3, 3, generator=gen) + 0.5, torch.tensor([0.1, -0.2]))
    x0 = inputs(40, seed=14, dtype=dtype)
    solver = FastSettle(kernel="numba")
    with torch.no_grad():
        batch = settle(net, x0, solver=solver, on_unsettled="ignore")
        alone = [settle(net, x0[i:i + 1], solver=solver, on_unsettled="ignore")
                 for i in range(0, 40, 5)]
    assert torch.equal(torch.cat([r.state for r in alone]), batch.state[::5])
    assert torch.equal(torch.cat([r.time for r in alone]), batch.time[::5])
    assert torch.equal(torch.cat([r.converged for r in alone]), batch.converged[::5])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("templates", ["turing", "full 3x3", "full 3x3, z = 0"])
def test_compiled_sparse_steps_match_a_plain_dense_loop(dtype, templates):
    from neffer.perception import _kernel
    from neffer.perception.settle import _compiled_operands, _operands

    gen = torch.Generator().manual_seed(9)
    a = 0.3 * torch.randn(2, 2, 3, 3, generator=gen) + 0.5
    net = (RDCNN() if templates == "turing" else RDCNN(a) if templates.endswith("z = 0")
           else RDCNN(a, torch.tensor([0.1, -0.2])))
    dt = 0.9 * stability_bound(net)
    ops = _operands(net, dtype)
    (rows, vals, starts, dia, margin, c, lin), _ = _compiled_operands(ops, dt)
    # float32 without a bias: the blocks' first term is the fma (stage_constants)
    assert lin[2] == (dtype == torch.float32 and templates != "full 3x3")
    assert (ops.mt != 0).sum(0).max() == (6 if templates == "turing" else 18)
    x0 = inputs(150, seed=10, dtype=dtype).reshape(150, -1).numpy()
    x0[:3, :4] = [[0.0, -0.0, 1e-40, -1e-40]] * 3  # signed zeros and subnormals
    want = dense_rk3(x0, ops.mt.numpy(), ops.zf.numpy(), dt, 37)
    blocks = x0.copy()  # SIMD over the samples: full blocks of 64 lanes (64 active, and 45
    # padded to 64), a block of 33 lanes padded to 40, and one of 8
    dp = dia.shape[1]
    shared, per = np.zeros((0, dp), x0.dtype), np.tile(c, (150, 1))
    per_sample = x0.copy()  # the same bias given per sample (a drive): the same bits
    for lo, hi in ((0, 64), (64, 109), (109, 142), (142, 150)):
        _kernel._rk3_block(blocks, np.arange(lo, hi), rows, vals, c, lin, 37, shared)
        _kernel._rk3_block(per_sample, np.arange(lo, hi), rows, vals, c, lin, 37, per)
    assert np.array_equal(per_sample, blocks)
    single = x0.copy()  # SIMD over the cells, one sample at a time
    bufs = (np.zeros(dp, x0.dtype), np.zeros(dp + 2 * margin, x0.dtype),
            np.zeros(dp, x0.dtype), np.zeros(dp, x0.dtype))
    for i in range(150):
        _kernel._rk3_one(single, i, starts, dia, c, lin, margin, 37, *bufs)
    tol = 1e-4 if dtype == torch.float32 else 1e-11
    for got in (blocks, single):
        np.testing.assert_allclose(got, want, rtol=0, atol=tol)
        assert np.array_equal(np.sign(np.clip(got, -1, 1)), np.sign(np.clip(want, -1, 1)))


@pytest.mark.parametrize(("dtype", "dt", "z", "fused"), [
    (np.float32, 0.0856, 0.0, True), (np.float32, 2.0**-6, 0.0, True),
    (np.float32, 0.003, 0.0, False),  # 1 - dt_f needs more than 29 bits
    (np.float32, 0.0856, -0.0, False), (np.float32, 0.0856, 1e-3, False),
    (np.float64, 0.0856, 0.0, False)])
def test_stage_constants_fuse_only_where_the_fma_is_exact(dtype, dt, z, fused):
    from neffer.perception._kernel import stage_constants

    c = np.full(50, dtype(dt) * dtype(z), dtype)
    one, mdt, got = stage_constants(np.dtype(dtype), dt, c)
    assert got == fused and one == 1.0 - float(dtype(dt)) and mdt == -dtype(dt)
    if fused:  # the fma's claim: the float64 term rounded to float32, for any v
        v = np.random.default_rng(0).standard_normal(10**5).astype(np.float32)
        v[:4] = [0.0, -0.0, 1e-40, -1e-40]
        f64 = (one * v.astype(np.float64) + 0.0).astype(np.float32)
        fma = (v.astype(np.float64) * float(mdt) + v.astype(np.float64)).astype(np.float32)
        assert np.array_equal(f64.view(np.int32), fma.view(np.int32))


@pytest.mark.parametrize("templates", ["turing", "full 3x3"])
@pytest.mark.parametrize("scale", [1e-4, 3e-2, 0.3])
def test_compiled_certificate_is_the_torch_certificate(templates, scale):
    # the compiled certificate solves on the linear cells only; it must accept and reject
    # the same states as the full solves of the torch certificate, with the same equilibria
    from neffer.perception import _kernel
    from neffer.perception.certificate import certify, region
    from neffer.perception.settle import _compiled_operands, _operands

    gen = torch.Generator().manual_seed(11)
    net = RDCNN() if templates == "turing" else RDCNN(
        0.3 * torch.randn(2, 2, 3, 3, generator=gen) + 0.5, torch.tensor([0.1, -0.2]))
    with torch.no_grad():
        settled = settle(net, inputs(200, seed=12, dtype=torch.float64), on_unsettled="ignore")
        x = settled.state.reshape(200, -1)
        x = x + scale * torch.randn(x.shape, generator=gen, dtype=torch.float64)
        codes = region(x)
        ok, x_e = certify(x, codes, net.operator(torch.float64), net.bias(torch.float64))
    _, (mt_rows, mt_vals, z, _, _) = _compiled_operands(_operands(net, torch.float64), 0.01)
    d = x.shape[1]
    scratch = (np.empty(d * d), np.empty(d * d), np.empty(d), np.empty(d), np.empty((2, d)),
               np.empty(d, np.int64), np.empty(d, np.int64), np.empty((2, d), np.int64))
    got_ok, got_xe = np.empty(200, bool), np.empty((200, d))
    for i in range(200):
        got_ok[i] = _kernel._certify_one(x[i].numpy(), codes[i].numpy(), mt_rows, mt_vals,
                                         z, got_xe[i], *scratch)
    assert np.array_equal(got_ok, ok.numpy())
    assert got_ok.mean() > 0.9 if scale == 1e-4 else got_ok.sum() < 200  # both outcomes
    np.testing.assert_allclose(got_xe[got_ok], x_e[ok].numpy(), rtol=0, atol=1e-9)


def test_unsettled_samples_are_flagged_and_warn_or_raise(net):
    x0 = inputs(8, seed=2)
    with pytest.warns(UserWarning, match="8 of 8 samples did not settle") as caught:
        res = settle(net, x0, t_max=0.5)
    # warn mode kept the last state: the message says so and does not advise warn mode
    message = str(caught[0].message)
    assert "last state was kept" in message and "raise t_max" in message
    assert "on_unsettled" not in message
    assert not res.converged.any()
    assert torch.all(res.time == 0.5)
    with pytest.raises(NotSettledError) as err:
        settle(net, x0, t_max=0.5, on_unsettled="raise")
    assert err.value.count == 8 and err.value.total == 8
    assert "on_unsettled='warn'" in str(err.value)  # raise mode: how to keep the last state
    unrolled = settle(net, x0, t_max=0.5, grad="unrolled", on_unsettled="ignore")
    assert not unrolled.converged.any() and torch.all(unrolled.time == 0.5)


# ------------------------------------------------------------------------------ gradients
def _loss(net: RDCNN, x0: torch.Tensor, grad: str) -> torch.Tensor:
    res = settle(net, x0, grad=grad)
    weights = torch.linspace(-1.0, 1.0, x0[0].numel(), dtype=x0.dtype).view_as(x0[0])
    return (res.state * weights).sum()


@pytest.fixture(scope="module")
def grads():
    x0 = inputs(2, seed=3, dtype=torch.float64)
    out = {}
    for mode in ("implicit", "unrolled", "adjoint"):
        net = RDCNN().double()
        x = x0.clone().requires_grad_(True)
        _loss(net, x, mode).backward()
        out[mode] = (net.A.grad, net.z.grad, x.grad)
    return x0, out


@pytest.mark.parametrize("mode", ["unrolled", "adjoint"])
def test_gradient_modes_agree(grads, mode):
    _, out = grads
    for got, want in zip(out[mode], out["implicit"], strict=True):
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-5)


def test_state_gradient_is_informative_while_outputs_are_saturated(grads):
    x0, out = grads
    g_a, g_z, g_x0 = out["implicit"]
    assert g_a.abs().max() > 0.1 and g_z.abs().min() > 0.1
    # A stable equilibrium does not move under small changes of the initial state.
    assert torch.equal(g_x0, torch.zeros_like(x0))


@pytest.mark.parametrize("which", [("A", (0, 0, 1, 1)), ("A", (1, 1, 0, 1)), ("A", (0, 1, 1, 1)),
                                   ("A", (1, 0, 2, 1)), ("z", (0,)), ("z", (1,))])
def test_implicit_gradient_matches_finite_differences(grads, which):
    x0, out = grads
    name, idx = which
    net = RDCNN().double()
    param = getattr(net, name)
    h = 1e-6
    with torch.no_grad():
        param[idx] += h
        up = _loss(net, x0, "implicit")
        param[idx] -= 2 * h
        down = _loss(net, x0, "implicit")
    fd = (up - down) / (2 * h)
    got = out["implicit"][0 if name == "A" else 1][idx]
    assert got.item() == pytest.approx(fd.item(), rel=1e-5, abs=1e-6)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("mode", ["implicit", "unrolled", "adjoint"])
def test_gradients_are_finite_on_a_batch_of_unstable_equilibria_only(dtype, mode):
    # all-zero inputs settle at once on the uniform state, an exact equilibrium the Turing
    # templates make unstable: no sample carries the equilibrium gradient, which is zero
    net = RDCNN().to(dtype)
    x0 = torch.zeros(3, 2, 5, 5, dtype=dtype, requires_grad=True)
    res = settle(net, x0, grad=mode)
    assert res.converged.all() and not res.stable.any()
    loss = (res.state * torch.linspace(-1.0, 1.0, 50, dtype=dtype).view(1, 2, 5, 5)).sum()
    loss.backward()
    for g in (net.A.grad, net.z.grad, x0.grad):
        assert g is not None and torch.isfinite(g).all()
    if mode != "unrolled":  # the unrolled steps differentiate the unstable flow they ran
        for g in (net.A.grad, net.z.grad, x0.grad):
            assert torch.equal(g, torch.zeros_like(g))


@pytest.mark.parametrize("mode", ["implicit", "adjoint"])
def test_unstable_samples_leave_the_others_gradient_as_it_is(grads, mode):
    x0, out = grads
    net = RDCNN().double()
    mixed = torch.cat([x0, torch.zeros_like(x0[:1])])
    res = settle(net, mixed, grad=mode)
    assert res.stable.tolist() == [True, True, False]
    weights = torch.linspace(-1.0, 1.0, x0[0].numel(), dtype=x0.dtype).view_as(x0[0])
    (res.state * weights).sum().backward()
    torch.testing.assert_close(net.A.grad, out["implicit"][0], atol=1e-4, rtol=1e-5)


def test_numba_kernel_refuses_to_unroll():
    net = RDCNN()
    with pytest.raises(ValueError, match="kernel='numba'"):
        settle(net, inputs(2), grad="unrolled", solver=FastSettle(kernel="numba"))


def test_no_graph_is_built_without_autograd(net):
    with torch.no_grad():
        res = settle(net, inputs(4), grad="unrolled")
    assert res.state.grad_fn is None


# ------------------------------------------------------------------------------ structure
class _Imports(ast.NodeVisitor):
    """The ``neffer.perception`` modules a module imports, at import time or inside a function
    (an import deferred into a method closes the same circle), outside ``if TYPE_CHECKING:``."""

    def __init__(self) -> None:
        self.found: set[str] = set()

    def visit_If(self, node: ast.If) -> None:
        if "TYPE_CHECKING" not in ast.unparse(node.test):
            self.generic_visit(node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if (node.module or "").startswith("neffer.perception."):
            self.found.add(node.module.rsplit(".", 1)[1])

    def visit_Import(self, node: ast.Import) -> None:
        self.found |= {a.name.rsplit(".", 1)[1] for a in node.names
                       if a.name.startswith("neffer.perception.")}


def _perception_imports(module: str) -> set[str]:
    visitor = _Imports()
    visitor.visit(ast.parse(open(importlib.util.find_spec(module).origin).read()))
    return visitor.found


_LAYERS = ["turing", "rdcnn", "bank", "settled", "certificate", "gradients", "_kernel", "settle",
           "features", "encoders", "layer"]


@pytest.mark.parametrize("module", _LAYERS)
def test_perception_imports_run_one_way(module):
    # the model and the result types below the certificate and the gradients, the solver on
    # top of them, what reads a settled pattern above: a module imports only layers below it
    below = set(_LAYERS[:_LAYERS.index(module)])
    found = _perception_imports(f"neffer.perception.{module}")
    assert found <= below
    assert found >= {"settle": {"rdcnn", "settled", "certificate", "gradients", "_kernel"},
                     "rdcnn": {"turing"}, "gradients": {"certificate"},
                     "features": {"settled"}}.get(module, set())


def test_the_model_knows_no_solver():
    # like a torchdiffeq vector field: the settle is a function of the net, settle(net, x0)
    assert not hasattr(RDCNN, "settle")
    assert "settle" not in _perception_imports("neffer.perception.rdcnn")


@pytest.mark.parametrize("templates", ["turing", "full 3x3"])
def test_operator_and_bias_are_the_vector_field_flattened(templates):
    from neffer.perception.certificate import field

    gen = torch.Generator().manual_seed(15)
    net = RDCNN() if templates == "turing" else RDCNN(
        0.3 * torch.randn(2, 2, 3, 3, generator=gen) + 0.5, torch.tensor([0.1, -0.2]))
    x = 2 * torch.randn(6, 2, 5, 5, generator=gen)
    with torch.no_grad():
        flat = field(x.reshape(6, -1), net.operator(), net.bias())
        torch.testing.assert_close(flat, net(0.0, x).reshape(6, -1))
        torch.testing.assert_close(net.output(x), x.clamp(-1, 1))


@pytest.mark.parametrize("kernel", ["torch", "numba"])
@pytest.mark.parametrize("change", ["copy_", "optimiser step"])
def test_templates_changed_in_place_are_settled_with_their_new_values(kernel, change):
    gen = torch.Generator().manual_seed(16)
    x0 = inputs(8, seed=16)
    net = RDCNN()
    solver = FastSettle(kernel=kernel)
    before = settle(net, x0, solver=solver)
    bound = stability_bound(net)
    if change == "copy_":
        with torch.no_grad():
            net.A.copy_(net.A + 0.05 * torch.randn(2, 2, 3, 3, generator=gen))
            net.z.copy_(torch.tensor([0.02, -0.01]))
    else:
        (settle(net, x0, solver=solver).state.sum() + net.z.sum()).backward()
        torch.optim.SGD(net.parameters(), lr=0.01).step()
    fresh = RDCNN(net.A.detach().clone(), net.z.detach().clone())
    with torch.no_grad():
        after, want = settle(net, x0, solver=solver), settle(fresh, x0, solver=solver)
    assert not torch.equal(after.state, before.state)
    assert torch.equal(after.state, want.state) and torch.equal(after.time, want.time)
    assert stability_bound(net) == stability_bound(fresh) != bound


# ------------------------------------------------------------------------------ Turing check
def test_turing_check_accepts_the_defaults():
    p = DEFAULT_TURING
    report = turing_analysis(p.mu, p.eps, p.s, p.d1, p.d2)
    assert report.ok, str(report)
    assert report.unstable_modes
    for m, n, k2, growth in report.unstable_modes:
        assert 0 <= m < 5 and 0 <= n < 5 and growth > 0
        assert k2 == pytest.approx(4 * math.sin(m * math.pi / 10) ** 2
                                   + 4 * math.sin(n * math.pi / 10) ** 2)


def test_turing_check_rejects_the_quoted_set_without_patterns():
    report = turing_analysis(-0.1, 1.1, 0.9, 0.1, 10.0)
    assert not report.ok
    assert not report.conditions["2. det = mu^2 - eps^2 + s^2 > 0"]
    assert "FAIL" in str(report)


def test_from_turing_builds_the_documented_templates():
    net = RDCNN.from_turing(-0.1, 1.1, 1.2, 0.1, 5.0)
    a = net.A.detach()
    assert a[0, 0, 1, 1].item() == pytest.approx(1 - 0.1 + 1.1 - 4 * 0.1)
    assert a[1, 1, 1, 1].item() == pytest.approx(1 - 0.1 - 1.1 - 4 * 5.0)
    assert a[0, 1, 1, 1].item() == pytest.approx(-1.2)
    assert a[1, 0, 1, 1].item() == pytest.approx(1.2)
    assert a[1, 1, 0, 1].item() == pytest.approx(5.0) and a[0, 0, 0, 0].item() == 0


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("x0, error, match", [
    (torch.zeros(2, 5, 5), ValueError, r"shape \(B, 2, 5, 5\)"),
    (torch.zeros(1, 3, 5, 5), ValueError, r"shape \(B, 2, 5, 5\)"),
    (torch.zeros(1, 2, 6, 6), ValueError, "size=5"),
    (torch.zeros(0, 2, 5, 5), ValueError, "B >= 1"),
    (torch.zeros(1, 2, 5, 5, dtype=torch.int64), TypeError, "float32 or float64"),
    (torch.zeros(1, 2, 5, 5, dtype=torch.float16), TypeError, "float32 or float64"),
    (torch.full((1, 2, 5, 5), math.nan), ValueError, "non-finite"),
    (torch.full((1, 2, 5, 5), math.inf), ValueError, "non-finite"),
    ([[0.0]], TypeError, "torch.Tensor"),
])
def test_bad_initial_state_is_rejected(net, x0, error, match):
    with pytest.raises(error, match=match):
        settle(net, x0)


def test_step_above_the_stability_bound_is_rejected(net):
    bound = stability_bound(net)
    with pytest.raises(ValueError, match="stability bound"):
        settle(net, inputs(1), solver=FastSettle(dt=1.01 * bound))
    settle(net, inputs(1), solver=FastSettle(dt=bound))  # the bound itself is allowed


@pytest.mark.parametrize("kwargs, match", [
    ({"grad": "magic"}, "grad must be"), ({"on_unsettled": "shout"}, "on_unsettled"),
    ({"t_max": -1.0}, "t_max"), ({"t_max": math.inf}, "t_max"), ({"grad_tol": 0.0}, "grad_tol"),
])
def test_bad_settle_options_are_rejected(net, kwargs, match):
    with pytest.raises(ValueError, match=match):
        settle(net, inputs(1), **kwargs)


@pytest.mark.parametrize("build, match", [
    (lambda: FastSettle(dt=0.0), r"FastSettle\.dt must be None or a finite number > 0"),
    (lambda: FastSettle(dt=math.nan), r"FastSettle\.dt must be"),
    (lambda: FastSettle(dt_safety=3), r"FastSettle\.dt_safety must be in \(0, 1\], got 3$"),
    (lambda: FastSettle(dt_safety=1.5), r"FastSettle\.dt_safety must be in \(0, 1\]"),
    (lambda: FastSettle(check_every=0), r"FastSettle\.check_every must be an int >= 1, got 0"),
    (lambda: FastSettle(check_every=2.0), r"FastSettle\.check_every must be an int"),
    (lambda: FastSettle(kernel="fortran"), r"FastSettle\.kernel must be one of \('auto'"),
    (lambda: OdeintSettle(method="leapfrog"), r"OdeintSettle\.method must be one of .*'dopri5'"),
    (lambda: OdeintSettle(rtol=0.0), r"OdeintSettle\.rtol must be a finite number > 0"),
    (lambda: OdeintSettle(atol=-1e-7), r"OdeintSettle\.atol must be a finite number >= 0"),
    (lambda: OdeintSettle(check_interval=math.inf), r"OdeintSettle\.check_interval must be"),
])
def test_solver_options_reject_bad_values_naming_the_field(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_solver_options_are_frozen_and_only_carry_their_own_fields():
    with pytest.raises(AttributeError):
        FastSettle().dt = 0.1  # type: ignore[misc]
    with pytest.raises(TypeError):
        OdeintSettle(kernel="numba")  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        FastSettle(rtol=1e-3)  # type: ignore[call-arg]


@pytest.mark.parametrize("solver, match", [
    ("dopri5", r"OdeintSettle\(method='dopri5'\)"), ("fast", r"FastSettle\(\)"),
    (object(), "solver must be"),
])
def test_solver_must_be_an_option_object(net, solver, match):
    with pytest.raises(TypeError, match=match):
        settle(net, inputs(1), solver=solver)


def test_default_solver_is_fast_settle_bit_for_bit(net):
    x0 = inputs(8, seed=6)
    a, b = settle(net, x0), settle(net, x0, solver=FastSettle())
    assert torch.equal(a.state, b.state) and torch.equal(a.time, b.time)


def test_odeint_rk4_solver_settles(net):
    x0 = inputs(6, seed=7, dtype=torch.float64)
    res = settle(net, x0, solver=OdeintSettle(method="rk4", check_interval=0.5), t_max=40.0)
    assert res.converged.all()
    assert torch.equal(res.pattern.sign(), settle(net, x0).pattern.sign())


def test_unrolled_gradient_is_refused_with_odeint():
    net = RDCNN()
    with pytest.raises(ValueError, match="grad='unrolled'.*FastSettle"):
        settle(net, inputs(2), solver=OdeintSettle(method="rk4"), grad="unrolled")


@pytest.mark.parametrize("build, match", [
    (lambda: RDCNN(torch.zeros(2, 2, 5, 5)), r"A must have shape \(2, 2, 3, 3\)"),
    (lambda: RDCNN(torch.zeros(2, 2, 3, 3), torch.zeros(3)), r"z must have shape \(2,\)"),
    (lambda: RDCNN(torch.full((2, 2, 3, 3), math.nan)), "finite"),
    (lambda: RDCNN(size=1), "size must be an int >= 2"),
    (lambda: RDCNN.from_turing(-0.1, 1.1, 1.2, -0.1, 3.0), "d1 must be >= 0"),
    (lambda: RDCNN.from_turing(-0.1, math.inf, 1.2, 0.1, 3.0), "eps must be a finite"),
])
def test_templates_that_cannot_be_built_are_rejected(build, match):
    with pytest.raises(TemplateError, match=match):
        build()


# ------------------------------------------------------------------------------ devices
def test_vector_field_works_with_torchdiffeq_as_is(net):
    from torchdiffeq import odeint

    x0 = inputs(3)
    traj = odeint(net, x0, torch.tensor([0.0, 1.0]), method="rk4", options={"step_size": 0.05})
    assert traj.shape == (2, 3, 2, 5, 5)


def test_torch_compile_traces_the_vector_field_without_graph_breaks(net):
    compiled = torch.compile(net, backend="eager", fullgraph=True)
    x = inputs(4)
    torch.testing.assert_close(compiled(0.0, x), net(0.0, x))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_settles_on_cuda_like_on_cpu():
    net = RDCNN()
    x0 = inputs(64)
    cpu = settle(net, x0)
    gpu = settle(net.cuda(), x0.cuda())
    assert gpu.state.is_cuda
    assert torch.equal(gpu.pattern.sign().cpu(), cpu.pattern.sign())


# ------------------------------------------------------------------------------ requirements
def test_defaults_give_the_required_vocabulary_on_2000_inputs(net):
    with torch.no_grad():
        res = settle(net, inputs(2000, seed=0))
    distinct = len(set(map(tuple, res.pattern.sign().reshape(2000, -1).tolist())))
    assert res.converged.float().mean() >= 0.99
    assert distinct >= 100


@pytest.mark.slow
def test_fast_settle_agrees_with_a_tight_dopri5_on_1000_inputs():
    from torchdiffeq import odeint

    net = RDCNN()
    x0 = inputs(1000, seed=11)
    with torch.no_grad():
        ref = odeint(net.double(), x0.double(), torch.tensor([0.0, 50.0], dtype=torch.float64),
                     method="dopri5", rtol=1e-9, atol=1e-11)[-1][:, 0].clamp(-1, 1).sign()
        fast = settle(RDCNN(), x0).pattern.sign()
    assert (fast == ref).all(-1).all(-1).float().mean() >= 0.99


# ------------------------------------------------------------------------------ Turing region
_HAND = DEFAULT_TURING.tensor()


def _thetas(n: int, scale: float, seed: int = 0) -> torch.Tensor:
    return scale * torch.randn(n, 5, generator=torch.Generator().manual_seed(seed),
                               dtype=torch.float64)


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_every_point_of_the_region_meets_the_turing_conditions_inside_its_box(scale):
    theta = _thetas(300, scale)
    p = region_scalars(theta, _HAND)
    lo, hi = (torch.tensor(REGION_FACTORS, dtype=torch.float64).T)
    for row in p.tolist():
        conditions = list(turing_analysis(*row).conditions.values())
        assert all(conditions[:4]), row
    q, q0 = _coordinates(p), _coordinates(_HAND)
    assert ((q >= q0 * lo) & (q <= q0 * hi)).all()
    assert torch.allclose(region_scalars(region_theta(p, _HAND), _HAND), p, rtol=1e-9)


def test_the_hand_set_templates_are_the_regions_point_they_start_from():
    region = TuringRegion()  # about the hand-set templates
    theta = region.right_inverse(RDCNN().A.detach().double())
    assert torch.allclose(region(theta), RDCNN().A.detach().double(), atol=1e-6)
    assert torch.equal(turing_form(_HAND), turing_templates(*_HAND.tolist(),
                                                            dtype=torch.float64)[0])


def test_every_template_of_the_region_settles_sensor_like_inputs():
    x0 = inputs(64, dtype=torch.float64)
    for theta in _thetas(6, 10.0, seed=1):  # far out: near the box's faces and corners
        net = RDCNN.from_turing(*region_scalars(theta, _HAND).tolist()).double()
        assert bool(settle(net, x0, on_unsettled="raise").converged.all())


def test_the_regions_map_has_the_gradient_of_its_finite_differences():
    theta = _thetas(1, 1.0)[0].requires_grad_()
    assert torch.autograd.gradcheck(lambda t: turing_form(region_scalars(t, _HAND)), (theta,))


@pytest.mark.parametrize("make, match", [
    (lambda: region_theta(torch.tensor([0.1, 1.1, 1.2, 0.1, 3.0], dtype=torch.float64),
                          _HAND), "-mu must lie strictly between"),
    (lambda: region_theta(_HAND * torch.tensor([1, 1, 1, 3.0, 3.0], dtype=torch.float64),
                          _HAND), "d1 must lie strictly between"),
    (lambda: TuringRegion(TuringParams(mu=0.1)), r"-mu = -0.1 must be > 0"),
    (lambda: TuringRegion(factors=[(0.5, 2.0)] * 4), "TuringRegion.factors must be 5 pairs"),
    (lambda: TuringRegion(factors=[(1.5, 2.0)] * 5), "0 < lower < 1 < upper"),
    (lambda: TuringRegion().right_inverse(torch.ones(2, 2, 3, 3)), "needs templates of the "
                                                                   "Turing form"),
])
def test_points_and_boxes_outside_the_region_are_refused_naming_what_fails(make, match):
    with pytest.raises(TemplateError, match=match):
        make()
