"""What gradient tuning changes in the RD-CNN: the templates' parametrisations.

- :class:`FullTemplates`: every entry of the feedback templates ``A`` (2, 2, 3, 3) and the
  biases ``z`` (2,), 38 numbers;
- :class:`TuringScalars`: the five scalars of the Turing form (mu, eps, s, D1, D2; paper §2.2,
  ``neffer.perception.turing``) through a differentiable ``turing_templates``: ``A`` is affine
  in them, ``A = C + mu B_mu + eps B_eps + s B_s + D1 B_D1 + D2 B_D2``, ``z = 0``, so tuning
  stays inside the family of the hand-set templates and the Turing conditions can be checked
  and kept by a penalty (:meth:`TuringScalars.penalty`);
- :class:`RegionScalars`: the same family through the map of the Turing region
  (``neffer.perception.turing.region_scalars``): five unconstrained numbers, every value of
  which is a Turing template (conditions 1-4) in a box about the starting templates where
  every input settles, so the regime is kept by construction and no penalty is needed.

Each is an ``nn.Module`` whose parameters the optimizer updates; ``templates()`` gives the
``(A, z)`` that ``RDCNN`` settles with. ``PARAMETRISATIONS`` is the registry the config names.
"""

from __future__ import annotations

import torch
from torch import nn

from neffer.perception import RDCNN, TemplateError, TuringParams, turing_analysis
from neffer.perception.turing import (
    SCALARS,
    TuringRegion,
    read_turing,
    turing_form,
)

__all__ = ["PARAMETRISATIONS", "FullTemplates", "RegionScalars", "TuringScalars",
           "unstable_modes"]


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
        self.theta = nn.Parameter(p.tensor())

    def templates(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A (2, 2, 3, 3), z (2,) = 0)``, differentiable in ``theta``."""
        return turing_form(self.theta), self.theta.new_zeros(2)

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
        return _described(self.theta.detach())


class RegionScalars(nn.Module):
    """The Turing scalars through the map of the Turing region about the starting templates:
    one (5,) parameter ``theta``, unconstrained, whose scalars meet the Turing conditions 1-4
    for every value and stay in the box of ``REGION_FACTORS`` about the start
    (``neffer.perception.turing.region_scalars`` says how).

    ``net`` gives the starting point: templates of the Turing form inside the region (the
    hand-set ones are); a ``ValueError`` says which entry or condition is not.
    """

    def __init__(self, net: RDCNN) -> None:
        super().__init__()
        try:
            start = read_turing(net.A, net.z, owner="tuning.parametrisation=region")
            self.map = TuringRegion(start)
            theta = self.map.theta(start)
        except TemplateError as exc:
            raise ValueError(f"tuning.parametrisation=region: {exc}") from exc
        self.theta = nn.Parameter(theta)

    def templates(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(A (2, 2, 3, 3), z (2,) = 0)``, differentiable in ``theta``."""
        return self.map(self.theta), self.theta.new_zeros(2)

    def penalty(self) -> torch.Tensor:
        """Inside the region by construction: 0."""
        return self.theta.new_zeros(())

    def turing(self) -> dict[str, float] | None:
        """The scalars by name, and ``conditions_ok`` (1.0 / 0.0) from ``turing_analysis``
        (conditions 1-4 hold by construction; 5, a grid mode in the band, is checked)."""
        return _described(self.map.scalars(self.theta.detach()))


def _described(scalars: torch.Tensor) -> dict[str, float]:
    vals = dict(zip(SCALARS, scalars.tolist(), strict=True))
    try:
        ok = float(turing_analysis(**vals).ok)
    except ValueError:  # a negative diffusion constant: outside the regime
        ok = 0.0
    return {**vals, "conditions_ok": ok}


PARAMETRISATIONS: dict[str, type[nn.Module]] = {"full": FullTemplates, "turing": TuringScalars,
                                                 "region": RegionScalars}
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
    try:
        return read_turing(net.A, net.z, owner="tuning.parametrisation=turing")
    except TemplateError as exc:
        raise ValueError(f"{exc} (use parametrisation=full)") from exc
