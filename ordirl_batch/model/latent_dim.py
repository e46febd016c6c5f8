"""``--latent-dim auto``: the GPLVM dimension ``q`` chosen by a held-out criterion.

For each candidate ``q`` the GPLVM is fitted on all episodes' weights and the reward on the labelled
episodes' latent points; the score is the reward's mean leave-one-out predictive log-likelihood of
the given tiers (``OrdinalGP.diagnostics()["loo_log_lik"]``, each label scored by a posterior that
has not seen it). The highest score wins; ties go to the smaller ``q``. Every candidate's score is
reported. Decided at a campaign's first fit only (the latent space then stays fixed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ordirl_batch.model.gplvm import GPLVM
from ordirl_batch.model.ordinal_gp import OrdinalGP

CANDIDATES = (1, 2, 3, 4)


def candidates(n_episodes: int, n_weights: int) -> list[int]:
    """The ``q`` of :data:`CANDIDATES` that the data allow (``q < N`` and ``q <= D``)."""
    return [q for q in CANDIDATES if q < n_episodes and q <= n_weights]


def choose_latent_dim(W: np.ndarray, y: np.ndarray, raters: Sequence[str | None],
                      reward_options: dict[str, Any], seed: int, gplvm_max_iter: int,
                      qs: Sequence[int] | None = None) -> tuple[int, dict[int, float]]:
    """``(q, {q: mean LOO log p(tier)})`` for the weights ``W`` ``(N, D)`` and tiers ``y``
    ``(N,)`` (``-1``: unlabelled); ``reward_options`` are ``OrdinalGP``'s keyword arguments."""
    labelled = y >= 0
    names = [r for r, keep in zip(raters, labelled, strict=True) if keep]
    scores: dict[int, float] = {}
    for q in qs or candidates(*W.shape):
        Z = GPLVM(q, seed, gplvm_max_iter).fit(W).Z
        gp = OrdinalGP(seed=seed, **reward_options).fit(Z[labelled], y[labelled], raters=names)
        scores[q] = float(np.mean(gp.diagnostics()["loo_log_lik"]))
    best = max(scores, key=lambda q: (round(scores[q], 6), -q))
    return best, scores
