"""``TuringLayer``: the RD-CNN of §2.2 as a layer of a PyTorch network.

``forward(u)`` settles the two-layer RD-CNN and returns a feature of the settled pattern
(``neffer.perception.features``), so the layer stacks in ``nn.Sequential`` like any other. Two
input modes, chosen at construction:

- ``input="initial"``, the paper's: ``u`` sets the initial state (the afferent map of Fig. 2b
  writes the sensor readings into the first layer). The settled state is a stable equilibrium
  of the field, which does not move when the initial state moves a little: the gradient
  reaches the templates, and ``u`` gets exactly zero (the layer warns once when a backward
  pass asks for it).
- ``input="control"``: the Chua-Yang control input. ``u`` sets the initial state as above and
  drives the field through a learnable control template ``B`` (one 3x3 template per layer
  pair, zero-flux boundaries like ``A``)::

      dx/dt = -x + A * y + B * u + z

  The equilibrium now moves with ``u``: the implicit function theorem gives
  ``dx*/du = -J^-1 dB*u/du`` as it gives ``dx*/dA``, so the layers before this one learn.

With a control input the settle certificate is that of the driven field (the drive is a
constant bias per cell, ``neffer.perception.settle``'s ``drive``). The Turing conditions
(``neffer.perception.turing``) are conditions on ``A`` about the uniform equilibrium; the drive
changes neither the Jacobian of a region nor so the growing modes, but it moves the
equilibrium and, where ``B * u`` is not uniform, selects and shapes the pattern, as a forcing
does: the layer's patterns are forced Turing patterns.

Two template modes: ``templates="free"`` trains every entry of ``A`` and ``z``, and nothing
keeps them where inputs settle; ``templates="region"`` trains ``A`` through the map of the
Turing region (``neffer.perception.turing.TuringRegion``, registered with
``torch.nn.utils.parametrize``): five unconstrained numbers, every value of which is a Turing
template (conditions 1-4) in a box about the starting templates where every input settles
(``REGION_FACTORS``), ``z`` held at 0.
"""

from __future__ import annotations

import contextlib
import warnings

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize

from neffer._checks import check_one_of
from neffer.perception.features import FEATURES, feature_dim, pattern_feature
from neffer.perception.rdcnn import RDCNN
from neffer.perception.settle import FastSettle, OdeintSettle, check_settle_options, settle
from neffer.perception.turing import TemplateError, TuringRegion, read_turing

__all__ = ["INPUT_MODES", "TEMPLATE_MODES", "TuringLayer"]

INPUT_MODES: tuple[str, ...] = ("initial", "control")
"""``TuringLayer``'s ``input``: the input sets the initial state (the paper's), or it also
drives the field through a control template ``B``."""

TEMPLATE_MODES: tuple[str, ...] = ("free", "region")
"""``TuringLayer``'s ``templates``: every entry of ``A`` and ``z`` trained, or ``A`` through
the map of the Turing region (``z`` = 0)."""


class _ZeroGradNotice(torch.autograd.Function):
    """Identity whose backward warns (once per layer) that the gradient of the initial state
    is zero: the settled equilibrium does not depend on it."""

    @staticmethod
    def forward(ctx, u: torch.Tensor, layer: TuringLayer) -> torch.Tensor:
        ctx.layer = layer
        return u.view_as(u)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        layer = ctx.layer
        if not layer._warned_initial:
            layer._warned_initial = True
            warnings.warn("TuringLayer(input='initial'): the gradient of the input is exactly "
                          "zero (the input sets the initial state, and the settled equilibrium "
                          "does not move when it moves a little); use input='control' for "
                          "gradients that reach the layers before this one", stacklevel=2)
        return grad, None


DTYPES = (torch.float32, torch.float64)
"""The dtypes a :class:`TuringLayer` runs in (its templates', its input's)."""


def _settle(layer: TuringLayer, x0: torch.Tensor, **options: object) -> object:
    settled = settle(layer.cnn, x0, **options)
    layer.unsettled = int((~settled.converged).sum())
    return settled


_EAGER_SETTLE: list = []
"""``_settle`` outside what ``torch.compile`` traces, made once. A list, not
``functools.cache``: Dynamo warns where a traced forward calls a cache-wrapped function."""


def _eager_settle() -> object:
    """The settle as ``torch.compile`` must run it, made on the first call
    (``torch.compiler.disable`` imports Dynamo, about a second: not at import, only where a
    layer is built): its compiled kernel (numba) and its adaptive, data-dependent stopping
    are no graph Dynamo can capture, so a compiled layer runs them as they are (one graph
    break) and compiles the rest."""
    if not _EAGER_SETTLE:
        _EAGER_SETTLE.append(torch.compiler.disable(_settle))
    return _EAGER_SETTLE[0]


class TuringLayer(nn.Module):
    """The two-layer RD-CNN of §2.2 as a layer: ``forward(u)`` settles it and returns the
    settled pattern's ``feature``.

    Args:
        size: grid side N (the paper's 5).
        input: one of :data:`INPUT_MODES` (see the module docstring).
        feature: what the layer returns of the settled pattern, a key of
            ``neffer.perception.features.FEATURES``: ``"tanh"`` (default: tanh of both layers'
            settled state, (B, 2 N^2), never flat), ``"state"`` (the state, (B, 2 N^2)) or
            ``"output"`` (the first layer's clamped output, (B, N^2): the paper's pattern,
            whose saturated cells have zero derivative).
        cnn: the RD-CNN whose templates ``A`` and ``z`` the layer uses (None: the hand-set
            Turing templates, ``RDCNN(size=size)``); they are the layer's parameters.
        templates: one of :data:`TEMPLATE_MODES`: ``"free"`` (default: ``A`` and ``z`` as
            they are) or ``"region"`` (``A`` through ``TuringRegion``, so every step keeps a
            Turing template; ``cnn``'s templates must be of the Turing form inside the
            region, as the hand-set ones are; ``z`` stays 0).
        control_gain: ``input="control"``: the initial control template, this gain on each
            layer's own centre cell (``B * u = control_gain * u``), a finite number.
        solver, t_max, grad, grad_tol, on_unsettled: the settle's options
            (``neffer.perception.settle.settle``); ``grad`` is ``"implicit"`` (default),
            ``"adjoint"`` or ``"unrolled"``.

    Shapes: ``u`` (B, N, N) (the first layer; the second starts at 0) or (B, 2, N, N), in
    the layer's dtype (float32 or float64) and on its device; output (B, F),
    ``F = feature_dim(feature, N)``. Samples that settle to an unstable equilibrium (the
    all-zero input of the initial mode) or not at all (``on_unsettled`` says) carry no
    gradient.
    """

    def __init__(self, size: int = 5, *, input: str = "initial", feature: str = "tanh",
                 cnn: RDCNN | None = None, templates: str = "free",
                 control_gain: float = 1.0,
                 solver: FastSettle | OdeintSettle | None = None, t_max: float = 60.0,
                 grad: str = "implicit", grad_tol: float | None = None,
                 on_unsettled: str = "warn") -> None:
        super().__init__()
        check_one_of("TuringLayer", "input", input, INPUT_MODES)
        check_one_of("TuringLayer", "feature", feature, tuple(FEATURES))
        check_one_of("TuringLayer", "templates", templates, TEMPLATE_MODES)
        self.solver = check_settle_options(solver, t_max, grad, grad_tol, on_unsettled)
        self.cnn = RDCNN(size=size) if cnn is None else cnn
        if not isinstance(self.cnn, RDCNN):
            raise TypeError(f"TuringLayer.cnn must be an RDCNN or None, got "
                            f"{type(cnn).__name__}")
        self.size = self.cnn.size
        self.templates = templates
        if templates == "region":
            try:
                region = TuringRegion(read_turing(self.cnn.A, self.cnn.z,
                                                  owner="TuringLayer(templates='region')"))
                parametrize.register_parametrization(self.cnn, "A", region)
            except TemplateError as exc:
                raise ValueError(f"TuringLayer(templates='region'): {exc}") from exc
            self.cnn.z.requires_grad_(False)  # the Turing form has no bias
        self.input, self.feature = input, feature
        self.t_max, self.grad, self.grad_tol = t_max, grad, grad_tol
        self.on_unsettled = on_unsettled
        if input == "control":
            gain = float(control_gain)
            if not torch.isfinite(torch.tensor(gain)):
                raise ValueError(f"TuringLayer.control_gain must be finite, got {control_gain}")
            b = torch.zeros_like(self.cnn.A.detach())
            b[0, 0, 1, 1] = b[1, 1, 1, 1] = gain
            self.B = nn.Parameter(b)
        else:
            self.register_parameter("B", None)
        self.unsettled = 0
        """Samples of the last forward that did not settle by ``t_max`` (``on_unsettled``
        says what else happens to them): what a training loop counts."""
        self._warned_initial = False
        self._warned_saturated = False
        _eager_settle()  # made here, once: a layer compiled later finds it made

    def _apply(self, fn, recurse: bool = True):  # noqa: ANN001, ANN202 (nn.Module's own)
        # .half(), .to(torch.bfloat16): refused before anything moves (the settle's kernel and
        # its certificate are float32 / float64 only), not at the next forward
        probe = fn(torch.zeros(1, dtype=self.cnn.A.dtype, device=self.cnn.A.device))
        if isinstance(probe, torch.Tensor) and probe.dtype not in DTYPES:
            raise TypeError(f"TuringLayer runs in float32 or float64, not {probe.dtype}")
        return super()._apply(fn, recurse)

    @property
    def out_features(self) -> int:
        """Width F of the output (B, F)."""
        return feature_dim(self.feature, self.size)

    def extra_repr(self) -> str:
        return (f"size={self.size}, input={self.input!r}, feature={self.feature!r}, "
                f"templates={self.templates!r}, grad={self.grad!r}, "
                f"out_features={self.out_features}")

    def _initial_state(self, u: torch.Tensor) -> torch.Tensor:
        """(B, 2, N, N) of ``u``, checked: shape, dtype and device against the layer's."""
        n = self.size
        if not isinstance(u, torch.Tensor):
            raise TypeError(f"TuringLayer input must be a torch.Tensor of shape (B, {n}, {n}) "
                            f"or (B, 2, {n}, {n}), got {type(u).__name__}")
        a = self.cnn.A
        if u.dtype not in DTYPES:
            raise TypeError(f"TuringLayer input u must be float32 or float64 (the layer's "
                            f"dtype is {a.dtype}), got {u.dtype}: cast it with "
                            f"u.to({a.dtype})")
        if u.dtype != a.dtype:
            raise TypeError(f"TuringLayer input u is {u.dtype} but the layer's templates are "
                            f"{a.dtype}: cast the input or call layer.to({u.dtype}) (mixed "
                            f"dtypes are not promoted)")
        if u.device != a.device:
            raise TypeError(f"TuringLayer input is on {u.device} but the layer is on "
                            f"{a.device}: move one of them")
        if u.dim() == 3 and u.shape[1:] == (n, n):
            x0 = torch.stack([u, torch.zeros_like(u)], dim=1)
        elif u.dim() == 4 and u.shape[1:] == (2, n, n):
            x0 = u
        else:
            raise ValueError(f"TuringLayer input u must have shape (B, {n}, {n}) or "
                             f"(B, 2, {n}, {n}) (size={n}), got {tuple(u.shape)}")
        if not torch.compiler.is_compiling() and not bool(torch.isfinite(u).all()):
            bad = int((~torch.isfinite(u)).sum())
            raise ValueError(f"TuringLayer input u has {bad} non-finite values (NaN or inf) "
                             f"of {u.numel()}: the settle needs a finite initial state")
        return x0

    def drive(self, x0: torch.Tensor) -> torch.Tensor:
        """The control term ``B * u`` (B, 2, N, N) of the initial states ``x0`` (B, 2, N, N),
        zero-flux as ``A * y`` (``input="control"`` only)."""
        if self.B is None:
            raise RuntimeError("TuringLayer.drive: only input='control' has a control template")
        return F.conv2d(F.pad(x0, (1, 1, 1, 1), mode="replicate"), self.B)

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        """The settled pattern's feature (B, F) for the inputs ``u`` (class docstring)."""
        x0 = self._initial_state(u)
        if x0.shape[0] == 0:  # an empty batch: nothing to settle
            return x0.new_zeros((0, self.out_features))
        drive = None
        if self.input == "control":
            drive = self.drive(x0)
        elif x0.requires_grad and torch.is_grad_enabled():
            x0 = _ZeroGradNotice.apply(x0, self)
        # the region's A made once per forward, not at every read inside the settle
        once = parametrize.cached() if self.templates == "region" else contextlib.nullcontext()
        with once:
            settled = _eager_settle()(self, x0, solver=self.solver, t_max=self.t_max,
                                      grad=self.grad, grad_tol=self.grad_tol,
                                      on_unsettled=self.on_unsettled, drive=drive)
        if (self.feature == "output" and settled.stable is not None
                and not self._warned_saturated
                and bool((settled.state[:, 0].detach().abs() >= 1).all())):
            self._warned_saturated = True
            warnings.warn("TuringLayer(feature='output'): every first-layer cell of this batch "
                          "settled saturated (|x| >= 1), where the output clamp has zero "
                          "derivative, so a loss on it gives zero gradients; use "
                          "feature='state' or 'tanh'", stacklevel=2)
        return pattern_feature(settled, self.feature)
