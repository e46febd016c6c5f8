"""Flat parameter vector of the reward model's fit, its bounds, and the hyperparameter priors.

Layout: ``[variational block, Z_u (M d)?, log l (d)?, log s?]``;
the inducing inputs only when learned, the hyperparameters only when free.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

# Bounds of the hyperparameters, relative to each input dimension's span and to the output
# scale's prior median s0.
LS_BOUNDS = (1e-2, 10.0)  # times the span
OS_BOUNDS = (1e-2, 25.0)  # times s0
LS_PRIOR = (0.25, 1.5)  # log-normal: median 1/4 of the span, sd 1.5 in log space
OS_PRIOR_SD = 0.5  # log-normal around s0 (benchmarks/fit.py: a wider prior overshoots more)


def hyper_bounds(span: np.ndarray, s0: float) -> list[tuple[float, float]]:
    """Box bounds on ``(log l_1..log l_d, log s)``."""
    b = [(math.log(LS_BOUNDS[0] * w), math.log(LS_BOUNDS[1] * w)) for w in span]
    return b + [(math.log(OS_BOUNDS[0] * s0), math.log(OS_BOUNDS[1] * s0))]


def hyper_log_prior(log_ls: Tensor, log_os: Tensor, span: np.ndarray, s0: float) -> Tensor:
    """Log-normal priors (up to constants): they keep the output scale from growing to make room
    for the overshoot beyond the end tiers, and the lengthscales from collapsing in small data."""
    centre = torch.as_tensor(np.log(LS_PRIOR[0] * span), dtype=log_ls.dtype)
    lp = -0.5 * ((log_ls - centre) / LS_PRIOR[1]).pow(2).sum()
    return lp - 0.5 * ((log_os - math.log(s0)) / OS_PRIOR_SD) ** 2


class Packing:
    """Packs and unpacks the flat vector of one fit.

    ``kind="oa"``: the full VGP in Opper and Archambeau's form, block ``[a (M), lam (M)]``;
    ``kind="whitened"``: ``[m (M), S off-diagonal (M(M-1)/2), log diag S (M)]``.
    """

    def __init__(self, M: int, d: int, learn_hyper: bool, learn_inducing: bool,
                 kind: str = "whitened") -> None:
        if kind not in ("oa", "whitened"):
            raise ValueError(f"unknown parametrisation {kind!r}")
        self.M, self.d, self.kind = M, d, kind
        self.learn_hyper, self.learn_inducing = learn_hyper, learn_inducing
        self.rows, self.cols = np.tril_indices(M, -1)
        self._rows_t, self._cols_t = torch.as_tensor(self.rows), torch.as_tensor(self.cols)
        self.n_var = 2 * M if kind == "oa" else M + len(self.rows) + M

    def _has_hyper(self, fixed: bool) -> bool:
        return self.learn_hyper and not fixed

    def pack(self, v1: np.ndarray, v2: np.ndarray, Zu: np.ndarray, log_ls: np.ndarray,
             log_os: float, fixed: bool = False) -> np.ndarray:
        """``v1, v2`` are ``(a, lam)`` or ``(m, S)``."""
        if self.kind == "oa":
            parts = [np.asarray(v1), np.asarray(v2)]
        else:
            parts = [np.asarray(v1), np.asarray(v2)[self.rows, self.cols], np.log(np.diagonal(v2))]
        if self.learn_inducing:
            parts.append(np.asarray(Zu).reshape(-1))
        if self._has_hyper(fixed):
            parts += [np.asarray(log_ls).reshape(-1), np.array([log_os])]
        return np.concatenate(parts).astype(np.float64)

    def unpack(self, x: Tensor, Zu: np.ndarray, log_ls: np.ndarray, log_os: float,
               fixed: bool = False) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(v1, v2, Z_u (M, d), log l (d,), log s ())`` as tensors (graph kept)."""
        M, d = self.M, self.d
        if self.kind == "oa":
            v1, v2 = x[:M], x[M:2 * M]
        else:
            v1 = x[:M]
            off = x[M:M + len(self.rows)]
            v2 = torch.diag(torch.exp(x[M + len(self.rows):self.n_var]))
            v2 = v2.index_put((self._rows_t, self._cols_t), off)
        i = self.n_var
        if self.learn_inducing:
            Zu_t = x[i:i + M * d].reshape(M, d)
            i += M * d
        else:
            Zu_t = torch.as_tensor(Zu, dtype=torch.float64)
        if self._has_hyper(fixed):
            log_ls_t, log_os_t = x[i:i + d], x[i + d]
        else:
            log_ls_t = torch.as_tensor(log_ls, dtype=torch.float64)
            log_os_t = torch.tensor(log_os, dtype=torch.float64)
        return v1, v2, Zu_t, log_ls_t, log_os_t

    def unpack_np(self, x: np.ndarray, Zu: np.ndarray, log_ls: np.ndarray, log_os: float,
                  fixed: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                float]:
        with torch.no_grad():
            v1, v2, Zu_t, ls, os_ = self.unpack(torch.as_tensor(x), Zu, log_ls, log_os, fixed)
        return v1.numpy(), v2.numpy(), Zu_t.numpy(), ls.numpy(), float(os_)

    def initial(self) -> tuple[np.ndarray, np.ndarray]:
        """The prior as a starting point (``lam`` small but non-zero so that it has a gradient)."""
        if self.kind == "oa":
            return np.zeros(self.M), np.full(self.M, 0.1)
        return np.zeros(self.M), np.eye(self.M)

    def bounds(self, hyper: list[tuple[float, float]] | None,
               fixed: bool = False) -> list[tuple[float | None, float | None]]:
        b: list[tuple[float | None, float | None]]
        if self.kind == "oa":
            b = [(None, None)] * (2 * self.M)
        else:
            b = [(None, None)] * (self.M + len(self.rows))
            b += [(-25.0, 5.0)] * self.M  # log diagonal of S
        if self.learn_inducing:
            b += [(None, None)] * (self.M * self.d)
        if self._has_hyper(fixed):
            if hyper is None:
                raise ValueError("bounds of the hyperparameters are needed")
            b += hyper
        return b
