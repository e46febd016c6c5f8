"""k-fold predictive accuracy and log-likelihood of a fitted reward model."""

from __future__ import annotations

from typing import Any

import numpy as np

from ordirl_batch.model.ordinal_gp import OrdinalGP


def kfold_scores(model: OrdinalGP, X: np.ndarray, y: np.ndarray, k: int,
                 seed: int) -> dict[str, Any]:
    """Held-out accuracy and mean ``log p(tier)`` over ``k`` seeded folds of ``(X, y)``.

    Each fold refits the variational posterior on the other folds with the hyperparameters held
    at ``model``'s (the full fit's) values: cheap, slightly optimistic. A fold whose training
    part holds a single tier cannot be fitted and is skipped (``n_evaluated`` says how many
    episodes were scored). ``k = 0`` skips the evaluation.
    """
    n = len(y)
    k = min(int(k), n)
    out: dict[str, Any] = {"k": k, "n_evaluated": 0, "accuracy": None, "log_likelihood": None,
                           "hyperparameters": "held at the full fit"}
    if k < 2:
        return out
    folds = np.array_split(np.random.default_rng(seed).permutation(n), k)
    hits, logp = [], []
    for test in folds:
        train = np.setdiff1d(np.arange(n), test)
        if len(np.unique(y[train])) < 2:
            continue
        # The same model with its hyperparameters held (all its other options kept too).
        gp = OrdinalGP(model.n_classes, model.sigma, model.seed,
                       hyperparameters=model.hyperparameters,
                       **model._options()).fit(X[train], y[train])
        hits.append(gp.predict_proba(X[test]).argmax(1) == y[test])
        logp.append(gp.log_predictive(X[test], y[test]))
    if hits:
        h, lp = np.concatenate(hits), np.concatenate(logp)
        out.update(n_evaluated=int(h.size), accuracy=float(h.mean()),
                   log_likelihood=float(lp.mean()))
    return out
