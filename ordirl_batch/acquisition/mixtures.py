"""Candidates on the demonstrations' manifold: convex mixtures of the best episodes' ProMP weights.

A mixture of the weights of good episodes is a trajectory between them: it stays among the motions
people showed, which a latent point decoded far from the data need not (the GPLVM decoder reverts
to the mean motion away from its data, and decodes with its noise everywhere). The top-tier
acquisition (``top_tier.py``) scores these candidates, projected into the latent space, beside its
trust-region points, and the model picks among them; the label-only "elite mixing" heuristic takes
such mixtures at random instead.

The elites are the labelled episodes of the best tier seen so far, topped up to ``k_min`` with the
next ones by the reward model's mean at their latent points. The candidates are each elite alone
(the incumbents) followed by flat-Dirichlet mixtures of all of them.
"""

from __future__ import annotations

import numpy as np

from ordirl_batch.errors import InputDataError

DEFAULT_K_MIN = 3


def elite_indices(y: np.ndarray, mu: np.ndarray, k_min: int = DEFAULT_K_MIN) -> np.ndarray:
    """Indices of the elites among labelled episodes with tiers ``y (N,)`` and model means
    ``mu (N,)``: every episode of the best tier, then the highest ``mu`` until ``k_min``."""
    y, mu = np.asarray(y), np.asarray(mu, dtype=np.float64)
    if y.ndim != 1 or y.shape != mu.shape or y.size == 0:
        raise InputDataError(f"elites: need (N,) tiers and means, got {y.shape}, {mu.shape}")
    order = np.lexsort((-mu, -y))  # best tier first, then by mean
    n_best = int(np.sum(y == y.max()))
    return np.sort(order[:max(n_best, min(k_min, y.size))])


def elite_mixtures(W: np.ndarray, y: np.ndarray, mu: np.ndarray, n: int,
                   rng: np.random.Generator, k_min: int = DEFAULT_K_MIN) -> np.ndarray:
    """``n`` candidate weight vectors ``(n, D)`` from the labelled episodes' weights ``W (N, D)``:
    the elites alone, then flat-Dirichlet convex mixtures of them."""
    W = np.asarray(W, dtype=np.float64)
    if W.ndim != 2 or W.shape[0] != np.asarray(y).shape[0]:
        raise InputDataError(f"elites: weights {W.shape} do not match {np.asarray(y).shape} tiers")
    if n < 1:
        return np.zeros((0, W.shape[1]))
    E = W[elite_indices(y, mu, k_min)]
    k = E.shape[0]
    alone = np.eye(k)[:n]
    mixed = rng.dirichlet(np.ones(k), size=max(n - k, 0)) if k > 1 else np.ones((max(n - k, 0), 1))
    return np.vstack([alone, mixed]) @ E
