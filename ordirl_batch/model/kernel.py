"""The Matern 3/2 ARD kernel (Sec. IV: *Matern32* with one lengthscale per input dimension)."""

from __future__ import annotations

import math

import torch
from torch import Tensor

_SQRT3 = math.sqrt(3.0)


def matern32(X1: Tensor, X2: Tensor, lengthscale: Tensor, outputscale: Tensor | float) -> Tensor:
    """``k(x, x') = s (1 + sqrt(3) r) exp(-sqrt(3) r)``, ``r = ||(x - x') / l||``.

    Args:
        X1: ``(n1, d)``; X2: ``(n2, d)``; lengthscale: ``(d,)``; outputscale: scalar ``s``.

    Returns:
        ``(n1, n2)``. Differentiable in every argument, also at ``r = 0`` (the squared distance is
        clamped before the square root, so the gradient there is 0 rather than NaN).
    """
    A = X1 / lengthscale
    B = X2 / lengthscale
    d2 = (A.unsqueeze(-2) - B.unsqueeze(-3)).pow(2).sum(-1)
    r = torch.sqrt(d2.clamp_min(1e-36))
    return outputscale * (1.0 + _SQRT3 * r) * torch.exp(-_SQRT3 * r)



