"""The perception block (paper §2.2): a two-layer reaction-diffusion CNN that settles to a
Turing pattern.

The RD-CNN is the Chua-Yang CNN in its general space-invariant form::

    dx/dt = -x + A * y + z,        y = clamp(x, -1, 1) = 0.5 (|x + 1| - |x - 1|)

on a two-layer N x N grid, with one 3x3 feedback template per layer pair (A11, A12, A21, A22)
and one bias per layer, zero-flux (Neumann) boundaries: the edge cell is copied into the ghost
cell. The hand-set Turing templates (Goras & Chua) are the instance

    dx1/dt = -x1 + (1 + mu + eps) y1 - s y2 + D1 lap(y1)
    dx2/dt = -x2 + s y1 + (1 + mu - eps) y2 + D2 lap(y2)

One module per concept, the imports running one way (a module imports only those above it):

- ``turing``: the Turing templates, the check of the Turing conditions and the map of the
  Turing region (``TuringRegion``: unconstrained numbers onto templates that meet them);
- ``rdcnn``: ``RDCNN``, the vector field and its operator (templates, bias,
  ``forward(t, x)`` for ``torchdiffeq.odeint``, the output nonlinearity, the flattened
  field's matrix); like a torchdiffeq vector field, it knows no solver;
- ``bank``: ``TemplateBank``, RD-CNNs indexed by robot (a batch whose robots perceive with
  templates of their own);
- ``settled``: what a settle returns, ``Settled``, and ``NotSettledError``;
- ``certificate``: the settle certificate, on the operator;
- ``gradients``: the gradient modes of the settled state (implicit, adjoint), on the operator;
- ``settle``: the solver, ``settle(net, x0, ...)``, its option objects ``FastSettle`` (the
  project's SSP-RK3 settle, the default) and ``OdeintSettle`` (a torchdiffeq solver) and their
  drivers (``SOLVERS``);
- ``_kernel``: the compiled CPU settle loop the fast settle runs on CPU;
- ``features``: what the motor map reads of a settled pattern;
- ``encoders``: what the motor map reads, made a choice (``Encoder``, ``ENCODERS``): the
  settled pattern's feature (the paper's), or a code without the dynamics (the initial state,
  the CS vector, a random projection of it) or without the diffusion; and the stability of
  a code under sensor noise (``winner_change_fraction``);
- ``layer``: ``TuringLayer``, the RD-CNN as a layer of a PyTorch network (``forward(u)``: the
  settled pattern's feature), with the paper's input (the initial state) or a control input.

Usage: ``settle(RDCNN(), x0, solver=OdeintSettle(method="rk4"), grad="implicit")`` with
``from neffer.perception.settle import settle`` (or ``neffer.settle``; the package does not
re-export the function, whose name is its module's).
"""

from neffer.perception.bank import TemplateBank
from neffer.perception.encoders import ENCODERS, Encoder, winner_change_fraction
from neffer.perception.layer import INPUT_MODES, TEMPLATE_MODES, TuringLayer
from neffer.perception.rdcnn import RDCNN
from neffer.perception.settle import (
    FastSettle,
    OdeintSettle,
    check_settle_options,
    stability_bound,
)
from neffer.perception.settled import NotSettledError, Settled
from neffer.perception.turing import (
    DEFAULT_TURING,
    TemplateError,
    TuringParams,
    TuringRegion,
    TuringReport,
    region_scalars,
    region_theta,
    turing_analysis,
    turing_templates,
)

__all__ = [
    "RDCNN", "TemplateBank", "Settled", "NotSettledError", "TemplateError", "TuringParams",
    "TuringReport",
    "DEFAULT_TURING", "turing_analysis", "turing_templates", "FastSettle", "OdeintSettle",
    "stability_bound", "check_settle_options", "TuringLayer", "INPUT_MODES", "TEMPLATE_MODES",
    "TuringRegion", "region_scalars", "region_theta", "Encoder",
    "ENCODERS", "winner_change_fraction",
]
