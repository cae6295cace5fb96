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
- :class:`ProbeObjective`: arena-invariant. Linear probes, trained with the templates, read
  from the pattern what the navigator acts on: whether and on which side a target is sensed,
  its distance CS, and which obstacle sensor reads nearest; and a basin term asks that sensor
  noise of 2% not move the pattern. Neither the reward nor the layout enters: the loss is a
  function of the readings alone.

``OBJECTIVES`` is the registry the config names. Every objective is called as
``objective(v, u, drf, w_in, w_out, amp, x0=..., v_noisy=...)``; ``x0`` (n, 2, N, N) are the
samples' initial states and ``v_noisy`` the features of their noisy copies (:meth:`noisy`),
which only :class:`ProbeObjective` reads (the Tuner settles the copies only for an objective
whose ``noise`` is > 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from torch import nn

from neffer._checks import check_float
from neffer.sensing import TARGET_SENSORS, afferent_positions

__all__ = ["OBJECTIVES", "PolicyObjective", "ProbeObjective", "ReadoutObjective"]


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

    noise = 0.0  # no noisy copies

    def forward(self, v: torch.Tensor, u: torch.Tensor, drf: torch.Tensor,
                w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor,
                x0: torch.Tensor | None = None,
                v_noisy: torch.Tensor | None = None) -> torch.Tensor:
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

    noise = 0.0  # no noisy copies

    def forward(self, v: torch.Tensor, u: torch.Tensor, drf: torch.Tensor,
                w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor,
                x0: torch.Tensor | None = None,
                v_noisy: torch.Tensor | None = None) -> torch.Tensor:
        """The loss (scalar); the motor map's weights are not used."""
        with torch.no_grad():
            sd = drf.std() if drf.numel() > 1 else drf.abs().mean()
            if bool(sd > 0):
                self.drf_scale.mul_(0.9).add_(0.1 * sd)
        pred = self.net(torch.cat([v, u / self.scale], dim=1)).squeeze(1)
        return (pred - drf / self.drf_scale).square().mean()


SIDES: tuple[str, ...] = ("none", "left", "right", "both")
"""The target's side as :class:`ProbeObjective` reads it from the afferent map: no target
sensed; sensed on the left cells only, on the right cells only (the sided map, §2.2's cells
of column 1 or 3); on both (the paper's symmetric map, or a target dead ahead)."""


class ProbeObjective(nn.Module):
    """What the navigator needs, kept in the pattern, and kept under sensor noise.

    From each sample's initial state ``x0`` (the afferent map of its readings, Fig. 2b) come
    its labels: the target's side (:data:`SIDES`, from which of the target's two cells are
    set), its distance CS (the larger of its two cells, 0 where none is sensed), and the
    sector of the nearest obstacle (the obstacle sensor whose CS is largest, or none: 1 + S
    classes). One linear probe ``Linear(D, 4 + 1 + 1 + S)`` on the features ``v`` reads
    them; the loss is

        CE(side) + MSE(distance) + CE(sector) + basin * mean_i |v_i - v~_i|^2 / D

    with ``v~`` the features of a noisy copy of each sample (each afferent cell that senses
    something gets Gaussian noise of sd ``noise``, clipped to [0, 1], as
    ``neffer.perception.encoders.perturb_cs`` does to a CS; a cell of a CS, not the CS, is
    the unit). The probe's weights train with the templates. Neither DRF nor the motor map
    enters: the loss is the same function of the readings on every layout.

    Args:
        basin: weight of the basin term, >= 0.
        noise: the noise's sd on the CS range [0, 1], >= 0 (0: no basin term).
        size: the grid side N of the samples (the afferent cells stretch with it).
        cells: the afferent cells of the robot's CSs (None: the paper's, ``AFFERENT_CELLS``).
    """

    def __init__(self, input_dim: int, *, basin: float = 1.0, noise: float = 0.02,
                 size: int = 5, cells: Mapping[str, Sequence[tuple[int, int]]] | None = None,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.basin = check_float("tuning.probe", "basin", basin, 0.0)
        self.noise = check_float("tuning.probe", "noise", noise, 0.0)
        places = afferent_positions(size, cells)
        obstacles = [n for n in places if n not in TARGET_SENSORS]
        self._obstacle = [places[n][0] for n in obstacles]
        self._target = places["T"]  # (left, right)
        self.n_sectors = 1 + len(obstacles)
        out = len(SIDES) + 1 + self.n_sectors
        self.probe = nn.Linear(input_dim, out).to(torch.float64)
        gen = generator if generator is not None else torch.Generator().manual_seed(0)
        with torch.no_grad():  # PyTorch's default initialisation, from ``generator``
            bound = 1.0 / math.sqrt(input_dim)
            self.probe.weight.uniform_(-bound, bound, generator=gen)
            self.probe.bias.uniform_(-bound, bound, generator=gen)

    def labels(self, x0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(side (n,) int64 in SIDES' order, distance CS (n,), sector (n,) int64)`` of the
        initial states ``x0`` (n, 2, N, N) on the cells of the afferent map
        (``neffer.sensing.afferent_positions``)."""
        first = x0[:, 0].flatten(1)
        left, right = first[:, self._target[0]], first[:, self._target[1]]
        side = torch.where(left > 0, torch.where(right > 0, 3, 1), torch.where(right > 0, 2, 0))
        obstacle = first[:, self._obstacle]
        sector = torch.where(obstacle.amax(1) > 0, 1 + obstacle.argmax(1), 0)
        return side, torch.maximum(left, right).to(torch.float64), sector

    def noisy(self, x0: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """``x0`` (n, 2, N, N) with the noise on each first-layer cell that senses
        something."""
        eps = torch.randn(x0.shape, generator=generator, dtype=torch.float64).to(x0)
        eps[:, 1] = 0.0
        return torch.where(x0 > 0, (x0 + self.noise * eps).clamp(0.0, 1.0), x0)

    def forward(self, v: torch.Tensor, u: torch.Tensor, drf: torch.Tensor,
                w_in: torch.Tensor, w_out: torch.Tensor, amp: torch.Tensor,
                x0: torch.Tensor | None = None,
                v_noisy: torch.Tensor | None = None) -> torch.Tensor:
        """The loss (scalar) of features ``v`` (n, D) of initial states ``x0`` (n, 2, N, N),
        ``v_noisy`` (n, D) those of their noisy copies (None where ``noise`` is 0); the
        actions, DRF and motor map are not used."""
        if x0 is None or x0.shape[0] != v.shape[0]:
            raise ValueError("ProbeObjective needs the samples' initial states x0 (n, 2, N, N) "
                             "beside their features v (n, D)")
        side, distance, sector = self.labels(x0)
        out = self.probe(v)
        k = len(SIDES)
        loss = (nn.functional.cross_entropy(out[:, :k], side)
                + nn.functional.mse_loss(out[:, k], distance)
                + nn.functional.cross_entropy(out[:, k + 1:], sector))
        if self.noise > 0 and self.basin > 0:
            if v_noisy is None or v_noisy.shape != v.shape:
                raise ValueError("ProbeObjective with noise > 0 needs v_noisy, the features "
                                 "of the noisy copies, of v's shape")
            loss = loss + self.basin * (v - v_noisy).square().mean()
        return loss


OBJECTIVES: dict[str, type[nn.Module]] = {"policy": PolicyObjective,
                                          "readout": ReadoutObjective,
                                          "probe": ProbeObjective}
"""Config name (``tuning.objective``) -> objective."""
