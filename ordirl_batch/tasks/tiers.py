"""Eq. (10): from a continuous reward to an ordinal tier, and the tier scale of the ordinal GP."""

from __future__ import annotations

import numpy as np

from ordirl_batch.errors import InputDataError


def normalised(r: np.ndarray, r_min: float, r_max: float) -> np.ndarray:
    """``(r - r_min) / (r_max - r_min)``, the share of the reward range, shape of ``r``."""
    return (np.asarray(r, dtype=np.float64) - r_min) / (r_max - r_min)


def tiers_from_reward(r: np.ndarray, r_min: float, r_max: float, n_tiers: int) -> np.ndarray:
    """Eq. (10): ``o = floor((r - r_min) / (r_max - r_min) * C)``, clipped to ``0..C-1``."""
    o = np.floor(normalised(r, r_min, r_max) * n_tiers)
    return np.clip(o, 0, n_tiers - 1).astype(np.int64)


def noisy_tiers(r: np.ndarray, r_min: float, r_max: float, n_tiers: int, noise_var: float = 0.0,
                rng: np.random.Generator | None = None) -> np.ndarray:
    """Eq. (10) tiers of ``r (n,)`` after Gaussian noise of variance ``noise_var`` in tier units
    (a tier spans ``(r_max - r_min) / C`` of reward) is added to the reward (Sec. IV-D)."""
    r = np.asarray(r, dtype=np.float64)
    if noise_var > 0:
        if rng is None:
            raise InputDataError("noisy tiers need a numpy Generator (rng)")
        span = (r_max - r_min) / n_tiers
        r = r + rng.normal(0.0, np.sqrt(noise_var), size=r.shape) * span
    return tiers_from_reward(r, r_min, r_max, n_tiers)


def reward_on_tier_scale(r: np.ndarray, r_min: float, r_max: float, n_tiers: int) -> np.ndarray:
    """The true reward in the ordinal GP's units: tier ``k`` spans ``[k - 0.5, k + 0.5)``.

    Eq. (10) puts tier ``k`` at ``s * C`` in ``[k, k + 1)``; the ordinal likelihood's bin edges sit
    at the tier mid-values ``0.5, 1.5, ...`` (Sec. IV), so the two scales differ by 0.5. Reward
    errors (Table III, Fig. 4) are measured on this scale.
    """
    return normalised(r, r_min, r_max) * n_tiers - 0.5
