"""The stationary ARD kernels of every GP of the project (reward GP, GPLVM, T-REX baseline).

Sec. IV uses *Matern32* with one lengthscale per input dimension; Matern 5/2 and the RBF are the
alternatives a ``kernel=`` argument chooses. All share one signature and one scaled distance, so no
model carries its own copy:

    k(x, x') = s * g(r),   r = ||(x - x') / l||

    matern32: g = (1 + sqrt(3) r) exp(-sqrt(3) r)
    matern52: g = (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)
    rbf:      g = exp(-r^2 / 2)
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from ordirl_batch.errors import InputDataError

_SQRT3, _SQRT5 = math.sqrt(3.0), math.sqrt(5.0)
DEFAULT_KERNEL = "matern32"

Kernel = Callable[[Tensor, Tensor, Tensor, "Tensor | float"], Tensor]


def scaled_sq_dist(X1: Tensor, X2: Tensor, lengthscale: Tensor) -> Tensor:
    """``||(x - x') / l||^2``; ``X1 (n1, d)``, ``X2 (n2, d)``, ``lengthscale (d,)`` -> ``(n1, n2)``.
    """
    A = X1 / lengthscale
    B = X2 / lengthscale
    return (A.unsqueeze(-2) - B.unsqueeze(-3)).pow(2).sum(-1)


def _r(X1: Tensor, X2: Tensor, lengthscale: Tensor) -> Tensor:
    # The squared distance is clamped before the square root, so the gradient at r = 0 is 0
    # rather than NaN (the inputs themselves are differentiated by the acquisition).
    return torch.sqrt(scaled_sq_dist(X1, X2, lengthscale).clamp_min(1e-36))


def matern32(X1: Tensor, X2: Tensor, lengthscale: Tensor, outputscale: Tensor | float) -> Tensor:
    """Matern 3/2: ``s (1 + sqrt(3) r) exp(-sqrt(3) r)``; ``(n1, d), (n2, d) -> (n1, n2)``."""
    r = _r(X1, X2, lengthscale)
    return outputscale * (1.0 + _SQRT3 * r) * torch.exp(-_SQRT3 * r)


def matern52(X1: Tensor, X2: Tensor, lengthscale: Tensor, outputscale: Tensor | float) -> Tensor:
    """Matern 5/2: ``s (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)``."""
    r = _r(X1, X2, lengthscale)
    return outputscale * (1.0 + _SQRT5 * r + (5.0 / 3.0) * r.pow(2)) * torch.exp(-_SQRT5 * r)


def rbf(X1: Tensor, X2: Tensor, lengthscale: Tensor, outputscale: Tensor | float) -> Tensor:
    """Squared exponential: ``s exp(-r^2 / 2)``."""
    return outputscale * torch.exp(-0.5 * scaled_sq_dist(X1, X2, lengthscale))


KERNELS: dict[str, Kernel] = {"matern32": matern32, "matern52": matern52, "rbf": rbf}


def get_kernel(name: str) -> Kernel:
    """The kernel function called ``name`` (one of :data:`KERNELS`)."""
    try:
        return KERNELS[name]
    except KeyError:
        raise InputDataError(
            f"unknown kernel {name!r}; choose one of {', '.join(KERNELS)}"
        ) from None
