"""L-BFGS-B (scipy) over a flat float64 vector, with the gradient from torch autograd."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import torch
from scipy.optimize import minimize
from torch import Tensor


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run torch on one thread inside the block, then restore the caller's setting.

    The reward model's matrices are tiny (tens to a few hundred rows): intra-op threads only add
    synchronisation, and on a shared 2-core machine they make each L-BFGS step several times
    slower. Numerics are unchanged.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def lbfgsb(
    loss: Callable[[Tensor], Tensor],
    x0: np.ndarray,
    bounds: Sequence[tuple[float | None, float | None]] | None,
    max_iter: int,
    gtol: float = 1e-5,
    ftol: float = 1e-10,
) -> tuple[np.ndarray, float]:
    """Minimise ``loss(x)`` from ``x0`` (shape ``(p,)``); return the best point seen and its loss.

    A non-finite loss (an infeasible step of the line search) is reported to scipy as a large value
    with a zero gradient, so that the line search backs off; the best finite point is kept.
    """
    best = {"x": np.asarray(x0, dtype=np.float64).copy(), "f": np.inf}

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        xt = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        try:
            value = loss(xt)
            (grad,) = torch.autograd.grad(value, xt)
        except torch.linalg.LinAlgError:
            return 1e25, np.zeros_like(x)
        f = float(value.detach())
        g = grad.detach().numpy()
        if not (np.isfinite(f) and np.all(np.isfinite(g))):
            return 1e25, np.zeros_like(x)
        if f < best["f"]:
            best["x"], best["f"] = x.copy(), f
        return f, g

    with single_thread():
        if max_iter > 0:
            minimize(
                fun,
                best["x"],
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": int(max_iter), "gtol": gtol, "ftol": ftol, "maxcor": 20},
            )
        else:
            fun(best["x"])
    return best["x"], float(best["f"])
