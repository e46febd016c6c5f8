"""Reward-learning baselines for the paper's comparison (Sec. IV-D): T-REX on a GP (Eq. 11) and
BoTorch's ``PairwiseGP`` as a maintained preference-learning peer. Both learn from the pairs of
samples with different tiers (equal-tier pairs are left out, as in the paper)."""

from __future__ import annotations

import numpy as np

from ordirl_batch.model.data import check_xy as _check_xy


def check_xy(X: np.ndarray, y: np.ndarray, who: str) -> tuple[np.ndarray, np.ndarray]:
    """The reward models' one check (``model/data.py``): ``X`` ``(n, d)`` finite, ``y`` ``(n,)``
    integer tiers ``>= 0`` with at least two distinct values (one tier forms no pair)."""
    return _check_xy(X, y, None, min_classes=2, name="fit", who=who)


def preference_pairs(y: np.ndarray) -> np.ndarray:
    """All index pairs ``(i, j)`` with ``y[i] < y[j]`` (j preferred), shape ``(m, 2)``, in
    lexicographic order; pairs of equal tiers are left out (Sec. IV-D)."""
    y = np.asarray(y)
    i, j = np.nonzero(y[:, None] < y[None, :])
    return np.stack([i, j], axis=1).astype(np.int64)
