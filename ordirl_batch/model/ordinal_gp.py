"""The ordinal GP reward model ``r(z)`` of Sec. II-B: a variational GP with the ordinal likelihood.

Up to ``max_full`` labels the inducing inputs are the training inputs (GPflow's VGP, which the paper
used [17]); above, ``n_inducing`` learned inducing inputs (SVGP) keep the cost linear in the data.
Kernel: Matern 3/2 with ARD lengthscales initialised at a tenth of each input dimension's span
(Sec. IV). Prior mean: the middle tier ``(C - 1)/2``, so that neither end tier is the default.
Hyperparameters and variational parameters are fitted jointly by L-BFGS-B from several seeded
starts, with log-normal priors and bounds on the output scale and lengthscales (the overshoot
outside the end tiers is the main error in small data, ``../shared/DESIGN.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ordirl_batch.constants import DEFAULT_SIGMA
from ordirl_batch.errors import InputDataError, ModelError
from ordirl_batch.model import variational as V
from ordirl_batch.model.data import check_hyperparameters, check_X, check_xy
from ordirl_batch.model.likelihood import OrdinalLikelihood
from ordirl_batch.model.params import Packing, hyper_bounds, hyper_log_prior

F64 = torch.float64


@dataclass
class _Gauss:
    """A diagonal Gaussian with ``.mean`` and ``.variance`` (what the quadrature reads)."""

    mean: Tensor
    variance: Tensor


class OrdinalGP:
    """Ordinal variational GP over inputs ``X`` of shape ``(n, d)`` and tiers ``y`` in ``0..C-1``.

    Args:
        n_classes: number of tiers ``C``.
        sigma: probit noise (Sec. IV: 0.25); ``hyperparameters["sigma"]`` wins when given.
        seed: seeds the restarts and the choice of initial inducing inputs.
        hyperparameters: a dict as returned by :attr:`hyperparameters`; when given, those values
            are held fixed and only the variational parameters are fitted.
        n_restarts: starts of the hyperparameter fit (the first at the paper's initialisation).
        max_iter: L-BFGS-B iterations per start.
        max_full: largest training set fitted as a full VGP; above it, sparse SVGP.
        n_inducing: inducing inputs of the sparse model.
        condition_max_iter: L-BFGS-B iterations of :meth:`condition_on`.
        num_quadrature: Gauss-Hermite nodes of the expected log-likelihood.
    """

    def __init__(
        self,
        n_classes: int,
        sigma: float = DEFAULT_SIGMA,
        seed: int = 0,
        *,
        hyperparameters: dict[str, Any] | None = None,
        n_restarts: int = 3,
        max_iter: int = 500,
        max_full: int = 300,
        n_inducing: int = 100,
        condition_max_iter: int = 200,
        num_quadrature: int = 20,
    ) -> None:
        if hyperparameters is not None:
            sigma = float(hyperparameters.get("sigma", sigma))
        self.likelihood = OrdinalLikelihood(n_classes, sigma, num_quadrature)
        self.n_classes, self.sigma, self.seed = int(n_classes), float(sigma), int(seed)
        self.fixed = None if hyperparameters is None else dict(hyperparameters)
        self.n_restarts, self.max_iter = max(1, int(n_restarts)), int(max_iter)
        self.max_full, self.n_inducing = int(max_full), int(n_inducing)
        self.condition_max_iter, self.num_quadrature = int(condition_max_iter), int(num_quadrature)
        self.prior_mean = 0.5 * (self.n_classes - 1)
        self.elbo: float | None = None
        self._fitted = False

    # --- options shared by copies ----------

    def _options(self) -> dict[str, Any]:
        return dict(
            n_restarts=self.n_restarts,
            max_iter=self.max_iter,
            max_full=self.max_full,
            n_inducing=self.n_inducing,
            condition_max_iter=self.condition_max_iter,
            num_quadrature=self.num_quadrature,
        )

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """``{"lengthscale": [d floats], "outputscale", "mean", "sigma", "n_classes"}``."""
        self._require_fit()
        return {
            "lengthscale": self._ls.tolist(),
            "outputscale": float(self._os),
            "mean": self._mean,
            "sigma": self.sigma,
            "n_classes": self.n_classes,
        }

    @property
    def sparse(self) -> bool:
        """True when fitted with learned inducing inputs (more than ``max_full`` labels)."""
        self._require_fit()
        return self._sparse

    # --- fitting ----------

    def fit(self, X: np.ndarray, y: np.ndarray) -> OrdinalGP:
        """Fit to ``X`` ``(n, d)`` and integer tiers ``y`` ``(n,)``; returns ``self``."""
        X, y = check_xy(X, y, self.n_classes)
        self._X, self._y = torch.as_tensor(X, dtype=F64), torch.as_tensor(y)
        n, d = X.shape
        span = X.max(0) - X.min(0)
        self._span = np.where(span > 0, span, 1.0)
        self._sparse = n > self.max_full
        rng = np.random.default_rng(self.seed)
        M = min(self.n_inducing, n) if self._sparse else n
        Zu0 = X[np.sort(rng.choice(n, M, replace=False))] if self._sparse else X
        pack = Packing(M, d, learn_hyper=self.fixed is None, learn_inducing=self._sparse)
        if self.fixed is not None:
            ls, s, self._mean = check_hyperparameters(self.fixed, d)
            starts = [(np.log(ls), math.log(s))]
        else:
            self._mean = self.prior_mean
            s0 = self._outputscale_centre()
            starts = [(np.log(self._span / 10.0), math.log(s0))]  # Sec. IV initialisation
            for _ in range(self.n_restarts - 1):
                starts.append(
                    (
                        np.log(self._span * np.exp(rng.uniform(np.log(0.05), np.log(0.5), size=d))),
                        math.log(s0) + rng.uniform(-1.0, 1.0),
                    )
                )
        best = None
        for log_ls, log_os in starts:
            q_mu, q_sqrt = np.zeros(M), np.eye(M)
            # Variational parameters first with the start's hyperparameters, then everything.
            x, _ = self._optimise(
                pack,
                pack.pack(q_mu, q_sqrt, Zu0, log_ls, log_os, fixed=True),
                log_ls,
                log_os,
                Zu0,
                self.max_iter // 4 + 1,
                fixed_hyper=True,
            )
            q_mu, q_sqrt, Zu, _, _ = pack.unpack_np(x, Zu0, log_ls, log_os, fixed=True)
            if pack.learn_hyper:
                x, f = self._optimise(
                    pack,
                    pack.pack(q_mu, q_sqrt, Zu, log_ls, log_os),
                    log_ls,
                    log_os,
                    Zu,
                    self.max_iter,
                )
                result = pack.unpack_np(x, Zu, log_ls, log_os)
            else:
                f = self._loss(pack, torch.as_tensor(x), log_ls, log_os, Zu0, True).item()
                result = (q_mu, q_sqrt, Zu, log_ls, log_os)
            if best is None or f < best[0]:
                best = (f, result)
        q_mu, q_sqrt, Zu, log_ls, log_os = best[1]
        self._set_state(q_mu, q_sqrt, Zu, np.exp(log_ls), math.exp(log_os))
        return self

    def _outputscale_centre(self) -> float:
        """The prior's median output scale: a standard deviation of half the tier range."""
        return max(0.25, (0.5 * (self.n_classes - 1)) ** 2)

    def _loss(
        self,
        pack: Packing,
        x: Tensor,
        log_ls: np.ndarray,
        log_os: float,
        Zu: np.ndarray,
        fixed_hyper: bool,
    ) -> Tensor:
        """Minus (ELBO + log prior of the hyperparameters) at the flat parameters ``x``."""
        q_mu, q_sqrt, Zu_t, log_ls_t, log_os_t = pack.unpack(x, Zu, log_ls, log_os, fixed_hyper)
        elbo = self._elbo(q_mu, q_sqrt, Zu_t, torch.exp(log_ls_t), torch.exp(log_os_t))
        if fixed_hyper or self.fixed is not None:
            return -elbo
        return -(elbo + hyper_log_prior(log_ls_t, log_os_t, self._span, self._outputscale_centre()))

    def _elbo(self, q_mu: Tensor, q_sqrt: Tensor, Zu: Tensor, ls: Tensor, s: Tensor) -> Tensor:
        """``sum_i E_q[log p(y_i | f_i)] - KL(q(u) || p(u))``."""
        L = V.chol_kuu(Zu, ls, s)
        if self._sparse:
            fm, fv = V.marginals(self._X, Zu, L, q_mu, q_sqrt, ls, s)
        else:
            fm, fv = V.marginals_at_inducing(L, q_mu, q_sqrt)
        ell = self.likelihood.expected_log_prob(self._y, _Gauss(fm + self._mean, fv))
        return ell.sum() - V.kl_whitened(q_mu, q_sqrt)

    def _optimise(
        self,
        pack: Packing,
        x0: np.ndarray,
        log_ls: np.ndarray,
        log_os: float,
        Zu: np.ndarray,
        max_iter: int,
        fixed_hyper: bool = False,
    ) -> tuple[np.ndarray, float]:
        from ordirl_batch.model.optim import lbfgsb

        bounds = pack.bounds(hyper_bounds(self._span, self._outputscale_centre()), fixed_hyper)
        return lbfgsb(
            lambda x: self._loss(pack, x, log_ls, log_os, Zu, fixed_hyper), x0, bounds, max_iter
        )

    def _set_state(self, q_mu: Any, q_sqrt: Any, Zu: Any, ls: Any, s: Any) -> None:
        """Store the fitted parameters (arrays or tensors; ``ls`` and ``s`` not in log space)."""
        self._q_mu, self._q_sqrt = (
            torch.as_tensor(q_mu, dtype=F64),
            torch.as_tensor(q_sqrt, dtype=F64),
        )
        self._Zu = torch.as_tensor(Zu, dtype=F64)
        self._ls = torch.as_tensor(ls, dtype=F64)
        self._os = torch.as_tensor(s, dtype=F64)
        self._L = V.chol_kuu(self._Zu, self._ls, self._os)
        with torch.no_grad():
            self.elbo = float(self._elbo(self._q_mu, self._q_sqrt, self._Zu, self._ls, self._os))
        self._fitted = True

    # --- the kriging believer ----------

    def condition_on(self, X_new: np.ndarray, y_new: np.ndarray) -> OrdinalGP:
        """A new fitted model with ``(X_new, y_new)`` added, hyperparameters held fixed.

        Only the variational parameters are re-optimised, warm-started from this model's posterior
        over the enlarged set of inputs. The sparse/full choice of this model is kept.
        """
        self._require_fit()
        from ordirl_batch.model.optim import lbfgsb

        X_new, y_new = check_xy(X_new, y_new, self.n_classes, min_classes=1, name="condition_on")
        check_X(X_new, self._X.shape[1], "condition_on")
        opts = self._options() | {"max_iter": self.condition_max_iter}
        new = OrdinalGP(
            self.n_classes, self.sigma, self.seed, hyperparameters=self.hyperparameters, **opts
        )
        new.condition_max_iter = self.condition_max_iter
        new._X = torch.cat([self._X, torch.as_tensor(X_new, dtype=F64)])
        new._y = torch.cat([self._y, torch.as_tensor(y_new)])
        new._span, new._sparse, new._mean = self._span, self._sparse, self._mean
        log_ls, log_os = np.log(self._ls.numpy()), math.log(float(self._os))
        if self._sparse:
            q_mu, q_sqrt, Zu = self._q_mu, self._q_sqrt, self._Zu
        else:
            Zu = new._X
            with torch.no_grad():
                mean, cov = V.joint(
                    Zu, self._Zu, self._L, self._q_mu, self._q_sqrt, self._ls, self._os
                )
                q_mu, q_sqrt = V.whiten(mean, cov, V.chol_kuu(Zu, self._ls, self._os))
        M, d = Zu.shape
        pack = Packing(M, d, learn_hyper=False, learn_inducing=False)
        x0 = pack.pack(q_mu.numpy(), q_sqrt.numpy(), Zu.numpy(), log_ls, log_os, fixed=True)
        x, _ = lbfgsb(
            lambda x: new._loss(pack, x, log_ls, log_os, Zu.numpy(), True),
            x0,
            pack.bounds(None, True),
            self.condition_max_iter,
        )
        q_mu, q_sqrt, _, _, _ = pack.unpack_np(x, Zu.numpy(), log_ls, log_os, fixed=True)
        new._set_state(q_mu, q_sqrt, Zu, self._ls, self._os)
        return new

    # --- prediction ----------

    def posterior_torch(self, Z: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and variance of the latent reward at ``Z`` ``(m, d)`` float64, each ``(m,)``.

        Differentiable with respect to ``Z`` (the fitted parameters are constants here).
        """
        self._require_fit()
        d = self._X.shape[1]
        if not torch.is_tensor(Z) or Z.dtype != F64 or Z.dim() != 2 or Z.shape[1] != d:
            raise InputDataError(
                f"posterior_torch: Z must be a float64 tensor of shape (m, {d}), "
                f"got {getattr(Z, 'dtype', type(Z))} {tuple(getattr(Z, 'shape', ()))}"
            )
        mean, var = V.marginals(Z, self._Zu, self._L, self._q_mu, self._q_sqrt, self._ls, self._os)
        return mean + self._mean, var

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of the latent reward at ``X`` ``(m, d)``, each ``(m,)``."""
        self._require_fit()
        X = check_X(X, self._X.shape[1])
        with torch.no_grad():
            mean, var = self.posterior_torch(torch.as_tensor(X, dtype=F64))
        return mean.numpy(), var.numpy()

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Closed-form tier probabilities at ``X``, shape ``(m, C)``; rows sum to 1."""
        mean, var = self.predict(X)
        with torch.no_grad():
            logp = self.likelihood.marginal_log_probs(torch.as_tensor(mean), torch.as_tensor(var))
        return logp.exp().numpy()

    def expected_tier(self, X: np.ndarray) -> np.ndarray:
        """``E[o] = sum_k k p(o = k)`` at ``X``, shape ``(m,)``."""
        return self.predict_proba(X) @ np.arange(self.n_classes, dtype=np.float64)

    def log_predictive(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``log p(o = y_i | x_i)`` under the predictive marginal, shape ``(m,)``."""
        X, y = check_xy(X, y, self.n_classes, min_classes=1, name="log_predictive")
        mean, var = self.predict(X)
        with torch.no_grad():
            lp = self.likelihood.log_marginal(
                torch.as_tensor(y), _Gauss(torch.as_tensor(mean), torch.as_tensor(var))
            )
        return lp.numpy()

    def _require_fit(self) -> None:
        if not self._fitted:
            raise ModelError("OrdinalGP: call fit(X, y) before using the model")

    # --- state ----------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the fitted model (tensors and plain values only)."""
        self._require_fit()
        return {
            "n_classes": self.n_classes,
            "sigma": self.sigma,
            "seed": self.seed,
            "options": self._options(),
            "hyperparameters": self.hyperparameters,
            "sparse": self._sparse,
            "span": self._span.tolist(),
            "X": self._X.clone(),
            "y": self._y.clone(),
            "Zu": self._Zu.clone(),
            "q_mu": self._q_mu.clone(),
            "q_sqrt": self._q_sqrt.clone(),
            "lengthscale": self._ls.clone(),
            "outputscale": self._os.clone(),
            "elbo": self.elbo,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> OrdinalGP:
        """The fitted model saved by :meth:`state_dict` (predictions are identical)."""
        gp = cls(state["n_classes"], state["sigma"], state["seed"], **state["options"])
        gp._X, gp._y = state["X"].to(F64), state["y"].long()
        gp._span, gp._sparse = np.asarray(state["span"]), bool(state["sparse"])
        gp._mean = float(state["hyperparameters"]["mean"])
        gp._set_state(
            state["q_mu"], state["q_sqrt"], state["Zu"], state["lengthscale"], state["outputscale"]
        )
        return gp
