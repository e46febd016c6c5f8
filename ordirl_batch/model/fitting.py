"""The objective of the reward model's fit and its optimisation from several starts.

``loss = -(ELBO + log prior of the hyperparameters)``; the ELBO is
``sum_i E_q[log p(y_i | f_i)] - KL(q || p)`` with the ordinal likelihood of Eqs. (1)-(3).
Two parametrisations of ``q``: the full VGP in Opper and Archambeau's form (``kind="oa"``) and the
whitened sparse SVGP (``kind="whitened"``); both are stored whitened for prediction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ordirl_batch.model import cvi as CVI
from ordirl_batch.model import variational as V
from ordirl_batch.model.kernel import matern32
from ordirl_batch.model.likelihood import Gauss, OrdinalLikelihood
from ordirl_batch.model.optim import lbfgsb
from ordirl_batch.model.params import Packing, hyper_bounds, hyper_log_prior

F64 = torch.float64


@dataclass
class Problem:
    """Training data and fixed settings: ``X`` ``(n, d)`` float64, ``y`` ``(n,)`` int64 tensors."""

    X: Tensor
    y: Tensor
    likelihood: OrdinalLikelihood
    mean: float  # constant prior mean
    span: np.ndarray  # (d,) per-dimension span of X (1 where constant)
    s0: float  # median of the output scale's prior
    with_prior: bool  # False when the hyperparameters are given and held fixed


def kernel_with_jitter(X: Tensor, ls: Tensor, s: Tensor) -> Tensor:
    """``K(X, X) + jitter I`` (the same jitter as :func:`variational.chol_kuu`)."""
    return matern32(X, X, ls, s) + V.JITTER * s * torch.eye(X.shape[0], dtype=X.dtype)


def elbo(pb: Problem, kind: str, v1: Tensor, v2: Tensor, Zu: Tensor, ls: Tensor,
         s: Tensor) -> Tensor:
    """``sum_i E_q[log p(y_i | f_i)] - KL(q || p)`` for either parametrisation."""
    if kind == "oa":
        fm, fv, kl, _ = V.oa_posterior(kernel_with_jitter(pb.X, ls, s), v1, v2)
    else:
        L = V.chol_kuu(Zu, ls, s)
        if Zu is pb.X or (Zu.shape == pb.X.shape and torch.equal(Zu, pb.X)):
            fm, fv = V.marginals_at_inducing(L, v1, v2)
        else:
            fm, fv = V.marginals(pb.X, Zu, L, v1, v2, ls, s)
        kl = V.kl_whitened(v1, v2)
    ell = pb.likelihood.expected_log_prob(pb.y, Gauss(fm + pb.mean, fv))
    return ell.sum() - kl


def loss(pb: Problem, pack: Packing, x: Tensor, Zu: np.ndarray, log_ls: np.ndarray,
         log_os: float, fixed: bool) -> Tensor:
    """Minus (ELBO + log prior) at the flat vector ``x`` (the prior only when it is fitted)."""
    v1, v2, Zu_t, log_ls_t, log_os_t = pack.unpack(x, Zu, log_ls, log_os, fixed)
    value = elbo(pb, pack.kind, v1, v2, Zu_t, torch.exp(log_ls_t), torch.exp(log_os_t))
    if pb.with_prior and not fixed:
        value = value + hyper_log_prior(log_ls_t, log_os_t, pb.span, pb.s0)
    return -value


def optimise(pb: Problem, pack: Packing, x0: np.ndarray, Zu: np.ndarray, log_ls: np.ndarray,
             log_os: float, max_iter: int, fixed: bool) -> tuple[np.ndarray, float]:
    """L-BFGS-B on :func:`loss` from ``x0``; the hyperparameters stay at ``(log_ls, log_os)``
    when ``fixed``."""
    bounds = pack.bounds(None if fixed else hyper_bounds(pb.span, pb.s0), fixed)
    return lbfgsb(lambda x: loss(pb, pack, x, Zu, log_ls, log_os, fixed), x0, bounds, max_iter)


@dataclass
class Fitted:
    """The raw result of a fit: variational block, inducing inputs, hyperparameters, loss."""

    v1: np.ndarray
    v2: np.ndarray
    Zu: np.ndarray
    log_ls: np.ndarray
    log_os: float
    loss: float


def fit_from_starts(pb: Problem, pack: Packing, Zu0: np.ndarray,
                    starts: list[tuple[np.ndarray, float]], max_iter: int) -> Fitted:
    """Joint fit (used for the sparse SVGP). Each start: the variational block alone (a quarter
    of the budget; all of it when the hyperparameters are fixed), then everything jointly; the
    start with the lowest loss wins (ties go to the earlier start)."""
    best: Fitted | None = None
    for log_ls, log_os in starts:
        v1, v2 = pack.initial()
        x = pack.pack(v1, v2, Zu0, log_ls, log_os, fixed=True)
        budget = max_iter // 4 + 1 if pack.learn_hyper else max_iter
        x, f = optimise(pb, pack, x, Zu0, log_ls, log_os, budget, fixed=True)
        v1, v2, Zu, _, _ = pack.unpack_np(x, Zu0, log_ls, log_os, fixed=True)
        if pack.learn_hyper:
            x, f = optimise(pb, pack, pack.pack(v1, v2, Zu, log_ls, log_os), Zu, log_ls, log_os,
                            max_iter, fixed=False)
            v1, v2, Zu, log_ls, log_os = pack.unpack_np(x, Zu, log_ls, log_os)
        if best is None or f < best.loss:
            best = Fitted(v1, v2, Zu, np.asarray(log_ls), float(log_os), f)
    assert best is not None  # starts is never empty
    return best


def starts_for(span: np.ndarray, s0: float, n_restarts: int,
               rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    """``(log l, log s)`` starts: the paper's (a tenth of the span, Sec. IV) and seeded draws."""
    starts = [(np.log(span / 10.0), math.log(s0))]
    for _ in range(n_restarts - 1):
        frac = np.exp(rng.uniform(np.log(0.05), np.log(0.5), size=span.shape[0]))
        starts.append((np.log(span * frac), math.log(s0) + rng.uniform(-1.0, 1.0)))
    return starts


def to_whitened(pb: Problem, kind: str, v1: Tensor, v2: Tensor, Zu: Tensor, ls: Tensor,
                s: Tensor) -> tuple[Tensor, Tensor]:
    """``(m, S)`` of the whitened form, for prediction; the identity for ``kind="whitened"``."""
    if kind == "whitened":
        return v1, v2
    K = kernel_with_jitter(pb.X, ls, s)
    mean, _, _, A = V.oa_posterior(K, v1, v2)
    cov = K - A.transpose(-1, -2) @ A  # Sigma = K - K Lam^1/2 B^-1 Lam^1/2 K
    return V.whiten(mean, cov, V.chol_kuu(Zu, ls, s))


# --- the full VGP with fixed hyperparameters: natural-gradient warm start, then L-BFGS-B ---

CVI_STEPS = 30  # natural-gradient steps before L-BFGS-B (fast early progress, slow tail)


def solve_full(pb: Problem, ls: Tensor, s: Tensor, g0: Tensor | None = None,
               Lam0: Tensor | None = None, max_iter: int = 200
               ) -> tuple[np.ndarray, np.ndarray]:
    """The variational optimum ``(a, lam)`` for fixed ``(ls, s)``, from the sites ``(g0, Lam0)``
    (the prior when None): :data:`CVI_STEPS` natural-gradient steps, then L-BFGS-B on the ELBO
    in Opper and Archambeau's form for at most ``max_iter`` iterations."""
    n, d = pb.X.shape
    with torch.no_grad():
        K = kernel_with_jitter(pb.X, ls, s)
        g0 = torch.zeros(n, dtype=F64) if g0 is None else g0
        Lam0 = torch.zeros(n, dtype=F64) if Lam0 is None else Lam0
        g, Lam, _ = CVI.solve_sites(pb.likelihood, pb.y, pb.mean, K, g0, Lam0, CVI_STEPS)
        alpha, lam = CVI.sites_to_oa(K, g, Lam)
    pack = Packing(n, d, learn_hyper=False, learn_inducing=False, kind="oa")
    log_ls, log_os = np.log(ls.numpy()), math.log(float(s))
    x0 = pack.pack(alpha.numpy(), lam.numpy(), pb.X.numpy(), log_ls, log_os, fixed=True)
    x, _ = optimise(pb, pack, x0, pb.X.numpy(), log_ls, log_os, max_iter, fixed=True)
    v1, v2, _, _, _ = pack.unpack_np(x, pb.X.numpy(), log_ls, log_os, fixed=True)
    return v1, v2


# --- the full VGP with free hyperparameters: L-BFGS-B on the profiled ELBO ---

PROFILE_STEPS = 15  # natural-gradient steps per outer evaluation (warm-started)


def fit_full(pb: Problem, starts: list[tuple[np.ndarray, float]], max_iter: int) -> Fitted:
    """Maximise ``max_q ELBO + log prior`` over the ``d + 1`` log hyperparameters, per start.

    At the variational optimum the gradient in the hyperparameters is the partial derivative at
    fixed ``(a, lam)`` (envelope theorem), so each L-BFGS-B evaluation costs a warm-started site
    solve and one differentiable ELBO: about 15 evaluations instead of hundreds of joint steps.
    The winner's variational optimum is then polished by :func:`solve_full`.
    """
    n, d = pb.X.shape
    bounds = hyper_bounds(pb.span, pb.s0)
    best: tuple[float, np.ndarray, dict[str, Tensor]] | None = None
    for log_ls, log_os in starts:
        sites = {"g": torch.zeros(n, dtype=F64), "Lam": torch.zeros(n, dtype=F64)}

        def profiled(theta: Tensor, sites: dict[str, Tensor] = sites) -> Tensor:
            ls, s = torch.exp(theta[:d]), torch.exp(theta[d])
            with torch.no_grad():
                K = kernel_with_jitter(pb.X, ls.detach(), s.detach())
                sites["g"], sites["Lam"], _ = CVI.solve_sites(
                    pb.likelihood, pb.y, pb.mean, K, sites["g"], sites["Lam"], PROFILE_STEPS,
                    tol=1e-8)
                alpha, lam = CVI.sites_to_oa(K, sites["g"], sites["Lam"])
            value = elbo(pb, "oa", alpha, lam, pb.X, ls, s)
            return -(value + hyper_log_prior(theta[:d], theta[d], pb.span, pb.s0))

        x, f = lbfgsb(profiled, np.concatenate([log_ls, [log_os]]), bounds, max_iter)
        if best is None or f < best[0]:
            best = (f, x, dict(sites))
    assert best is not None
    f, x, sites = best
    ls_t, s_t = torch.exp(torch.as_tensor(x[:d])), torch.exp(torch.as_tensor(x[d]))
    v1, v2 = solve_full(pb, ls_t, s_t, sites["g"], sites["Lam"], max_iter)
    return Fitted(v1, v2, pb.X.numpy(), x[:d].copy(), float(x[d]), f)
