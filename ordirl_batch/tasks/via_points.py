"""Sec. IV-B: synthetic 3-D trajectories with a known via-point reward.

Trajectories on the phase grid ``s in [0, 1]`` are a smooth mean plus smooth random deviations
whose spread follows an envelope: almost none at the start and around ``s = 0.7``, large around
``s = 0.35`` and at the end (the "high variability in some parts and very low in others" of
Fig. 3). The deviations are mostly shared by the degrees of freedom (a common part scaled per DoF
plus a smaller independent part), as demonstrations of one motion are.

The ground-truth reward is minus the sum over all DoFs of the squared distances to two via
points, ``0.65`` at ``s = 0.3`` and ``-0.5`` at ``s = 1``::

    r(tau) = - sum_d [(y_d(0.3) - 0.65)^2 + (y_d(1) + 0.5)^2]

Tiers come from Eq. (10) with the predefined bounds ``r_min`` (below it: the worst tier) and
``r_max = 0`` (both via points hit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ordirl_batch.errors import InputDataError
from ordirl_batch.tasks.tiers import noisy_tiers, reward_on_tier_scale


def _bump(s: np.ndarray, centre: float, width: float) -> np.ndarray:
    return np.exp(-0.5 * ((s - centre) / width) ** 2)


@dataclass(frozen=True)
class ViaPointTask:
    """The IV-B task. Trajectories are arrays ``(n, n_steps, n_dofs)`` on ``phase``."""

    n_dofs: int = 3
    n_steps: int = 100
    n_tiers: int = 3
    via_phases: tuple[float, float] = (0.3, 1.0)
    via_values: tuple[float, float] = (0.65, -0.5)
    r_min: float = -2.5  # Eq. (10) lower bound: 3 tiers then hold about 36%, 29%, 35% of samples
    r_max: float = 0.0
    n_gen_basis: int = 15  # generator basis (finer than the ProMP's 12: a fit is close, not exact)
    shared: float = 0.85  # share of the deviation common to all DoFs

    def __post_init__(self) -> None:
        if self.n_dofs < 1 or self.n_steps < 10 or self.n_gen_basis < 2:
            raise InputDataError(
                f"ViaPointTask: need n_dofs >= 1, n_steps >= 10, n_gen_basis >= 2, got "
                f"{self.n_dofs}, {self.n_steps}, {self.n_gen_basis}")
        if self.n_tiers < 2:
            raise InputDataError(f"ViaPointTask: n_tiers must be >= 2, got {self.n_tiers}")
        if not self.r_min < self.r_max:
            raise InputDataError(f"ViaPointTask: need r_min < r_max, got {self.r_min}, "
                                 f"{self.r_max}")

    @property
    def phase(self) -> np.ndarray:
        """The phase grid, shape ``(n_steps,)``."""
        return np.linspace(0.0, 1.0, self.n_steps)

    def mean_trajectory(self) -> np.ndarray:
        """Mean motion, shape ``(n_steps, n_dofs)``: from 0 up and back down, per-DoF amplitude."""
        s = self.phase[:, None]
        amp = np.linspace(0.45, 0.6, self.n_dofs)[None, :]
        end = np.linspace(-0.15, -0.35, self.n_dofs)[None, :]
        return amp * np.sin(np.pi * s) ** 2 * (1.0 - 0.3 * s) + end * s**3

    def envelope(self) -> np.ndarray:
        """Standard deviation profile of the deviations, shape ``(n_steps,)`` (Fig. 3)."""
        s = self.phase
        return 0.02 + 0.45 * _bump(s, 0.33, 0.1) + 0.4 * _bump(s, 1.0, 0.12)

    def _gen_basis(self) -> np.ndarray:
        c = np.linspace(0.0, 1.0, self.n_gen_basis)
        h = c[1] - c[0]
        return np.exp(-0.5 * ((self.phase[:, None] - c[None, :]) / h) ** 2)  # (T, B)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` random trajectories, shape ``(n, n_steps, n_dofs)``."""
        if int(n) < 1:
            raise InputDataError(f"ViaPointTask.sample: n must be >= 1, got {n}")
        phi = self._gen_basis()
        gain = np.linspace(0.8, 1.2, self.n_dofs)
        w_common = rng.normal(size=(n, self.n_gen_basis, 1)) * gain
        w_own = rng.normal(size=(n, self.n_gen_basis, self.n_dofs))
        w = np.sqrt(self.shared) * w_common + np.sqrt(1 - self.shared) * w_own
        dev = np.einsum("tb,nbd->ntd", phi, w) / np.sqrt((phi**2).sum(1).mean())
        return self.mean_trajectory()[None] + self.envelope()[None, :, None] * dev

    def via_errors(self, Y: np.ndarray) -> np.ndarray:
        """Squared distances to the via points, shape ``(n, 2)`` (summed over DoFs)."""
        Y = self._check(Y)
        s = np.linspace(0.0, 1.0, Y.shape[1])
        out = np.empty((Y.shape[0], len(self.via_phases)))
        for k, (t, v) in enumerate(zip(self.via_phases, self.via_values, strict=True)):
            i = min(int(np.searchsorted(s, t, side="right")) - 1, len(s) - 2)
            a = (t - s[i]) / (s[i + 1] - s[i])
            y_t = (1 - a) * Y[:, i, :] + a * Y[:, i + 1, :]  # linear interpolation in phase
            out[:, k] = ((y_t - v) ** 2).sum(-1)
        return out

    def reward(self, Y: np.ndarray) -> np.ndarray:
        """Minus the sum of squared via-point distances over all DoFs, shape ``(n,)``."""
        return -self.via_errors(Y).sum(1)

    def tiers(self, Y: np.ndarray, noise_var: float = 0.0,
              rng: np.random.Generator | None = None) -> np.ndarray:
        """Eq. (10) tiers, shape ``(n,)``; optional noise of variance ``noise_var`` (tier units)."""
        return noisy_tiers(self.reward(Y), self.r_min, self.r_max, self.n_tiers, noise_var, rng)

    def reward_tier_scale(self, Y: np.ndarray) -> np.ndarray:
        """The true reward in the ordinal GP's units (tier ``k`` spans ``[k - 0.5, k + 0.5)``)."""
        return reward_on_tier_scale(self.reward(Y), self.r_min, self.r_max, self.n_tiers)

    def _check(self, Y: np.ndarray) -> np.ndarray:
        Y = np.asarray(Y, dtype=np.float64)
        if Y.ndim != 3 or Y.shape[2] != self.n_dofs or Y.shape[1] < 2:
            raise InputDataError(
                f"trajectories: expected shape (n, T, {self.n_dofs}) with T >= 2, got {Y.shape}")
        if not np.all(np.isfinite(Y)):
            raise InputDataError("trajectories: contain NaN or infinite values")
        return Y
