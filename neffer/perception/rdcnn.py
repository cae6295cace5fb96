"""The RD-CNN of paper §2.2: the two-layer Chua-Yang CNN as a torch ODE module.

The vector field, on a two-layer N x N grid with zero-flux boundaries::

    dx/dt = -x + A * y + z,        y = clamp(x, -1, 1) = 0.5 (|x + 1| - |x - 1|)

``RDCNN`` is this field and its operator: the templates ``A`` and biases ``z`` (parameters),
``forward(t, x)`` (usable as is with ``torchdiffeq.odeint``), the output nonlinearity
``output``, and the field of flattened states as a linear map, ``operator`` and ``bias``, which
the solvers, the settle certificate and the gradients work with. Running a batch to its
settled patterns is the solver's work, ``neffer.perception.settle.settle(net, x0, ...)``: as a
torchdiffeq vector field, the model never knows its solver, and this module imports nothing of
it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from neffer.perception.turing import DEFAULT_TURING, TemplateError, turing_templates

__all__ = ["RDCNN"]


class RDCNN(nn.Module):
    """The two-layer reaction-diffusion Chua-Yang CNN of §2.2 as a torch ODE module.

    Args:
        A: (2, 2, 3, 3) feedback templates, ``A[i, j]`` from layer j to layer i
            (None: the Turing templates of ``DEFAULT_TURING``).
        z: (2,) biases (None: zero).
        size: grid side N.

    ``A`` and ``z`` are ``nn.Parameter``s: gradient tuning trains them through ``settle``.
    """

    def __init__(self, A: torch.Tensor | None = None, z: torch.Tensor | None = None,
                 size: int = 5):
        super().__init__()
        if not isinstance(size, int) or isinstance(size, bool) or size < 2:
            raise TemplateError(f"size must be an int >= 2, got {size!r}")
        if A is None:
            p = DEFAULT_TURING
            A, z0 = turing_templates(p.mu, p.eps, p.s, p.d1, p.d2)
            z = z0 if z is None else z
        A = torch.as_tensor(A, dtype=torch.get_default_dtype()).detach().clone()
        z = (torch.zeros(2) if z is None else torch.as_tensor(z)).to(A.dtype).detach().clone()
        if A.shape != (2, 2, 3, 3):
            raise TemplateError(f"A must have shape (2, 2, 3, 3) (layer pairs x 3x3 template), "
                                f"got {tuple(A.shape)}")
        if z.shape != (2,):
            raise TemplateError(f"z must have shape (2,) (one bias per layer), "
                                f"got {tuple(z.shape)}")
        if not (torch.isfinite(A).all() and torch.isfinite(z).all()):
            raise TemplateError("templates A and bias z must be finite")
        self.size = size
        self.A = nn.Parameter(A)
        self.z = nn.Parameter(z)

    @classmethod
    def from_turing(cls, mu: float, eps: float, s: float, d1: float, d2: float,
                    size: int = 5) -> RDCNN:
        """The hand-set Turing templates of ``turing_templates`` (no check of the Turing
        conditions: use ``turing_analysis`` for that)."""
        A, z = turing_templates(mu, eps, s, d1, d2)
        return cls(A, z, size=size)

    def extra_repr(self) -> str:
        return f"size={self.size}"

    @property
    def dtype(self) -> torch.dtype:
        """The dtype of the templates ``A`` (and of ``z``)."""
        return self.A.dtype

    # ----------------------------------------------------------------------------- vector field
    @staticmethod
    def output(x: torch.Tensor) -> torch.Tensor:
        """The output nonlinearity ``y = clamp(x, -1, 1) = 0.5 (|x + 1| - |x - 1|)``."""
        return x.clamp(-1.0, 1.0)

    def forward(self, t: torch.Tensor | float, x: torch.Tensor) -> torch.Tensor:
        """The vector field ``dx/dt = -x + A * y + z``; ``x`` and the result are (B, 2, N, N)."""
        # Replicate padding is the zero-flux boundary: the ghost cell copies the edge cell.
        ay = F.conv2d(F.pad(self.output(x), (1, 1, 1, 1), mode="replicate"), self.A.to(x.dtype))
        return ay - x + self.z.to(x.dtype).view(1, 2, 1, 1)

    # ------------------------------------------------------------------------ linear operator
    def operator(self, dtype: torch.dtype | None = None) -> torch.Tensor:
        """The template map as a dense (D, D) matrix ``MT``, D = 2 N^2, such that for
        flattened states (B, D) ``A * y == y @ MT`` (built by applying ``forward``'s own
        convolution to the unit basis, so the two can never disagree), in ``dtype`` (None:
        that of ``A``) on ``A``'s device. Differentiable in ``A``; built anew at each call."""
        a = self.A if dtype is None else self.A.to(dtype)
        d = 2 * self.size * self.size
        basis = torch.eye(d, dtype=a.dtype, device=a.device).view(d, 2, self.size, self.size)
        return F.conv2d(F.pad(basis, (1, 1, 1, 1), mode="replicate"), a).reshape(d, d)

    def bias(self, dtype: torch.dtype | None = None) -> torch.Tensor:
        """The bias per cell of the flattened field, (D,): ``z[0]`` on the N^2 first-layer
        cells, then ``z[1]``. With ``operator``, ``f(x) = -x + y @ MT + bias`` for flattened
        states is ``forward`` flattened. Differentiable in ``z``."""
        z = self.z if dtype is None else self.z.to(dtype)
        return z.repeat_interleave(self.size * self.size)
