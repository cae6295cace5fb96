"""What gradient tuning changes in the RD-CNN: the templates' parametrisations.

- :class:`FullTemplates`: every entry of the feedback templates ``A`` (2, 2, 3, 3) and the
  biases ``z`` (2,), 38 numbers;
- :class:`TuringScalars`: the five scalars of the Turing form (mu, eps, s, D1, D2; paper §2.2,
  ``neffer.perception.turing``) through a differentiable ``turing_templates``: ``A`` is affine
  in them, ``A = C + mu B_mu + eps B_eps + s B_s + D1 B_D1 + D2 B_D2``, ``z = 0``, so tuning
  stays inside the family of the hand-set templates and the Turing conditions can be checked
  and kept (:meth:`TuringScalars.penalty`).

Each is an ``nn.Module`` whose parameters the optimizer updates; ``templates()`` gives the
``(A, z)`` that ``RDCNN`` settles with. ``PARAMETRISATIONS`` is the registry the config names.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from neffer.perception import RDCNN, TuringParams, turing_analysis, turing_templates

__all__ = ["PARAMETRISATIONS", "FullTemplates", "TuringScalars", "unstable_modes"]

_SCALARS = ("mu", "eps", "s", "d1", "d2")


class FullTemplates(nn.Module):
    """All 36 template entries and 2 biases, started at ``net``'s."""

    def __init__(self, net: RDCNN) -> None:
        super().__init__()
        self.A = nn.Parameter(net.A.detach().to(torch.float64).clone())
        self.z = nn.Parameter(net.z.detach().to(torch.float64).clone())

    def templates(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A (2, 2, 3, 3), z (2,))``, differentiable in the parameters."""
        return self.A, self.z

    def penalty(self) -> torch.Tensor:
        """No regime to keep for free templates: 0."""
        return self.A.new_zeros(())

    def turing(self) -> dict[str, float] | None:
        """Not of the Turing form: None."""
        return None


class TuringScalars(nn.Module):
    """The five Turing scalars as one (5,) parameter ``theta = (mu, eps, s, D1, D2)``.

    ``net`` gives the starting point: its templates must be of the Turing form (they are read
    back from ``A``: ``D1 = A11[0, 1]``, ``D2 = A22[0, 1]``, ``s = A21`` centre, ``mu``, ``eps``
    from the centres of ``A11`` and ``A22``); a ``ValueError`` says which entry is not.
    """

    def __init__(self, net: RDCNN) -> None:
        super().__init__()
        p = _read_turing(net)
        self.theta = nn.Parameter(torch.tensor([getattr(p, k) for k in _SCALARS],
                                               dtype=torch.float64))
        # A = C + sum_k theta_k B_k: turing_templates is affine in the scalars
        zero = turing_templates(0.0, 0.0, 0.0, 0.0, 0.0, dtype=torch.float64)[0]
        basis = []
        for k in range(5):
            unit = [0.0] * 5
            unit[k] = 1.0
            basis.append(turing_templates(*unit, dtype=torch.float64)[0] - zero)
        self.register_buffer("_const", zero)
        self.register_buffer("_basis", torch.stack(basis))  # (5, 2, 2, 3, 3)

    def templates(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A (2, 2, 3, 3), z (2,) = 0)``, differentiable in ``theta``."""
        a = self._const + torch.tensordot(self.theta, self._basis, dims=1)
        return a, self.theta.new_zeros(2)

    def penalty(self) -> torch.Tensor:
        """Squared violation of the Turing conditions 1-4 (``neffer.perception.turing``),
        0 inside the regime: ``relu(2 mu)^2 + relu(-det)^2 + relu(-h)^2 +
        relu(4 D1 D2 det - h^2)^2`` with ``det = mu^2 - eps^2 + s^2``, ``h = D2 a11 + D1 a22``,
        and ``relu(-D)^2`` for negative diffusion."""
        mu, eps, s, d1, d2 = self.theta
        a11, a22, det = mu + eps, mu - eps, mu * mu - eps * eps + s * s
        h = d2 * a11 + d1 * a22
        terms = torch.stack([2 * mu, -det, -h, 4 * d1 * d2 * det - h * h, -d1, -d2])
        return torch.relu(terms).square().sum()

    def turing(self) -> dict[str, float] | None:
        """The scalars by name, and ``conditions_ok`` (1.0 / 0.0) from ``turing_analysis``."""
        vals = dict(zip(_SCALARS, self.theta.detach().tolist(), strict=True))
        try:
            ok = float(turing_analysis(**vals).ok)
        except ValueError:  # a negative diffusion constant: outside the regime
            ok = 0.0
        return {**vals, "conditions_ok": ok}


PARAMETRISATIONS: dict[str, type[nn.Module]] = {"full": FullTemplates, "turing": TuringScalars}
"""Config name (``tuning.parametrisation``) -> parametrisation."""


def unstable_modes(net: RDCNN) -> int:
    """How many eigenvalues of the linear-region Jacobian ``-I + MT^T`` (every cell linear:
    the homogeneous state's linearisation) have a positive real part: the growing modes from
    which a Turing pattern forms (the hand-set templates: a few; 0 means no pattern forms)."""
    with torch.no_grad():
        mt = net.operator(torch.float64).detach()
        jac = mt.T - torch.eye(mt.shape[0], dtype=mt.dtype)
        return int((torch.linalg.eigvals(jac).real > 0).sum())


def _read_turing(net: RDCNN) -> TuringParams:
    a = net.A.detach().to(torch.float64)
    d1, d2, s = float(a[0, 0, 0, 1]), float(a[1, 1, 0, 1]), float(a[1, 0, 1, 1])
    c11, c22 = float(a[0, 0, 1, 1]) + 4 * d1, float(a[1, 1, 1, 1]) + 4 * d2
    mu, eps = (c11 + c22) / 2 - 1, (c11 - c22) / 2
    p = TuringParams(mu=mu, eps=eps, s=s, d1=d1, d2=d2)
    back = torch.cat([turing_templates(mu, eps, s, d1, d2, dtype=torch.float64)[0].flatten(),
                      torch.zeros(2, dtype=torch.float64)])
    here = torch.cat([a.flatten(), net.z.detach().to(torch.float64)])
    if not torch.allclose(back, here, rtol=1e-9, atol=1e-12):
        k = int((back - here).abs().argmax())
        raise ValueError(f"tuning.parametrisation=turing needs templates of the Turing form; "
                         f"entry {k} of (A.flatten(), z) is {float(here[k]):g}, the form gives "
                         f"{float(back[k]):g} (use parametrisation=full)")
    if not all(math.isfinite(getattr(p, k)) for k in _SCALARS):
        raise ValueError("tuning.parametrisation=turing: the templates are not finite")
    return p
