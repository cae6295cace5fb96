"""The settle certificate: a proof that a state's pattern cannot change any more.

The clamp ``y = clamp(x, -1, 1)`` splits state space into regions (each cell saturated high,
saturated low, or linear). Inside one region the flattened field ``f(x) = -x + y @ MT + z``
(``RDCNN.operator`` and ``RDCNN.bias``) is affine, ``dx/dt = J x + b`` with
``J = -I + MT^T diag(linear)``, and has the region equilibrium ``x_e = x - J^-1 f(x)``. Let
``Jhat`` be J with its off-diagonal entries replaced by their magnitudes. If ``-Jhat`` is a
nonsingular M-matrix (``w = (-Jhat)^-1 1 > 0``), the weighted distance
``|x(t) - x_e|_w = max_i |x_i - x_e,i| / w_i`` never grows along the flow; if moreover the box
``x_e +- w |x - x_e|_w`` lies inside the region, the trajectory never leaves it and converges
to ``x_e``. A state with ``f(x) == 0`` exactly is an equilibrium and certified as it is.

Every function takes the operator it needs, ``MT`` (D, D) and the bias per cell ``z`` (D,),
never the model: the settle (``neffer.perception.settle``) and the gradients
(``neffer.perception.gradients``) use them.
"""

from __future__ import annotations

import torch

__all__ = ["field", "region", "region_jacobian", "certify"]


def field(x: torch.Tensor, mt: torch.Tensor, zf: torch.Tensor) -> torch.Tensor:
    """(b, D) flattened vector field ``f(x) = -x + y @ MT + z`` of (b, D) states, with ``MT``
    (D, D) and the bias per cell ``z`` (D,)."""
    return torch.addmm(zf, x.clamp(-1.0, 1.0), mt) - x


def region(x: torch.Tensor) -> torch.Tensor:
    """(b, D) int8 region code of (b, D) states: +1 saturated high, -1 saturated low,
    0 linear."""
    return (x >= 1).to(torch.int8) - (x <= -1).to(torch.int8)


def region_jacobian(mt: torch.Tensor, codes: torch.Tensor) -> torch.Tensor:
    """(b, D, D) Jacobian of the affine field in each of the (b, D) regions ``codes``:
    ``J = -I + MT^T diag(linear)``."""
    lin = (codes == 0).to(mt.dtype)
    eye = torch.eye(mt.shape[0], dtype=mt.dtype, device=mt.device)
    return mt.T.unsqueeze(0) * lin.unsqueeze(1) - eye


def certify(x: torch.Tensor, codes: torch.Tensor, mt: torch.Tensor,
            zf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The settle certificate (module docstring) for (b, D) states in their (b, D) regions
    ``codes``.

    Returns ``ok`` (b,) bool and ``x_e`` (b, D), the region equilibria (``x`` itself where
    ``f(x) == 0`` exactly, which is an equilibrium and certified too).
    """
    b, d = x.shape
    f = field(x, mt, zf)
    jac = region_jacobian(mt, codes)
    eye = torch.eye(d, dtype=x.dtype, device=x.device)
    # -Jhat: the negated Metzler majorant of J (off-diagonal entries replaced by magnitudes).
    neg_jhat = -(jac.abs() * (1 - eye) + jac * eye)
    sol, info = torch.linalg.solve_ex(torch.cat([jac, neg_jhat]),
                                      torch.cat([f, torch.ones_like(f)]).unsqueeze(-1))
    sol = sol.squeeze(-1)
    x_e, w = x - sol[:b], sol[b:]
    # w > 0 makes -Jhat a nonsingular M-matrix (and rules out a failed solve, which gives
    # garbage or non-finite values with info != 0).
    valid = (info.view(2, b) == 0).all(0) & (w > 0).all(1) & torch.isfinite(x_e).all(1)
    # Distance of each cell's equilibrium to the border of its region: the box x_e +- w r,
    # r = |x - x_e|_w, must fit inside it.
    margin = torch.where(codes == 0, 1 - x_e.abs(), x_e * codes - 1)
    r = ((x - x_e).abs() / w).amax(1, keepdim=True)
    ok = valid & (w * r <= margin).all(1)
    exact = (f == 0).all(1)  # an exact equilibrium (e.g. the zero input) cannot move
    return ok | exact, torch.where(exact.unsqueeze(1), x, x_e)
