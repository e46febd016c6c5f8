"""The variational optimum of the full VGP for fixed hyperparameters, by natural-gradient steps.

For a factorising likelihood the optimal ``q(f)`` is the prior times Gaussian sites,
``q(f) ∝ N(f; c, K) prod_i exp(g_i f'_i - Lam_i f'_i^2 / 2)`` with ``f' = f - c``, so
``Sigma = (K^{-1} + Lam)^{-1}`` and ``mu' = Sigma g``. A natural-gradient step of the ELBO in the
sites' natural parameters is (Khan and Lin 2017, conjugate-computation VI)

    Lam <- (1 - rho) Lam + rho (-2 dE/dv),    g <- (1 - rho) g + rho (dE/dm - 2 dE/dv m)

with ``E`` the expected log-likelihood of the marginals ``(m, v)``. The ordinal likelihood is
log-concave, so ``-2 dE/dv > 0`` and the ELBO has one maximum; ``rho`` is halved whenever a step
would lower the ELBO. The first steps make fast progress from any start, where L-BFGS on the same
problem needs hundreds; the slow tail is left to L-BFGS-B (``fitting.solve_full``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ordirl_batch.model.likelihood import Gauss, OrdinalLikelihood


def site_posterior(K: Tensor, g: Tensor, Lam: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``(mu' (n,), Sigma (n, n), KL, log|B|)`` of the prior ``N(0, K)`` times the sites.

    ``B = I + Lam^{1/2} K Lam^{1/2}``; ``Sigma = K - K Lam^{1/2} B^{-1} Lam^{1/2} K``;
    ``KL = (tr B^{-1} + mu'^T K^{-1} mu' - n + log|B|) / 2``, with ``K^{-1} mu' = g - Lam mu'``.
    """
    n = K.shape[0]
    root = Lam.clamp_min(0.0).sqrt()
    eye = torch.eye(n, dtype=K.dtype)
    L_B = torch.linalg.cholesky(eye + root.unsqueeze(-1) * K * root.unsqueeze(-2))
    A = torch.linalg.solve_triangular(L_B, root.unsqueeze(-1) * K, upper=False)
    Sigma = K - A.transpose(-1, -2) @ A
    mu = Sigma @ g
    alpha = g - Lam * mu  # K^{-1} mu'
    L_B_inv = torch.linalg.solve_triangular(L_B, eye, upper=False)
    logdet_B = 2.0 * torch.log(torch.diagonal(L_B)).sum()
    kl = 0.5 * (L_B_inv.pow(2).sum() + alpha @ mu - n + logdet_B)
    return mu, Sigma, kl, logdet_B


def _ell_and_grads(lik: OrdinalLikelihood, y: Tensor, c: float, m: Tensor,
                   v: Tensor) -> tuple[float, Tensor, Tensor]:
    with torch.enable_grad():
        m = m.detach().requires_grad_(True)
        v = v.detach().requires_grad_(True)
        ell = lik.expected_log_prob(y, Gauss(m + c, v)).sum()
        gm, gv = torch.autograd.grad(ell, (m, v))
    return float(ell.detach()), gm, gv


def solve_sites(lik: OrdinalLikelihood, y: Tensor, c: float, K: Tensor, g: Tensor, Lam: Tensor,
                max_iter: int = 200, tol: float = 1e-9) -> tuple[Tensor, Tensor, float]:
    """Natural-gradient steps from the sites ``(g, Lam)`` (each ``(n,)``) to the optimum.

    Returns the sites and the ELBO there. ``K`` includes the jitter; all float64, no graph.
    """
    with torch.no_grad():
        mu, Sigma, kl, _ = site_posterior(K, g, Lam)
    v = torch.diagonal(Sigma).clamp_min(1e-12)
    ell, gm, gv = _ell_and_grads(lik, y, c, mu, v)
    elbo, rho = ell - float(kl), 1.0
    for _ in range(max_iter):
        Lam_t = -2.0 * gv
        g_t = gm + Lam_t * mu
        Lam_new = (1 - rho) * Lam + rho * Lam_t
        g_new = (1 - rho) * g + rho * g_t
        with torch.no_grad():
            mu_n, Sigma_n, kl_n, _ = site_posterior(K, g_new, Lam_new)
        v_n = torch.diagonal(Sigma_n).clamp_min(1e-12)
        ell_n, gm_n, gv_n = _ell_and_grads(lik, y, c, mu_n, v_n)
        elbo_n = ell_n - float(kl_n)
        if elbo_n < elbo - 1e-12 and rho > 1e-3:
            rho *= 0.5  # the step overshot: shorter steps, same start
            continue
        step = max(float((Lam_new - Lam).abs().max()), float((g_new - g).abs().max()))
        g, Lam, mu, gm, gv, elbo = g_new, Lam_new, mu_n, gm_n, gv_n, elbo_n
        rho = min(1.0, 1.5 * rho)
        if step < tol:
            break
    return g, Lam, elbo


def sites_to_oa(K: Tensor, g: Tensor, Lam: Tensor) -> tuple[Tensor, Tensor]:
    """Opper and Archambeau's ``(a, lam)``: ``mu' = K a``, ``Sigma = (K^-1 + diag(lam^2))^-1``."""
    mu, _, _, _ = site_posterior(K, g, Lam)
    return g - Lam * mu, Lam.clamp_min(0.0).sqrt()


def oa_to_sites(K: Tensor, alpha: Tensor, lam: Tensor) -> tuple[Tensor, Tensor]:
    """The inverse of :func:`sites_to_oa`: ``Lam = lam^2``, ``g = a + Lam K a``."""
    Lam = lam.pow(2)
    return alpha + Lam * (K @ alpha), Lam
