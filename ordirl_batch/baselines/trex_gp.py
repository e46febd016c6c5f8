"""T-REX adapted to a GP for small data (Sec. IV-D, Eq. 11).

The reward is a GP posterior mean ``r(x) = k(x, X) (K + s^2 I)^{-1} omega`` whose parameters
``omega`` (shape ``(n,)``, pseudo-observations at the training inputs) minimise Eq. (11)::

    L(omega) = - sum_{o_i < o_j} log( exp(r_j) / (exp(r_j) + exp(r_i)) ) + lambda omega^T omega

with ``r_i = r(x_i)``. Pairs of equal tiers are left out. The kernel is the ordinal GP's (one of
``model/kernel.py``, Matern 3/2 by default) with ARD lengthscales (by default a tenth of each
input dimension's span, the paper's initialisation; pass the ordinal GP's fitted values to share
its kernel exactly). ``r`` is linear in ``omega``, so ``L`` is strictly convex and L-BFGS finds
its unique minimum. The reward has no fixed scale or offset (only differences enter Eq. 11).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import minimize

from ordirl_batch.baselines import check_xy, preference_pairs
from ordirl_batch.errors import InputDataError
from ordirl_batch.model.data import check_X
from ordirl_batch.model.kernel import DEFAULT_KERNEL, get_kernel


def trex_loss(r: torch.Tensor, pairs: torch.Tensor, omega: torch.Tensor,
              lambda_: float) -> torch.Tensor:
    """Eq. (11): ``r (n,)`` rewards at the samples, ``pairs (m, 2)`` with ``(i, j)`` meaning
    ``o_i < o_j``, ``omega (n,)`` the parameters. Returns a scalar."""
    ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
    # -log(e^rj / (e^rj + e^ri)) = softplus(ri - rj), computed stably.  # Eq. (11)
    return torch.nn.functional.softplus(ri - rj).sum() + lambda_ * (omega @ omega)


class TrexGP:
    """T-REX reward on a GP (Eq. 11), with the ``fit`` / ``predict`` shape of :class:`OrdinalGP`.

    ``lengthscale``: float or ``(d,)``; ``None`` -> a tenth of each dimension's span in ``fit``.
    ``noise``: the pseudo-observation variance ``s^2`` (small: the mean nearly interpolates).
    ``kernel``: a name of ``model/kernel.py`` (``"matern32"``, ``"matern52"``, ``"rbf"``).
    """

    def __init__(self, lengthscale: float | np.ndarray | None = None, outputscale: float = 1.0,
                 lambda_: float = 1e-3, noise: float = 1e-4, max_iter: int = 1000,
                 kernel: str = DEFAULT_KERNEL):
        if lambda_ <= 0 or outputscale <= 0 or noise <= 0 or max_iter < 1:
            raise InputDataError(
                f"TrexGP: lambda_, outputscale, noise must be > 0 and max_iter >= 1, got "
                f"lambda_={lambda_}, outputscale={outputscale}, noise={noise}, max_iter={max_iter}")
        self.lengthscale = lengthscale
        self.outputscale = float(outputscale)
        self.lambda_ = float(lambda_)
        self.noise = float(noise)
        self.max_iter = int(max_iter)
        self.kernel = get_kernel(kernel)

    def _kernel(self, A: np.ndarray, B: np.ndarray) -> torch.Tensor:
        return self.kernel(torch.as_tensor(A), torch.as_tensor(B), self.lengthscale_,
                           self.outputscale)

    def fit(self, X: np.ndarray, y: np.ndarray) -> TrexGP:
        """``X (n, d)``, ``y (n,)`` integer tiers. Returns self."""
        X, y = check_xy(X, y, "TrexGP")
        if self.lengthscale is None:
            span = X.max(0) - X.min(0)
            ls = np.where(span > 0, span / 10.0, 1.0)
        else:
            ls = np.broadcast_to(np.asarray(self.lengthscale, dtype=np.float64), (X.shape[1],))
            if np.any(ls <= 0):
                raise InputDataError(f"TrexGP: lengthscale must be > 0, got {self.lengthscale}")
        self.lengthscale_ = torch.as_tensor(np.array(ls, dtype=np.float64))
        self.X_ = X
        self.pairs_ = preference_pairs(y)
        K = self._kernel(X, X)
        eye = torch.eye(X.shape[0], dtype=torch.float64)
        self.chol_ = torch.linalg.cholesky(K + self.noise * eye)
        # r_train = K (K + s^2 I)^{-1} omega = A omega
        A = K @ torch.cholesky_solve(eye, self.chol_)
        pairs = torch.as_tensor(self.pairs_)

        def fun(w: np.ndarray) -> tuple[float, np.ndarray]:
            omega = torch.tensor(w, dtype=torch.float64, requires_grad=True)
            loss = trex_loss(A @ omega, pairs, omega, self.lambda_)
            loss.backward()
            return float(loss.detach()), omega.grad.numpy().copy()

        res = minimize(fun, np.zeros(X.shape[0]), jac=True, method="L-BFGS-B",
                       options={"maxiter": self.max_iter, "gtol": 1e-10, "ftol": 1e-15})
        self.omega_ = res.x
        self.loss_ = float(res.fun)
        self.n_iter_ = int(res.nit)
        self.alpha_ = torch.cholesky_solve(torch.as_tensor(res.x)[:, None], self.chol_)[:, 0]
        return self

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GP posterior mean (the T-REX reward) and variance at ``X (m, d)``, each ``(m,)``."""
        if not hasattr(self, "omega_"):
            raise InputDataError("TrexGP: call fit before predict")
        X = check_X(X, self.X_.shape[1], "predict", "TrexGP")
        Ks = self._kernel(X, self.X_)
        mean = Ks @ self.alpha_
        v = torch.linalg.solve_triangular(self.chol_, Ks.T, upper=False)
        var = self.outputscale - (v * v).sum(0)
        return mean.numpy(), torch.clamp(var, min=0.0).numpy()
