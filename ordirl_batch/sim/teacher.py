"""The simulated teacher: from the hidden true reward to a tier (Sec. IV-C regions or Eq. 10).

``regions`` (the paper's robot experiment): tier ``C - 1`` when the fold lands inside the marked
band, one tier less per band further out. In reward units (see ``fold_task``) the band edges sit
at the integers, so ``tier = #{k in 1..C-1 : r > k}``.

``eq10``: ``o = floor((r - r_min) / (r_max - r_min) * C)``, clipped (Eq. 10).

Either way the teacher may be noisy as in Sec. IV-D: Gaussian noise of variance ``noise_var`` is
added to the true reward before it is turned into a tier. The noise of an episode is drawn from a
generator seeded by ``(seed, episode id)``, so a label does not depend on the order of a batch.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from ordirl_batch.errors import InputDataError
from ordirl_batch.tasks.tiers import tiers_from_reward

MODES = ("regions", "eq10")
RATER = "sim-teacher"


@dataclass(frozen=True)
class Teacher:
    """How rewards become tiers. ``r_min``/``r_max`` are used by ``eq10`` only."""

    n_tiers: int = 3
    mode: str = "regions"
    noise_var: float = 0.0
    r_min: float = -0.5
    r_max: float | None = None  # None: the fold task's best reward, n_tiers - 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputDataError(f"teacher mode must be one of {MODES}, got {self.mode!r}")
        if self.n_tiers < 2:
            raise InputDataError(f"teacher n_tiers must be at least 2, got {self.n_tiers}")
        if self.seed < 0:
            raise InputDataError(f"teacher seed must be >= 0, got {self.seed}")
        if not self.noise_var >= 0:
            raise InputDataError(f"teacher noise_var must be >= 0, got {self.noise_var}")
        if not self.reward_max > self.r_min:
            raise InputDataError(f"teacher needs r_max > r_min, got {self.r_min}, {self.r_max}")

    @property
    def reward_max(self) -> float:
        return self.n_tiers - 0.5 if self.r_max is None else float(self.r_max)

    def tiers(self, rewards: np.ndarray) -> np.ndarray:
        """Noiseless tiers ``(n,)`` of rewards ``(n,)``."""
        r = np.asarray(rewards, dtype=np.float64)
        if self.mode == "eq10":
            return tiers_from_reward(r, self.r_min, self.reward_max, self.n_tiers)  # Eq. (10)
        edges = np.arange(1, self.n_tiers)
        return (r[..., None] > edges).sum(axis=-1).astype(np.int64)

    def noisy_reward(self, reward: float, episode_id: str) -> float:
        """The reward the teacher perceives: ``r + N(0, noise_var)`` (Sec. IV-D)."""
        if self.noise_var == 0:
            return float(reward)
        rng = np.random.default_rng([self.seed, zlib.crc32(episode_id.encode())])
        return float(reward + np.sqrt(self.noise_var) * rng.standard_normal())

    def grade(self, reward: float, episode_id: str) -> tuple[float, int]:
        """``(perceived reward, tier)`` the teacher gives one episode."""
        perceived = self.noisy_reward(reward, episode_id)
        return perceived, int(self.tiers(np.array([perceived]))[0])

    def label(self, reward: float, episode_id: str) -> int:
        """The tier the teacher gives one episode."""
        return self.grade(reward, episode_id)[1]
