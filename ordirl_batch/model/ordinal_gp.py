"""The ordinal GP reward model ``r(z)`` of Sec. II-B: a variational GP with the ordinal likelihood.

Up to ``max_full`` labels the inducing inputs are the training inputs (GPflow's VGP, which the
paper used [17], fitted in Opper and Archambeau's form); above, ``n_inducing`` learned inducing
inputs (SVGP) keep the cost linear in the data. Kernel: Matern 3/2 with ARD lengthscales
initialised at a tenth of each input dimension's span (Sec. IV). Prior mean: the middle tier
``(C - 1)/2``, so that neither end tier is the default. Full VGP: L-BFGS-B over the
hyperparameters on the profiled ELBO (the variational part solved inside each evaluation by
natural-gradient CVI steps, then polished); sparse SVGP: hyperparameters and variational
parameters jointly by L-BFGS-B. Both from several seeded starts, with log-normal priors and
bounds on the output scale and lengthscales (the overshoot outside the end tiers is the main
error in small data, ``../shared/DESIGN.md``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ordirl_batch.constants import DEFAULT_SIGMA
from ordirl_batch.errors import InputDataError, ModelError
from ordirl_batch.model import cvi as CVI
from ordirl_batch.model import fitting as FT
from ordirl_batch.model import variational as V
from ordirl_batch.model.data import check_hyperparameters, check_X, check_xy
from ordirl_batch.model.likelihood import Gauss, OrdinalLikelihood
from ordirl_batch.model.optim import single_thread
from ordirl_batch.model.params import Packing

F64 = torch.float64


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

    def __init__(self, n_classes: int, sigma: float = DEFAULT_SIGMA, seed: int = 0, *,
                 hyperparameters: dict[str, Any] | None = None, n_restarts: int = 2,
                 max_iter: int = 200, max_full: int = 300, n_inducing: int = 100,
                 condition_max_iter: int = 50, num_quadrature: int = 20) -> None:
        if hyperparameters is not None:
            sigma = float(hyperparameters.get("sigma", sigma))
        self.likelihood = OrdinalLikelihood(n_classes, sigma, num_quadrature)
        self.n_classes, self.sigma, self.seed = int(n_classes), float(sigma), int(seed)
        self.fixed = None if hyperparameters is None else dict(hyperparameters)
        self.n_restarts, self.max_iter = max(1, int(n_restarts)), int(max_iter)
        self.max_full, self.n_inducing = int(max_full), int(n_inducing)
        self.condition_max_iter, self.num_quadrature = int(condition_max_iter), int(num_quadrature)
        self.elbo: float | None = None
        self._fitted = False

    def _options(self) -> dict[str, Any]:
        return dict(n_restarts=self.n_restarts, max_iter=self.max_iter, max_full=self.max_full,
                    n_inducing=self.n_inducing, condition_max_iter=self.condition_max_iter,
                    num_quadrature=self.num_quadrature)

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """``{"lengthscale": [d floats], "outputscale", "mean", "sigma", "n_classes"}``."""
        self._require_fit()
        return {"lengthscale": self._ls.tolist(), "outputscale": float(self._os),
                "mean": self._pb.mean, "sigma": self.sigma, "n_classes": self.n_classes}

    @property
    def sparse(self) -> bool:
        """True when fitted with learned inducing inputs (more than ``max_full`` labels)."""
        self._require_fit()
        return self._kind == "whitened"

    @property
    def n_train(self) -> int:
        self._require_fit()
        return int(self._pb.X.shape[0])

    # --- fitting ----------

    def _problem(self, X: np.ndarray, y: np.ndarray, mean: float,
                 span: np.ndarray | None = None) -> FT.Problem:
        if span is None:
            span = X.max(0) - X.min(0)
            span = np.where(span > 0, span, 1.0)
        s0 = ((self.n_classes - 1) / 4.0) ** 2  # prior median sd: a quarter of the tier range
        return FT.Problem(torch.as_tensor(X, dtype=F64), torch.as_tensor(y, dtype=torch.int64),
                          self.likelihood, float(mean), span, s0, self.fixed is None)

    def fit(self, X: np.ndarray, y: np.ndarray) -> OrdinalGP:
        """Fit to ``X`` ``(n, d)`` and integer tiers ``y`` ``(n,)``; returns ``self``."""
        with single_thread():
            return self._fit(X, y)

    def _fit(self, X: np.ndarray, y: np.ndarray) -> OrdinalGP:
        X, y = check_xy(X, y, self.n_classes)
        n, d = X.shape
        rng = np.random.default_rng(self.seed)
        if self.fixed is not None:
            ls, s, mean = check_hyperparameters(self.fixed, d)
            pb = self._problem(X, y, mean)
            starts = [(np.log(ls), math.log(s))]
        else:
            pb = self._problem(X, y, 0.5 * (self.n_classes - 1))
            starts = FT.starts_for(pb.span, pb.s0, self.n_restarts, rng)
        sparse = n > self.max_full
        if not sparse and self.fixed is not None:
            alpha, lam = FT.solve_full(pb, torch.as_tensor(ls, dtype=F64),
                                       torch.tensor(s, dtype=F64),
                                       max_iter=self.max_iter)
            self._set_state(pb, "oa", alpha, lam, X, ls, s)
            return self
        if not sparse:
            best = FT.fit_full(pb, starts, self.max_iter)
            self._set_state(pb, "oa", best.v1, best.v2, X, np.exp(best.log_ls),
                            math.exp(best.log_os))
            return self
        M = min(self.n_inducing, n)
        Zu0 = X[np.sort(rng.choice(n, M, replace=False))]
        pack = Packing(M, d, learn_hyper=self.fixed is None, learn_inducing=True)
        best = FT.fit_from_starts(pb, pack, Zu0, starts, self.max_iter)
        ls_s = (np.exp(best.log_ls), math.exp(best.log_os))
        if self.fixed is not None:
            ls_s = (ls, s)  # exactly as given
        self._set_state(pb, pack.kind, best.v1, best.v2, best.Zu, *ls_s)
        return self

    def _set_state(self, pb: FT.Problem, kind: str, v1: Any, v2: Any, Zu: Any, ls: Any,
                   s: Any) -> None:
        """Store the fitted parameters (``ls`` and ``s`` not in log space) and the whitened form
        used for prediction."""
        self._pb, self._kind = pb, kind
        self._v1, self._v2 = torch.as_tensor(v1, dtype=F64), torch.as_tensor(v2, dtype=F64)
        self._Zu = torch.as_tensor(Zu, dtype=F64)
        self._ls, self._os = torch.as_tensor(ls, dtype=F64), torch.as_tensor(s, dtype=F64)
        with torch.no_grad():
            self._L = V.chol_kuu(self._Zu, self._ls, self._os)
            self._q_mu, self._q_sqrt = FT.to_whitened(pb, kind, self._v1, self._v2, self._Zu,
                                                      self._ls, self._os)
            self.elbo = float(FT.elbo(pb, kind, self._v1, self._v2, self._Zu, self._ls, self._os))
        self._fitted = True

    # --- the kriging believer ----------

    def condition_on(self, X_new: np.ndarray, y_new: np.ndarray,
                     max_iter: int | None = None) -> OrdinalGP:
        """A new fitted model with ``(X_new, y_new)`` added, hyperparameters held fixed.

        Only the variational parameters are re-optimised (at most ``max_iter`` steps, by default
        ``condition_max_iter``),
        warm-started from this model's posterior: for the full VGP, the new points start with a
        near-zero site precision, which is this model's predictive distribution there. The
        sparse model keeps its inducing inputs.
        """
        with single_thread():
            return self._condition_on(X_new, y_new, max_iter)

    def _condition_on(self, X_new: np.ndarray, y_new: np.ndarray,
                      max_iter: int | None) -> OrdinalGP:
        self._require_fit()
        X_new, y_new = check_xy(X_new, y_new, self.n_classes, min_classes=1, name="condition_on")
        check_X(X_new, self._pb.X.shape[1], "condition_on")
        new = OrdinalGP(self.n_classes, self.sigma, self.seed,
                        hyperparameters=self.hyperparameters, **self._options())
        X = np.vstack([self._pb.X.numpy(), X_new])
        y = np.concatenate([self._pb.y.numpy(), y_new])
        pb = new._problem(X, y, self._pb.mean, self._pb.span)
        m = X_new.shape[0]
        budget = self.condition_max_iter if max_iter is None else int(max_iter)
        if self._kind == "oa":
            with torch.no_grad():
                K_old = FT.kernel_with_jitter(self._pb.X, self._ls, self._os)
                g, Lam = CVI.oa_to_sites(K_old, self._v1, self._v2)
            # The new points enter with zero sites: the start is this model's predictive.
            zeros = torch.zeros(m, dtype=F64)
            alpha, lam = FT.solve_full(pb, self._ls, self._os, torch.cat([g, zeros]),
                                       torch.cat([Lam, zeros]), budget)
            new._set_state(pb, "oa", alpha, lam, X, self._ls, self._os)
            return new
        v1, v2, Zu = self._v1.numpy(), self._v2.numpy(), self._Zu.numpy()
        log_ls, log_os = np.log(self._ls.numpy()), math.log(float(self._os))
        pack = Packing(Zu.shape[0], X.shape[1], learn_hyper=False, learn_inducing=False)
        x0 = pack.pack(v1, v2, Zu, log_ls, log_os, fixed=True)
        x, _ = FT.optimise(pb, pack, x0, Zu, log_ls, log_os, budget, fixed=True)
        v1, v2, _, _, _ = pack.unpack_np(x, Zu, log_ls, log_os, fixed=True)
        new._set_state(pb, self._kind, v1, v2, Zu, self._ls, self._os)
        return new

    # --- prediction ----------

    def posterior_torch(self, Z: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and variance of the latent reward at ``Z`` ``(m, d)`` float64, each ``(m,)``.

        Differentiable with respect to ``Z`` (the fitted parameters are constants here).
        """
        self._require_fit()
        d = self._pb.X.shape[1]
        if not torch.is_tensor(Z) or Z.dtype != F64 or Z.dim() != 2 or Z.shape[1] != d:
            raise InputDataError(
                f"posterior_torch: Z must be a float64 tensor of shape (m, {d}), "
                f"got {getattr(Z, 'dtype', type(Z))} {tuple(getattr(Z, 'shape', ()))}"
            )
        mean, var = V.marginals(Z, self._Zu, self._L, self._q_mu, self._q_sqrt, self._ls, self._os)
        return mean + self._pb.mean, var

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of the latent reward at ``X`` ``(m, d)``, each ``(m,)``."""
        self._require_fit()
        X = check_X(X, self._pb.X.shape[1])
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
                torch.as_tensor(y), Gauss(torch.as_tensor(mean), torch.as_tensor(var))
            )
        return lp.numpy()

    def _require_fit(self) -> None:
        if not self._fitted:
            raise ModelError("OrdinalGP: call fit(X, y) before using the model")

    # --- state ----------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the fitted model (tensors and plain values only)."""
        self._require_fit()
        return {"n_classes": self.n_classes, "sigma": self.sigma, "seed": self.seed,
                "options": self._options(), "hyperparameters": self.hyperparameters,
                "kind": self._kind, "span": self._pb.span.tolist(), "X": self._pb.X.clone(),
                "y": self._pb.y.clone(), "Zu": self._Zu.clone(), "v1": self._v1.clone(),
                "v2": self._v2.clone(), "lengthscale": self._ls.clone(),
                "outputscale": self._os.clone(), "elbo": self.elbo}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> OrdinalGP:
        """The fitted model saved by :meth:`state_dict` (predictions are identical)."""
        gp = cls(state["n_classes"], state["sigma"], state["seed"], **state["options"])
        gp.fixed = dict(state["hyperparameters"])
        pb = gp._problem(state["X"].numpy(), state["y"].numpy(),
                         state["hyperparameters"]["mean"], np.asarray(state["span"]))
        gp._set_state(pb, state["kind"], state["v1"], state["v2"], state["Zu"],
                      state["lengthscale"], state["outputscale"])
        return gp
