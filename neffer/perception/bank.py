"""A bank of RD-CNNs indexed by robot: the robots of one lockstep batch, each perceiving with
templates of its own (paper §2.2's RD-CNN, one per robot).

``TemplateBank(nets, index)`` holds K ``RDCNN``s of one grid size and, per robot of the batch,
the net it perceives with: robot ``b`` settles with ``nets[index[b]]``. It is what lets the
candidates of a CMA-ES generation (``cnn=evolved``, ``neffer.evolution``) learn side by
side in one batch: the world, the learners and the policies are per-robot arithmetic, and only
the settle needs to know whose templates a row has. Like ``RDCNN`` it knows no solver:
``settle(bank, x0)`` (``neffer.perception.settle``) settles each net's rows with that net, and
:meth:`TemplateBank.select` re-indexes the bank for another batch of the same robots (a frozen
evaluation that replicates each trained robot over its episodes). The settle keeps what it
derives of a template set for up to 64 sets (``neffer.perception.settle``): a bank of more
nets than that derives them again at every settle.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from neffer.perception.rdcnn import RDCNN
from neffer.perception.turing import TemplateError

__all__ = ["TemplateBank"]


class TemplateBank(nn.Module):
    """K RD-CNNs and the net of each of B robots.

    Args:
        nets: the K ``RDCNN``s, all of one ``size`` and one template dtype.
        index: (B,) int, robot ``b`` perceives with ``nets[index[b]]``; every value in
            ``0 .. K-1``.
    """

    def __init__(self, nets: Sequence[RDCNN], index: torch.Tensor | Sequence[int]) -> None:
        super().__init__()
        nets = list(nets)
        if not nets or not all(isinstance(n, RDCNN) for n in nets):
            raise TemplateError(f"TemplateBank.nets must be a non-empty list of RDCNNs, got "
                                f"{[type(n).__name__ for n in nets]}")
        sizes = {n.size for n in nets}
        dtypes = {n.A.dtype for n in nets}
        if len(sizes) > 1 or len(dtypes) > 1:
            raise TemplateError(f"TemplateBank.nets must share one grid size and one template "
                                f"dtype, got sizes {sorted(sizes)} and dtypes "
                                f"{sorted(map(str, dtypes))}")
        index = torch.as_tensor(index)
        if index.dim() != 1 or index.numel() == 0 or index.dtype.is_floating_point or \
                index.dtype == torch.bool:
            raise TemplateError(f"TemplateBank.index must be a non-empty 1-D integer tensor "
                                f"(one net per robot), got {index.dtype} of shape "
                                f"{tuple(index.shape)}")
        if int(index.min()) < 0 or int(index.max()) >= len(nets):
            raise TemplateError(f"TemplateBank.index must lie in 0..{len(nets) - 1} (the "
                                f"{len(nets)} nets), got {int(index.min())}..{int(index.max())}")
        self.nets = nn.ModuleList(nets)
        self.register_buffer("index", index.to(torch.int64).clone(), persistent=False)

    @property
    def size(self) -> int:
        """The grid side N of every net."""
        return self.nets[0].size

    @property
    def dtype(self) -> torch.dtype:
        """The dtype of every net's templates."""
        return self.nets[0].dtype

    @property
    def batch_size(self) -> int:
        """B, the robots the bank indexes."""
        return int(self.index.numel())

    def net_of(self, robot: int) -> RDCNN:
        """The net robot ``robot`` perceives with."""
        return self.nets[int(self.index[robot])]

    def groups(self) -> list[tuple[RDCNN, torch.Tensor]]:
        """(net, rows) for each net that some robot uses, in the nets' order; ``rows`` (R,)
        int64, ascending."""
        return [(self.nets[k], rows) for k in range(len(self.nets))
                if (rows := (self.index == k).nonzero().squeeze(1)).numel()]

    def select(self, rows: torch.Tensor | Sequence[int]) -> TemplateBank:
        """The bank of a batch whose robot ``j`` is this bank's robot ``rows[j]`` (the same
        nets, shared, not copied)."""
        rows = torch.as_tensor(rows, dtype=torch.int64)
        if rows.dim() != 1 or (rows.numel() and (int(rows.min()) < 0
                                                 or int(rows.max()) >= self.batch_size)):
            raise TemplateError(f"TemplateBank.select: rows must be 1-D in "
                                f"0..{self.batch_size - 1}, got {rows.tolist()}")
        return TemplateBank(list(self.nets), self.index.index_select(0, rows))

    def extra_repr(self) -> str:
        return f"nets={len(self.nets)}, robots={self.batch_size}, size={self.size}"
