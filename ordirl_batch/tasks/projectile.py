"""Sec. IV-A: the one-dimensional projectile toy task with two optima.

A projectile leaves the ground at a fixed speed ``v`` with pitch ``x`` (radians, in
``[0, pi/2]``). It lands at ``d(x) = v^2 sin(2x) / g``; the target is the landing point of pitch
``alpha``, so both ``alpha`` and ``pi/2 - alpha`` are optimal. The reward is minus the landing
error; tiers come from Eq. (10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ordirl_batch.errors import InputDataError
from ordirl_batch.tasks.tiers import noisy_tiers, reward_on_tier_scale

G = 9.81


@dataclass(frozen=True)
class ProjectileTask:
    """The toy task. ``reward`` and ``tiers`` take pitches of shape ``(n,)`` or ``(n, 1)``."""

    alpha: float = 0.45  # optimal pitches: alpha and pi/2 - alpha (about 0.45 and 1.12 rad)
    speed: float = 10.0  # m/s
    n_tiers: int = 3
    lower: float = 0.0
    upper: float = float(np.pi / 2)

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha < np.pi / 4:
            raise InputDataError(
                f"alpha must be in (0, pi/4) for two distinct optima, got {self.alpha}")
        if self.n_tiers < 2:
            raise InputDataError(f"n_tiers must be at least 2, got {self.n_tiers}")

    @property
    def target(self) -> float:
        return self.speed**2 * np.sin(2 * self.alpha) / G

    @property
    def optima(self) -> tuple[float, float]:
        return (self.alpha, float(np.pi / 2 - self.alpha))

    @property
    def r_min(self) -> float:
        """The worst reward over the domain: pitch 0 (or pi/2) lands at 0, ``target`` short."""
        return -self.target

    @property
    def r_max(self) -> float:
        return 0.0

    def landing(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        return self.speed**2 * np.sin(2 * x) / G

    def reward(self, x: np.ndarray) -> np.ndarray:
        """Minus the landing error, shape ``(n,)``; 0 at both optima."""
        return -np.abs(self.landing(x) - self.target)

    def tiers(self, x: np.ndarray, noise_var: float = 0.0,
              rng: np.random.Generator | None = None) -> np.ndarray:
        """Eq. (10) tiers, shape ``(n,)``; optional Gaussian noise of variance ``noise_var`` is
        added to the reward on the tier scale before the tiers are taken (Sec. IV-D)."""
        return noisy_tiers(self.reward(x), self.r_min, self.r_max, self.n_tiers, noise_var, rng)

    def reward_tier_scale(self, x: np.ndarray) -> np.ndarray:
        """The true reward in the ordinal GP's units (see :func:`reward_on_tier_scale`)."""
        return reward_on_tier_scale(self.reward(x), self.r_min, self.r_max, self.n_tiers)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` pitches drawn uniformly over the domain, shape ``(n, 1)``."""
        return rng.uniform(self.lower, self.upper, size=(n, 1))
