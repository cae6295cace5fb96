"""Gradients through the settled state: the ``grad`` modes of the settle.

At a settled equilibrium ``f(x*, theta) = 0`` (theta = the templates ``A`` and biases ``z``)
with Jacobian ``J``, the implicit function theorem gives ``dx*/dtheta = -J^-1 df/dtheta``. The
modes differ in how ``J^-1`` is applied:

- ``"implicit"``: a direct batched (D x D) solve;
- ``"adjoint"``: the steady state of the adjoint ODE ``da/dtau = J^T a + g`` (torchdiffeq
  dopri5);
- ``"unrolled"``: no equilibrium solve at all: autograd through the fast settle's RK3 steps,
  which run on past the settle (``neffer.perception.settle``).

``GRAD_MODES`` maps each mode to its solve ``(J, f, tol) -> J^-1 f`` (None: the solver's steps
carry the gradient). Every function takes the operator of the flattened field, ``MT`` (D, D)
and the bias per cell ``z`` (D,) (``RDCNN.operator``, ``RDCNN.bias``), not the model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from neffer.perception.certificate import field, region, region_jacobian

__all__ = ["GRAD_MODES", "stable_equilibria", "equilibrium_grad"]


def _direct_solve(jac: torch.Tensor, f: torch.Tensor, tol: float) -> torch.Tensor:
    """(b, D) ``J^-1 f`` for (b, D, D) ``jac`` and (b, D) ``f`` by a direct solve."""
    return torch.linalg.solve(jac, f)


def _adjoint_solve(jac: torch.Tensor, f: torch.Tensor, tol: float) -> torch.Tensor:
    """(b, D) ``J^-1 f`` whose backward integrates the adjoint ODE (``_AdjointSolve``)."""
    return _AdjointSolve.apply(jac, f, tol)


GRAD_MODES: dict[str, Callable[[torch.Tensor, torch.Tensor, float], torch.Tensor] | None] = {
    "implicit": _direct_solve,
    "unrolled": None,  # backprop through the fast settle's steps: nothing to attach
    "adjoint": _adjoint_solve,
}


def stable_equilibria(mt: torch.Tensor, zf: torch.Tensor, state: torch.Tensor,
                      conv: torch.Tensor) -> torch.Tensor:
    """(B,) bool: the settled sample is a *stable* equilibrium (False where not settled).

    A sample certified by the M-matrix test has a Hurwitz region Jacobian (its Metzler
    majorant is Hurwitz), so it is stable. The one other way to be certified is an exact
    equilibrium, ``f(x) == 0`` (the all-zero input: the uniform state, which the Turing
    templates make unstable, that being the Turing instability); there the eigenvalues of the
    region Jacobian decide. ``state`` (B, D), ``mt``, ``zf`` ((D,) or (B, D)) detached."""
    stable = conv.clone()
    exact = conv & (field(state, mt, zf) == 0).all(1)
    idx = exact.nonzero().squeeze(1)
    if len(idx):
        jac = region_jacobian(mt, region(state[idx]))
        stable[idx] = torch.linalg.eigvals(jac).real.amax(1) < 0
    return stable


def equilibrium_grad(mt: torch.Tensor, zf: torch.Tensor, x0: torch.Tensor,
                     state: torch.Tensor, stable: torch.Tensor, mode: str,
                     tol: float) -> torch.Tensor:
    """Make the settled states differentiable by the implicit function theorem.

    Args:
        mt, zf: (D, D) operator and the bias per cell, (D,) or (B, D) (one per sample: a
            drive), differentiable in the parameters the gradient flows to.
        x0: (B, 2, N, N) initial states (connected with a zero derivative).
        state: (B, D) settled states, D = 2 N^2 (detached).
        stable: (B,) bool, the samples that get the equilibrium gradient: the certified
            *stable* ones (``stable_equilibria``); an unstable equilibrium has no meaningful
            derivative (and the adjoint ODE diverges there).
        mode: a key of ``GRAD_MODES`` with a solve (``"implicit"`` or ``"adjoint"``).
        tol: tolerance of the adjoint integration.

    Returns (B, D) states equal to ``state`` whose derivative is ``dx*/dtheta``.

    At an equilibrium ``f(x*, theta) = 0`` with Jacobian J, ``dx*/dtheta = -J^-1 df/dtheta``.
    The Newton step ``x* - J^-1 f(x*, theta)`` (J held constant) has the value x* and exactly
    that derivative; ``mode`` says whether ``J^-1`` is a direct solve or the steady state of
    the adjoint ODE."""
    b = state.shape[0]
    x_star = state.detach()
    idx = stable.nonzero().squeeze(1)
    xs = x_star[idx]
    jac = region_jacobian(mt.detach(), region(xs))
    step = GRAD_MODES[mode](jac, field(xs, mt, zf[idx] if zf.dim() == 2 else zf), tol)
    out = x_star.index_put((idx,), xs - step)
    # The equilibrium is locally independent of x0: connect x0 with an exactly-zero derivative
    # so that autograd returns zeros for dL/dx0 rather than failing on an unused input.
    if x0.requires_grad:
        out = out + 0.0 * x0.reshape(b, -1)
    return out


class _AdjointSolve(torch.autograd.Function):
    """``J^-1 f`` for (b, D, D) ``J`` and (b, D) ``f``, whose backward gets ``J^-T g`` from the
    adjoint ODE ``da/dtau = J^T a + g``, integrated with torchdiffeq's dopri5 to its steady
    state ``a = -J^-T g``."""

    @staticmethod
    def forward(ctx, jac: torch.Tensor, f: torch.Tensor, tol: float) -> torch.Tensor:
        ctx.save_for_backward(jac)
        ctx.tol = tol
        return torch.linalg.solve(jac, f)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        from torchdiffeq import odeint

        (jac,) = ctx.saved_tensors
        if g.shape[0] == 0:  # no stable sample: J^-T g of an empty batch
            return None, torch.zeros_like(g), None
        jt = jac.transpose(1, 2)
        # J is Hurwitz on a certified region, so a(tau) -> -J^-T g; the slowest decay rate sets
        # how long the pseudo-time integration must run to reach the tolerance.
        rate = float((-torch.linalg.eigvals(jac).real).amin())
        horizon = math.log(1.0 / ctx.tol) / max(rate, 1e-3)

        def adjoint_field(tau, a):
            return torch.bmm(jt, a.unsqueeze(-1)).squeeze(-1) + g

        tau = torch.tensor([0.0, horizon], dtype=g.dtype, device=g.device)
        a = odeint(adjoint_field, torch.zeros_like(g), tau, method="dopri5",
                   rtol=ctx.tol, atol=ctx.tol)[-1]
        # a = -J^-T g, and d(J^-1 f)/df^T g = J^-T g = -a
        return None, -a, None
