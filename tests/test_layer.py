"""TuringLayer (neffer.perception.layer): the RD-CNN as a layer of a PyTorch network, its two
input modes, its gradients (gradcheck), its checks and warnings, and a small stack that
trains."""

from __future__ import annotations

import warnings

import pytest
import torch
from torch import nn
from torch.autograd import gradcheck
from torch.func import functional_call

from neffer import DEFAULT_TURING, RDCNN, FastSettle, OdeintSettle, TuringLayer, turing_analysis
from neffer.perception.settle import settle
from neffer.perception.turing import read_turing

CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


def _inputs(b: int = 4, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    """(b, 5, 5) inputs away from the uniform state, as sensor readings are."""
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, 5, 5, generator=g, dtype=torch.float64) * 1.6 - 0.8).to(dtype)


def _stack(mode: str, dtype=torch.float32, templates: str = "free") -> nn.Sequential:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(9, 25), nn.Unflatten(1, (5, 5)),
                         TuringLayer(input=mode, templates=templates, on_unsettled="ignore"),
                         nn.Linear(50, 1)).to(dtype)


# ------------------------------------------------------------------ shapes and use


@pytest.mark.parametrize("feature,width", [("tanh", 50), ("state", 50), ("output", 25)])
@pytest.mark.parametrize("shape", [(3, 5, 5), (3, 2, 5, 5)])
def test_forward_gives_the_settled_feature_batched(feature, width, shape):
    layer = TuringLayer(feature=feature)
    u = torch.rand(shape) - 0.5
    out = layer(u)
    assert out.shape == (3, width) and layer.out_features == width
    x0 = u if len(shape) == 4 else torch.stack([u, torch.zeros_like(u)], 1)
    settled = settle(RDCNN(), x0)
    expect = {"tanh": torch.tanh(settled.state), "state": settled.state,
              "output": settled.output[:, :1]}[feature].reshape(3, -1)
    assert torch.equal(out, expect)  # the layer is the settle, nothing added


def test_control_mode_with_a_zero_control_template_is_the_initial_mode():
    u = _inputs(dtype=torch.float32)
    control = TuringLayer(input="control")
    with torch.no_grad():
        control.B.zero_()
    assert torch.allclose(control(u), TuringLayer()(u), atol=1e-6)
    assert not torch.equal(TuringLayer(input="control")(u), TuringLayer()(u))  # B moves it


@pytest.mark.parametrize("mode", ["initial", "control"])
def test_gradients_reach_the_layer_before_only_in_control_mode(mode):
    net = _stack(mode)
    x = torch.randn(16, 9, generator=torch.Generator().manual_seed(1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        net(x).pow(2).mean().backward()
        net(x).pow(2).mean().backward()  # the notice comes once
    before, cnn = net[0].weight.grad, net[2].cnn
    assert torch.isfinite(before).all() and cnn.A.grad.abs().sum() > 0
    notices = [w for w in caught if "gradient of the input is exactly zero" in str(w.message)]
    if mode == "control":
        assert before.abs().sum() > 0 and net[2].B.grad.abs().sum() > 0 and not notices
    else:
        assert torch.equal(before, torch.zeros_like(before)) and len(notices) == 1


@pytest.mark.parametrize("templates", ["free", "region"])
def test_a_linear_turing_linear_stack_trains_on_a_small_task(templates):
    """Regress the sign-weighted sum of 9 readings: the loss falls by more than half; with
    the region's templates every sample of every step settles and the templates stay Turing
    templates."""
    torch.manual_seed(0)
    x = torch.rand(64, 9)
    y = (x * torch.linspace(-1, 1, 9)).sum(1, keepdim=True)
    net = _stack("control", templates=templates)
    layer = net[2]
    opt = torch.optim.Adam(net.parameters(), lr=0.02)
    losses, unsettled = [], []
    for _ in range(40):
        opt.zero_grad()
        loss = nn.functional.mse_loss(net(x), y)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        unsettled.append(layer.unsettled)
    assert losses[-1] < 0.5 * losses[0]
    if templates == "region":
        assert unsettled == [0] * 40
        p = read_turing(layer.cnn.A, layer.cnn.z)
        assert turing_analysis(p.mu, p.eps, p.s, p.d1, p.d2).ok
        assert p != DEFAULT_TURING  # it trained them


def test_the_region_layer_trains_five_numbers_and_holds_the_bias():
    layer = TuringLayer(input="control", templates="region").double()
    names = [n for n, p in layer.named_parameters() if p.requires_grad]
    assert names == ["B", "cnn.parametrizations.A.original"]
    assert layer.cnn.parametrizations.A.original.shape == (5,)
    assert torch.allclose(layer.cnn.A, RDCNN().A.double(), atol=1e-6)  # starts hand-set
    layer(_inputs(3)).sum().backward()
    assert layer.cnn.z.grad is None and layer.cnn.parametrizations.A.original.grad.abs().sum() > 0


# ------------------------------------------------------------------ gradcheck


def _params(layer: TuringLayer) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().requires_grad_() for k, v in layer.named_parameters()}


# a fixed readout of the 50 features: gradcheck's backward passes, one per output, stay few
_W = torch.randn(50, 1, generator=torch.Generator().manual_seed(7), dtype=torch.float64)


@pytest.mark.parametrize("grad", ["implicit", "adjoint"])
@pytest.mark.parametrize("mode", ["initial", "control"])
def test_gradcheck_on_the_templates(mode, grad):
    layer = TuringLayer(input=mode, feature="state", grad=grad).double()
    params, u = _params(layer), _inputs(2)
    names = list(params)
    assert ("B" in names) == (mode == "control")

    def f(*values):
        return functional_call(layer, dict(zip(names, values, strict=True)), (u,)) @ _W

    assert gradcheck(f, tuple(params.values()), eps=1e-6, atol=1e-5, rtol=1e-3)


def test_gradcheck_through_the_regions_map():
    layer = TuringLayer(input="control", feature="state", templates="region").double()
    theta = layer.cnn.parametrizations.A.original.detach().clone() + 0.3
    u = _inputs(2)

    def f(t):
        return functional_call(layer, {"cnn.parametrizations.A.original": t}, (u,)) @ _W

    assert gradcheck(f, (theta.requires_grad_(),), eps=1e-6, atol=1e-5, rtol=1e-3)


@pytest.mark.parametrize("grad", ["implicit", "adjoint"])
def test_gradcheck_on_the_input_in_control_mode(grad):
    layer = TuringLayer(input="control", feature="state", grad=grad).double()
    u = _inputs(2, seed=2).requires_grad_()
    assert gradcheck(lambda x: layer(x) @ _W, (u,), eps=1e-6, atol=1e-5, rtol=1e-3)


def test_unrolled_gradient_of_the_input_agrees_with_the_implicit_one():
    u = _inputs(2, seed=3)
    grads = {}
    for grad in ("implicit", "unrolled"):
        layer = TuringLayer(input="control", feature="state", grad=grad).double()
        x = u.clone().requires_grad_()
        layer(x).sum().backward()
        grads[grad] = x.grad
    assert torch.allclose(grads["unrolled"], grads["implicit"], atol=1e-5)


# ------------------------------------------------------------------ batches without gradient


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("grad", ["implicit", "adjoint", "unrolled"])
@pytest.mark.parametrize("mode", ["initial", "control"])
def test_a_batch_with_no_stable_sample_gives_zero_gradients(mode, grad, dtype):
    """All-zero inputs: the uniform state, an exact equilibrium the Turing templates make
    unstable; no sample carries the equilibrium gradient, and none fails."""
    layer = TuringLayer(input=mode, feature="state", grad=grad).to(dtype)
    u = torch.zeros(2, 5, 5, dtype=dtype, requires_grad=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        layer(u).sum().backward()
    for g in (layer.cnn.A.grad, layer.cnn.z.grad, u.grad):
        assert g is not None and torch.isfinite(g).all()
    if grad != "unrolled":  # unrolled differentiates the steps, which stay at 0
        assert layer.cnn.A.grad.abs().sum() == 0


def test_a_saturated_output_feature_warns_once_and_points_to_state_or_tanh():
    layer = TuringLayer(feature="output")
    u = torch.ones(2, 5, 5) * 0.9
    with pytest.warns(UserWarning, match="feature='state' or 'tanh'"):
        layer(u).sum().backward()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        layer(u)  # once


# ------------------------------------------------------------------ checks


@pytest.mark.parametrize("kwargs,error,match", [
    ({"input": "bias"}, ValueError, r"TuringLayer.input must be one of \('initial', "
                                    r"'control'\), got 'bias'"),
    ({"feature": "y"}, ValueError, r"TuringLayer.feature must be one of"),
    ({"grad": "exact"}, ValueError, r"grad must be one of"),
    ({"input": "control", "control_gain": float("nan")}, ValueError, r"control_gain"),
    ({"cnn": nn.Linear(2, 2)}, TypeError, r"cnn must be an RDCNN"),
    ({"templates": "turing"}, ValueError, r"TuringLayer.templates must be one of \('free', "
                                          r"'region'\)"),
    ({"templates": "region", "cnn": RDCNN(torch.zeros(2, 2, 3, 3))}, ValueError,
     r"TuringLayer\(templates='region'\): .*outside the region"),
    ({"templates": "region", "cnn": RDCNN(torch.ones(2, 2, 3, 3))}, ValueError,
     r"TuringLayer\(templates='region'\) needs templates of the Turing form"),
])
def test_bad_options_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        TuringLayer(**kwargs)


@pytest.mark.parametrize("u,error,match", [
    (torch.zeros(2, 4, 4), ValueError, r"shape \(B, 5, 5\) or \(B, 2, 5, 5\).* got \(2, 4, 4\)"),
    (torch.zeros(2, 5, 5, dtype=torch.float64), TypeError,
     r"input u is torch.float64 but the layer's templates are torch.float32"),
    (torch.zeros(2, 5, 5, dtype=torch.int64), TypeError,
     r"input u must be float32 or float64 .* got torch.int64: cast it with "
     r"u.to\(torch.float32\)"),
    (torch.full((2, 5, 5), float("nan")), ValueError,
     r"input u has 50 non-finite values \(NaN or inf\) of 50"),
    ([[0.0]], TypeError, r"must be a torch.Tensor"),
])
def test_bad_inputs_are_refused_with_the_expected_shape_or_dtype(u, error, match):
    with pytest.raises(error, match=match):
        TuringLayer(input="control")(u)


@pytest.mark.parametrize("input", ["initial", "control"])
def test_an_empty_batch_gives_an_empty_output(input):
    layer = TuringLayer(input=input, feature="state")
    out = layer(torch.zeros(0, 5, 5))
    assert out.shape == (0, layer.out_features) and out.dtype == torch.float32


@pytest.mark.parametrize("cast", [lambda m: m.half(), lambda m: m.to(torch.bfloat16),
                                  lambda m: m.to(dtype=torch.float16)])
def test_an_unsupported_dtype_is_refused_at_the_cast_and_nothing_moves(cast):
    layer = TuringLayer(input="control")
    with pytest.raises(TypeError, match=r"runs in float32 or float64, not torch\.(b?float16)"):
        cast(layer)
    assert all(p.dtype == torch.float32 for p in layer.parameters())
    assert layer.double().cnn.A.dtype == torch.float64  # the supported casts still work


def test_torch_compile_runs_the_layer_without_warnings_and_gives_its_output():
    layer = TuringLayer(input="control", feature="tanh")
    u = torch.rand(6, 5, 5, generator=torch.Generator().manual_seed(0))
    compiled = torch.compile(layer)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        out = compiled(u)
        out.sum().backward()
    assert [str(w.message) for w in seen] == []
    assert torch.allclose(out, layer(u), atol=1e-6)
    assert layer.cnn.A.grad is not None and torch.isfinite(layer.cnn.A.grad).all()


def test_a_bad_drive_is_refused_by_the_settle():
    x0 = torch.zeros(2, 2, 5, 5)
    with pytest.raises(ValueError, match=r"drive must be None or a tensor of x0's shape"):
        settle(RDCNN(), x0, drive=torch.zeros(2, 5, 5))
    with pytest.raises(TypeError, match=r"drive must have x0's dtype"):
        settle(RDCNN(), x0, drive=torch.zeros(2, 2, 5, 5, dtype=torch.float64))


@pytest.mark.parametrize("solver", [FastSettle(kernel="torch"), FastSettle(kernel="numba"),
                                    OdeintSettle(method="dopri5")])
def test_the_driven_settle_reaches_a_certified_equilibrium_of_the_driven_field(solver):
    net = RDCNN().double()
    x0 = torch.stack([_inputs(4, seed=5), torch.zeros(4, 5, 5, dtype=torch.float64)], 1)
    drive = 0.5 * torch.randn(4, 2, 5, 5, generator=torch.Generator().manual_seed(0),
                              dtype=torch.float64)
    s = settle(net, x0, drive=drive, solver=solver)
    assert s.converged.all()
    with torch.no_grad():
        assert (net(0.0, s.state) + drive).abs().max() < 1e-9  # f(x*) = 0, drive included
        assert (net(0.0, s.state)).abs().max() > 1e-3  # not an equilibrium without it


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("b", [5, 40])  # one sample at a time, and in blocks of lanes
def test_the_compiled_and_the_torch_loop_agree_with_a_drive(dtype, b):
    g = torch.Generator().manual_seed(b)
    u = (torch.rand(b, 2, 5, 5, generator=g, dtype=torch.float64) * 1.6 - 0.8).to(dtype)
    drive = (0.5 * torch.randn(b, 2, 5, 5, generator=g, dtype=torch.float64)).to(dtype)
    drive[0] = 0.0  # one sample without: its zero bias
    net = RDCNN().to(dtype)
    with torch.no_grad():
        a = settle(net, u, drive=drive, solver=FastSettle(kernel="numba"))
        t = settle(net, u, drive=drive, solver=FastSettle(kernel="torch"))
        plain = settle(net, u[:1], solver=FastSettle(kernel="numba"))
    assert torch.equal(a.converged, t.converged) and torch.equal(a.time, t.time)
    assert torch.equal(torch.sign(a.output), torch.sign(t.output))
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    assert torch.allclose(a.state, t.state, atol=tol)
    assert torch.allclose(a.state[:1], plain.state, atol=tol)  # a zero drive: the plain settle


# ------------------------------------------------------------------ devices


@CUDA
@pytest.mark.parametrize("mode", ["initial", "control"])
def test_cuda_forward_and_backward_match_cpu(mode):
    u = _inputs(8, dtype=torch.float32)
    cpu, gpu = TuringLayer(input=mode), TuringLayer(input=mode).cuda()
    out_c, out_g = cpu(u), gpu(u.cuda())
    assert torch.allclose(out_g.cpu(), out_c, atol=1e-4)
    out_g.sum().backward()
    out_c.sum().backward()
    assert torch.allclose(gpu.cnn.A.grad.cpu(), cpu.cnn.A.grad, atol=1e-3)
