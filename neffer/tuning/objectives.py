"""The objectives of gradient tuning: losses on the settled patterns' features of a replay batch.

- :class:`PolicyObjective` (default): the motor map as a differentiable policy. The hard winner
  of §2.3 (the unit whose ``w_in`` is nearest to ``v``) becomes a soft one,
  ``p(s | v) = softmax_s(-|v - w_in_s|^2 / T)``, and each unit emits its action ``w_out_s``
  with its exploration spread (uniform noise of half-width ``amp_s``, read as a Gaussian of the
  same variance, ``sigma = amp_s / sqrt(3)``): ``p(u | v) = sum_s p(s | v) N(u; w_out_s,
  sigma_s^2)``. The loss raises the likelihood of the actions that increased the RF, weighted
  by DRF: ``-sum_i relu(DRF_i) log p(u_i | v_i) / sum_i relu(DRF_i)``. The motor map's weights
  are held fixed (it learns by its own rule); only ``v``, through the templates, moves: the
  templates are tuned so that patterns on which an action paid off lie nearer to the unit
  that produces that action.
- :class:`ReadoutObjective`: a readout ``g(v, u)`` (one hidden layer) trained to predict DRF
  from the pattern and the action, mean squared error, the templates trained with it: patterns
  are shaped to carry what decides the reward.

``OBJECTIVES`` is the registry the config names.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["OBJECTIVES", "PolicyObjective", "ReadoutObjective"]


class PolicyObjective(nn.Module):
    """DRF-weighted log-likelihood of the actions under the soft-winner motor map.

    Args:
        temperature: ``T`` of the soft winner, > 0 (smaller: nearer the hard winner, and
            smaller gradients away from the boundary between units).
        min_spread: lower bound on ``sigma`` of each action component (turn in degrees,
            forward in pixels), > 0, so that a unit whose exploration has decayed to nothing
            still gives a finite likelihood.
    """

    def __init__(self, input_dim: int, *, temperature: float = 1.0,
                 min_spread: float = 1.0, generator: torch.Generator | None = None) -> None:
        super().__init__()
        for name, v in (("temperature", temperature), ("min_spread", min_spread)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"tuning.{name} must be a finite number > 0, got {v!r}")
        self.temperature, self.min_spread = float(temperature), float(min_spread)

    def forward(self, v: torch.Tensor, u: torch.Tensor, drf: torch.Tensor,
                w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor) -> torch.Tensor:
        """The loss (scalar) of features ``v`` (n, D), actions ``u`` (n, 2), ``drf`` (n,),
        for one robot's motor map: ``w_in`` (U, D), ``w_out`` (U, 2), ``amp`` (U, 2).
        0 (with a gradient of 0) when no DRF is positive."""
        weight = torch.relu(drf)
        total = weight.sum()
        if not bool(total > 0):
            return v.sum() * 0.0
        log_p_s = torch.log_softmax(-torch.cdist(v, w_in).square() / self.temperature, dim=1)
        sigma = (amp / math.sqrt(3.0)).clamp(min=self.min_spread)  # (U, 2)
        z = (u[:, None, :] - w_out[None]) / sigma[None]  # (n, U, 2)
        log_k = -0.5 * z.square().sum(-1) - sigma.log().sum(-1)[None] - math.log(2 * math.pi)
        log_p_u = torch.logsumexp(log_p_s + log_k, dim=1)
        return -(weight * log_p_u).sum() / total


class ReadoutObjective(nn.Module):
    """Mean squared error of a readout ``g(v, u)`` that predicts DRF.

    ``g`` is ``Linear(D + 2, hidden) -> tanh -> Linear(hidden, 1)`` on ``(v, u / scale)``
    (``scale`` = the action's half range, so that both inputs are of order 1); its parameters
    are trained together with the templates.
    """

    def __init__(self, input_dim: int, *, hidden: int = 32,
                 action_scale: tuple[float, float] = (90.0, 7.0),
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        if isinstance(hidden, bool) or not isinstance(hidden, int) or hidden < 1:
            raise ValueError(f"tuning.hidden must be an int >= 1, got {hidden!r}")
        self.net = nn.Sequential(nn.Linear(input_dim + 2, hidden), nn.Tanh(),
                                 nn.Linear(hidden, 1)).to(torch.float64)
        # PyTorch's default initialisation, from ``generator`` (never the global RNG)
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        with torch.no_grad():
            for layer in (self.net[0], self.net[2]):
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=gen)
                layer.bias.uniform_(-bound, bound, generator=gen)
        self.register_buffer("scale", torch.tensor(action_scale, dtype=torch.float64))
        # DRF is small (a change of a weighted sum of sensor values): predict it in units of
        # its running scale so the loss does not vanish
        self.register_buffer("drf_scale", torch.ones((), dtype=torch.float64))

    def forward(self, v: torch.Tensor, u: torch.Tensor, drf: torch.Tensor,
                w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor) -> torch.Tensor:
        """The loss (scalar); the motor map's weights are not used."""
        with torch.no_grad():
            sd = drf.std() if drf.numel() > 1 else drf.abs().mean()
            if bool(sd > 0):
                self.drf_scale.mul_(0.9).add_(0.1 * sd)
        pred = self.net(torch.cat([v, u / self.scale], dim=1)).squeeze(1)
        return (pred - drf / self.drf_scale).square().mean()


OBJECTIVES: dict[str, type[nn.Module]] = {"policy": PolicyObjective,
                                          "readout": ReadoutObjective}
"""Config name (``tuning.objective``) -> objective."""
