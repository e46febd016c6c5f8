"""Explore by information: batches chosen to teach the reward model, not to score well.

Eq. (8)'s explore spends its samples where ``mu + kappa sigma`` is high, so it samples the good
region more densely than the rest of the latent box; the model's error over the whole box (the
Fig. 4 metric) then gains less than from uniform random points (``benchmarks/RESULTS.md``,
"Campaigns"). Two information criteria for the ordinal model, both closed form under the
predictive marginal ``f ~ N(mu(z), v(z))``:

* ``bald``: the mutual information between the tier label and the latent reward at ``z``
  (Houlsby et al. 2011, "Bayesian active learning by disagreement"),
  ``I(o; f | z) = H[p(o | z)] - E_f H[p(o | f)]``, with ``p(o | f)`` the cumulative probit of
  Eqs. (1)-(3) at the fitted thresholds and noise; the first term from ``predict_proba``, the
  expectation by Gauss-Hermite quadrature. It is high where the model is unsure of ``f`` *and* a
  label can tell (near a tier edge), low where ``f`` is far past the end tiers' edges (a label
  there is certain whatever ``f`` is).
* ``variance``: the latent variance ``v(z)`` alone (uncertainty sampling).

The batch is greedy as Algorithm 1's (``batch.select_batch``): after each pick the model is
conditioned on it with its most probable tier (the believer, hyperparameters fixed), which lowers
the information near the pick, and the picks keep ``min_separation`` (unit-box coordinates).
Each pick is the best of a scrambled Sobol set of the search box (no gradient steps: the
criteria are cheap and the latent spaces have 1-3 dimensions).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.special import ndtr

from ordirl_batch.acquisition.batch import BatchPick, BatchResult
from ordirl_batch.acquisition.box import SearchBox
from ordirl_batch.acquisition.ucb import UcbOptions
from ordirl_batch.constants import EXPLORE_RULES
from ordirl_batch.errors import InputDataError

RULES = tuple(r for r in EXPLORE_RULES if r != "eq8")  # eq8 is ucb.py's, with kappa.py
N_NODES = 32  # Gauss-Hermite nodes of E_f H[p(o | f)]
_TINY = 1e-300


def _entropy(P: np.ndarray) -> np.ndarray:
    """Entropy (nats) of each row of probabilities ``P (..., C)``, shape ``(...)``."""
    P = np.clip(P, 0.0, 1.0)
    return -np.sum(np.where(P > 0, P * np.log(np.maximum(P, _TINY)), 0.0), axis=-1)


def tier_probabilities(f: np.ndarray, thresholds: np.ndarray, sigma: float) -> np.ndarray:
    """``p(o = k | f)`` of Eqs. (1)-(3) at latent values ``f (...)``, shape ``(..., C)``:
    ``Phi((a_k - f) / sigma) - Phi((a_{k-1} - f) / sigma)``, ``a_{-1} = -inf``, ``a_{C-1} = inf``."""
    a = np.concatenate([[-np.inf], np.asarray(thresholds, dtype=np.float64), [np.inf]])
    cdf = ndtr((a - np.asarray(f, dtype=np.float64)[..., None]) / sigma)
    return np.diff(cdf, axis=-1)


def label_information(model, Z: np.ndarray, rule: str = "bald") -> np.ndarray:
    """The criterion ``rule`` at ``Z (m, q)``, shape ``(m,)`` (nats for ``bald``)."""
    if rule not in RULES:
        raise InputDataError(f"explore rule must be one of {RULES}, got {rule!r}")
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    mean, var = model.predict(Z)
    var = np.maximum(np.asarray(var, dtype=np.float64), 0.0)
    if rule == "variance":
        return var
    h = model.hyperparameters
    t, w = np.polynomial.hermite.hermgauss(N_NODES)
    f = mean[:, None] + np.sqrt(2.0 * var)[:, None] * t[None, :]  # (m, L)
    expected = _entropy(tier_probabilities(f, h["thresholds"], h["sigma"])) @ (w / np.sqrt(np.pi))
    marginal = _entropy(np.asarray(model.predict_proba(Z)))
    return np.maximum(marginal - expected, 0.0)  # I(o; f | z) >= 0 (quadrature error aside)


def select_information_batch(model, box: SearchBox, n: int, *, rule: str = "bald",
                             seed: int = 0, options: UcbOptions | None = None,
                             believer_max_iter: int | None = None) -> BatchResult:
    """``n`` picks maximising ``rule`` over Sobol points of ``box``, greedily with the believer.

    Returns the batch; each pick's ``mu``, ``sigma`` are the (conditioned) model's at the pick,
    ``kappa`` 0 and ``ucb`` the mean (no UCB is used), ``believed_tier`` the tier conditioned on.
    """
    if n < 1:
        raise InputDataError(f"batch size must be at least 1, got {n}")
    options = options or UcbOptions()
    m = 1 << int(np.ceil(np.log2(max(options.n_candidates, 2))))
    sobol = torch.quasirandom.SobolEngine(box.dim, scramble=True, seed=int(seed) % (1 << 62))
    U = sobol.draw(m, dtype=torch.float64).numpy()
    C = box.from_unit(U)
    free = np.ones(m, dtype=bool)
    picks: list[BatchPick] = []
    for s in range(n):
        if not free.any():
            raise InputDataError(f"no candidate is {options.min_separation} away from the "
                                 f"{s} pending points: lower min_separation")
        score = label_information(model, C, rule)
        i = int(np.flatnonzero(free)[np.argmax(score[free])])
        z = C[i:i + 1]
        mu, var = model.predict(z)
        tier = int(np.argmax(model.predict_proba(z)[0]))
        picks.append(BatchPick(index=s, z=C[i].copy(), mu=float(mu[0]),
                               sigma=float(np.sqrt(max(var[0], 0.0))), kappa=0.0,
                               ucb=float(mu[0]), believed_tier=tier))
        free &= np.linalg.norm(U - U[i], axis=1) >= options.min_separation
        if s < n - 1:
            model = model.condition_on(z, np.array([tier], dtype=np.int64),
                                       max_iter=believer_max_iter)
    return BatchResult(picks=tuple(picks), Z=np.stack([p.z for p in picks]))
