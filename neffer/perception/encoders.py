"""What the motor map reads: the code ``v`` of §2.3 ("the output of the first layer cells of
the CNN is connected, via synaptic weights w_in, to the neurons of a lattice"), made a choice.

The paper's motor map reads the settled Turing pattern (Fig. 1; §2.3: the winner ``s``
minimises ``||v - w_s^in||``). The other codes take the RD-CNN's dynamics, or part of them,
away while everything else of a run stays (map size, rates, navigator, seeds), so that a run
says what the settle itself adds. The registry :data:`ENCODERS` names them:

- ``"turing"``: the settled pattern's feature (``neffer.perception.features``), the paper's
  (default); width ``feature_dim(feature, N)``;
- ``"afferent"``: the RD-CNN's initial state ``x0`` (the afferent map of Fig. 2b), flattened,
  no dynamics (no settle); width ``2 N^2``;
- ``"cs"``: the scaled CS vector of eq. (1) itself, no settle; width ``C``;
- ``"random"``: a fixed random projection ``v = cs @ W`` of the CS vector to the turing code's
  width, no settle; ``W`` (C, D) has entries ``N(0, 1/C)`` drawn from a ``torch.Generator``
  seeded with :attr:`Encoder.seed`, the same matrix for every robot. With CSs in [0, 1] each
  component of ``v`` is Gaussian over ``W`` with variance ``||cs||^2 / C``, the mean square
  CS, at most 1: of the order of the pattern's +-1, never larger on average;
- ``"no_diffusion"``: the turing code of an RD-CNN whose diffusion constants are 0
  (D1 = D2 = 0 in the templates of §2.2): each cell's own dynamics, no spatial coupling
  (:meth:`Encoder.check_net` refuses a net whose templates couple neighbours).

``cs`` and ``random`` carry no target side: the orientation CS is ``exp(-gamma |angle|)``
(eq. (1)), and only the sided afferent map (``navigation.afferent=sided``) writes the side,
into ``x0``; ``afferent`` and the settled codes have it.

:func:`winner_change_fraction` measures how stable a code is: the fraction of readings whose
motor-map winner changes when the CSs get a little noise.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import torch

from neffer._checks import check_float, check_int, check_one_of
from neffer.perception.features import feature_dim, pattern_feature
from neffer.perception.settle import settle as settle_patterns
from neffer.perception.settled import Settled

if TYPE_CHECKING:
    from neffer.perception.rdcnn import RDCNN

__all__ = ["ENCODERS", "Encoder", "EncoderSpec", "perturb_cs", "random_projection",
           "winner_change_fraction"]


class EncoderSpec(NamedTuple):
    """One entry of :data:`ENCODERS`."""

    read: Callable[[Encoder, torch.Tensor, torch.Tensor | None, Settled | None, str],
                   torch.Tensor]
    """``read(encoder, cs, x0, settled, feature)`` -> (B, D)."""
    width: Callable[[str, int, int], int]
    """``width(feature, size, n_cs)``: D."""
    settles: bool
    """The code is read off the settled pattern: the loop runs the settle."""
    reads_x0: bool = False
    """The code reads the afferent map's initial state ``x0``."""
    uncoupled: bool = False
    """The code is that of an RD-CNN without spatial coupling (``check_net``)."""


def _turing(enc: Encoder, cs: torch.Tensor, x0: torch.Tensor | None, settled: Settled | None,
            feature: str) -> torch.Tensor:
    return pattern_feature(settled, feature)


def _afferent(enc: Encoder, cs: torch.Tensor, x0: torch.Tensor | None,
              settled: Settled | None, feature: str) -> torch.Tensor:
    return x0.reshape(x0.shape[0], -1)


def _cs(enc: Encoder, cs: torch.Tensor, x0: torch.Tensor | None, settled: Settled | None,
        feature: str) -> torch.Tensor:
    return cs


def _random(enc: Encoder, cs: torch.Tensor, x0: torch.Tensor | None, settled: Settled | None,
            feature: str) -> torch.Tensor:
    # x0 reads only as the grid: the width is the turing code's on the afferent map's grid
    # the cached matrix itself, read only (no copy per iteration)
    w = _projection(int(enc.seed), cs.shape[-1], feature_dim(feature, x0.shape[-1]))
    return cs @ w.to(dtype=cs.dtype, device=cs.device)


def _turing_width(feature: str, size: int, n_cs: int) -> int:
    return feature_dim(feature, size)


ENCODERS: dict[str, EncoderSpec] = {
    "turing": EncoderSpec(_turing, _turing_width, settles=True),
    "afferent": EncoderSpec(_afferent, lambda feature, size, n_cs: 2 * size * size,
                            settles=False, reads_x0=True),
    "cs": EncoderSpec(_cs, lambda feature, size, n_cs: n_cs, settles=False),
    "random": EncoderSpec(_random, _turing_width, settles=False, reads_x0=True),
    "no_diffusion": EncoderSpec(_turing, _turing_width, settles=True, uncoupled=True),
}
"""Encoder name -> :class:`EncoderSpec` (the module docstring says what each reads)."""


@functools.lru_cache(maxsize=16)
def _projection(seed: int, n_cs: int, width: int) -> torch.Tensor:
    # made outside any inference mode the caller is in: the cached matrix is a plain tensor
    # that every later call may use, with or without autograd
    with torch.inference_mode(False):
        gen = torch.Generator().manual_seed(seed)
        return torch.randn(n_cs, width, generator=gen, dtype=torch.float64) / math.sqrt(n_cs)


def random_projection(seed: int, n_cs: int, width: int) -> torch.Tensor:
    """The ``random`` code's matrix ``W`` (n_cs, width), float64, entries ``N(0, 1/n_cs)``
    from ``torch.Generator().manual_seed(seed)``: the same for the same arguments (a copy;
    made once and cached)."""
    return _projection(int(seed), int(n_cs), int(width)).clone()


@dataclass(frozen=True)
class Encoder:
    """What the motor map reads (the ``encoder`` config group): the code ``v`` the winner of
    §2.3 is found for, ``s = argmin_r ||v - w_r^in||``.

    ``name`` one of :data:`ENCODERS`; ``seed`` (int >= 0) the ``random`` code's matrix seed
    (:func:`random_projection`; the other codes do not read it)."""

    name: str = "turing"
    seed: int = 0

    def __post_init__(self) -> None:
        check_one_of("Encoder", "name", self.name, tuple(ENCODERS))
        check_int("Encoder", "seed", self.seed, 0, 2**63 - 1)

    @property
    def spec(self) -> EncoderSpec:
        """The code's entry of :data:`ENCODERS`."""
        return ENCODERS[self.name]

    @property
    def needs_settle(self) -> bool:
        """Whether the code is read off the settled pattern (else the loop runs no settle)."""
        return self.spec.settles

    def dim(self, feature: str, size: int, n_cs: int) -> int:
        """The code's width D for the pattern feature ``feature`` on a ``size`` x ``size``
        RD-CNN and ``n_cs`` CSs: the motor map's ``input_dim``."""
        feature_dim(feature, size)  # the feature's name is checked for every code
        return self.spec.width(feature, size, n_cs)

    def check_net(self, net: RDCNN) -> None:
        """Raise ValueError where the code needs an RD-CNN without spatial coupling
        (``no_diffusion``) and ``net``'s templates couple a cell to its neighbours (an entry of
        ``A`` off the 3x3 centre is not 0)."""
        if not self.spec.uncoupled:
            return
        off = torch.stack([n.A.detach().clone() for n in getattr(net, "nets", [net])])
        off[..., 1, 1] = 0
        if bool(off.any()):
            raise ValueError(f"Encoder({self.name!r}) reads an RD-CNN without spatial coupling "
                             f"(D1 = D2 = 0), but the net's templates couple neighbouring "
                             f"cells (largest off-centre |A| {float(off.abs().max()):g})")

    def __call__(self, cs: torch.Tensor, x0: torch.Tensor | None = None,
                 settled: Settled | None = None, feature: str = "output") -> torch.Tensor:
        """The code of a batch: ``cs`` (B, C) the scaled CS vector (eq. (1)); ``x0``
        (B, 2, N, N) the afferent map's initial state (needed by ``afferent`` and
        ``random``); ``settled`` the settled patterns of ``x0`` (needed by the settled codes);
        ``feature`` the pattern feature of the settled codes (``FEATURES``). Returns (B, D),
        D = :meth:`dim`, in the dtype of its source."""
        spec = self.spec
        if cs.dim() != 2 or (x0 is not None and (x0.dim() != 4 or x0.shape[0] != cs.shape[0])):
            raise ValueError(f"Encoder({self.name!r}): cs must be (B, C) and x0 (B, 2, N, N) of "
                             f"the same B, got cs {tuple(cs.shape)}, x0 "
                             f"{None if x0 is None else tuple(x0.shape)}")
        if spec.settles and settled is None:
            raise ValueError(f"Encoder({self.name!r}) reads the settled pattern: pass settled")
        if spec.reads_x0 and x0 is None:
            raise ValueError(f"Encoder({self.name!r}) reads the afferent map's x0: pass x0")
        return spec.read(self, cs, x0, settled, feature)

    def encode(self, cs: torch.Tensor, net: RDCNN, *, feature: str = "output",
               settle: Mapping[str, Any] | None = None, side: torch.Tensor | None = None,
               cells: Mapping[str, Sequence[tuple[int, int]]] | None = None) -> torch.Tensor:
        """The whole path from a CS batch (B, C) to its code (B, D), as the loop takes it: the
        afferent map on ``net``'s grid (``side``, ``cells`` as ``afferent_map`` takes them),
        the settle with ``settle`` (the keyword arguments of ``neffer.perception.settle.settle``)
        where the code needs it, then the code."""
        from neffer.sensing import afferent_map

        x0 = afferent_map(cs, size=net.size, dtype=net.A.dtype, side=side, cells=cells)
        settled = settle_patterns(net, x0, **dict(settle or {})) if self.needs_settle else None
        return self(cs, x0, settled, feature)


def perturb_cs(cs: torch.Tensor, noise: float = 0.02,
               generator: torch.Generator | None = None) -> torch.Tensor:
    """``cs`` (B, C) with sensor noise: each CS that senses something (> 0) gets additive
    Gaussian noise of standard deviation ``noise`` in the CS's own units (the scaled range
    [0, 1] of eq. (1), so 0.02 is 2% of it), clipped to [0, 1]. A CS at 0 (the sensor sees
    nothing, or is pruned) stays 0: noise on a distance reading shows no obstacle where none
    is seen."""
    noise = check_float("perturb_cs", "noise", noise, 0.0)
    eps = torch.randn(cs.shape, generator=generator, dtype=torch.float64).to(cs)
    return torch.where(cs > 0, (cs + noise * eps).clamp(0.0, 1.0), cs)


def winner_change_fraction(encoder: Encoder, w_in: torch.Tensor, cs: torch.Tensor,
                           net: RDCNN, *, feature: str = "output",
                           settle: Mapping[str, Any] | None = None,
                           side: torch.Tensor | None = None,
                           cells: Mapping[str, Sequence[tuple[int, int]]] | None = None,
                           noise: float = 0.02,
                           generator: torch.Generator | None = None) -> float:
    """How stable a code is: the fraction of the readings ``cs`` (n, C) whose motor-map winner
    (§2.3, ``argmin_r ||v - w_r^in||`` over the units ``w_in`` (U, D), one robot's map, e.g.
    ``motor_map.w_in[r]``) changes when the CSs get sensor noise (:func:`perturb_cs`: additive
    Gaussian, sd ``noise`` of the CS range [0, 1] on each CS that senses something, clipped to
    [0, 1]; 0.02 is 2%). Both codes are taken by :meth:`Encoder.encode` on ``net`` (the
    afferent map with ``side``/``cells``, the settle with ``settle``); ``generator`` draws the
    noise. In [0, 1]; 0 with ``noise=0``."""
    from neffer.learners.motor_map import nearest_unit  # the map's own winner rule

    if cs.dim() != 2 or w_in.dim() != 2 or cs.shape[0] == 0:
        raise ValueError(f"winner_change_fraction: cs must be (n, C) with n >= 1 and w_in "
                         f"(U, D), got cs {tuple(cs.shape)}, w_in {tuple(w_in.shape)}")
    width = encoder.dim(feature, net.size, cs.shape[1])
    if w_in.shape[1] != width:
        raise ValueError(f"winner_change_fraction: w_in has {w_in.shape[1]} inputs, the "
                         f"{encoder.name!r} code {width}")
    noisy = perturb_cs(cs, noise, generator)
    with torch.no_grad():
        codes = [encoder.encode(x, net, feature=feature, settle=settle, side=side, cells=cells)
                 for x in (cs, noisy)]
        winners = [nearest_unit(v.to(w_in.dtype), w_in) for v in codes]
    return float((winners[0] != winners[1]).to(torch.float64).mean())
