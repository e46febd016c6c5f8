"""``ProposeConfig`` and ``ProposeReport``: the records of ``ordirl propose``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ordirl_batch.acquisition.box import DEFAULT_MARGIN
from ordirl_batch.acquisition.top_tier import TopTierOptions
from ordirl_batch.acquisition.ucb import UcbOptions
from ordirl_batch.constants import (
    DEFAULT_BATCH_SIZE,
    DEFAULT_EXPLORE,
    DEFAULT_LAMBDA,
    EXPLOIT_KAPPA,
    EXPLORE_RULES,
)
from ordirl_batch.errors import InputDataError
from ordirl_batch.propose.motion import ExecutionOptions
from ordirl_batch.propose.record import Proposal

# Eq. (8)'s interval width as a share of the search box span; the paper asks for (0, 0.5).
# benchmarks/propose.py --part toy (Sec. IV-A task, 20 demos, two explore batches of 5, 10 seeds):
# reward RMSE 0.796 +- 0.048 at lambda = 0.1, the lowest of 0.05 / 0.1 / 0.2 / 0.3 / 0.45
# (0.847, 0.796, 0.832, 0.834, 0.825); paired against 0.2: -0.036 +- 0.042, lower in 8/10 seeds;
# against 0.05: -0.051 +- 0.047. The differences are small: a weak preference, not a sharp optimum.
# exploit / explore: the paper's UCB (kappa = 2 / Eq. 8). top: the probability of the top tier in
# a trust region around the best episodes (acquisition/top_tier.py); best: the same choice, meant
# for ``--n 1``, the one trajectory the model believes best, after a campaign.
MODES = ("exploit", "explore", "top", "best")
UCB_MODES = ("exploit", "explore")
# How mode explore chooses: ordirl_batch.constants.EXPLORE_RULES, default DEFAULT_EXPLORE.
# The default: the best-measured mode of the campaign benchmark (benchmarks/campaign.py), chosen
# on its tuning seeds (session 1: 100-101, top against exploit / explore; session 2: 100-103,
# top's candidates, acquisition/top_tier.py) and reported on seeds 0-9 (benchmarks/RESULTS.md,
# "Campaigns"), where it is above exploit, explore and every baseline but elite mixing at every
# iteration in all three families.
DEFAULT_MODE = "top"


@dataclass(frozen=True)
class ProposeConfig:
    """Options of one ``propose`` run.

    Attributes:
        mode: ``"exploit"`` (kappa = 2, or ``kappa``), ``"explore"`` (Eq. 8), ``"top"`` (the
            probability of the top tier in the trust region of the best episodes) or ``"best"``
            (the same, for the one trajectory the model believes best).
        kappa: a fixed kappa (``--kappa K``); not allowed with ``mode="explore"``.
        explore: how mode explore chooses, one of ``EXPLORE_RULES`` (``eq8``: the paper's).
        landing: an explore rule other than eq8 scores each candidate where its execution
            lands (``acquisition.information.select_information_batch``; chosen on the
            campaign benchmark's tuning seeds, off only for comparison).
        lambda_: Eq. (8) interval width, share of the box span, in ``(0, 1]``.
        n: batch size (Sec. IV-C: 5).
        seed: seeds the maximiser (same seed, same batch).
        urdf: a URDF whose joint limits replace the data's recorded range.
        margin: search box margin, share of the data's latent span per side.
        ucb: maximiser options (exploit, explore).
        top: options of the top-tier acquisition (top, best).
        progress: show a progress bar on stderr.
        execution: controller topics, velocity / acceleration / position limits, strictness
            (``propose.motion.ExecutionOptions``).
    """

    mode: str = DEFAULT_MODE
    kappa: float | None = None
    explore: str = DEFAULT_EXPLORE
    landing: bool = True
    lambda_: float = DEFAULT_LAMBDA
    n: int = DEFAULT_BATCH_SIZE
    seed: int = 0
    urdf: Path | None = None
    margin: float = DEFAULT_MARGIN
    ucb: UcbOptions = field(default_factory=UcbOptions)
    top: TopTierOptions = field(default_factory=TopTierOptions)
    progress: bool = True
    execution: ExecutionOptions = field(default_factory=ExecutionOptions)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputDataError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.explore not in EXPLORE_RULES:
            raise InputDataError(f"explore rule must be one of {EXPLORE_RULES}, "
                                 f"got {self.explore!r}")
        if self.kappa is not None:
            if self.mode != "exploit":
                raise InputDataError(f"--kappa sets a fixed kappa of UCB; it goes with --mode "
                                     f"exploit, not --mode {self.mode}")
            if not (np.isfinite(self.kappa) and self.kappa >= 0):
                raise InputDataError(f"kappa must be a finite number >= 0, got {self.kappa}")
        if not (np.isfinite(self.lambda_) and 0 < self.lambda_ <= 1):
            raise InputDataError(f"lambda must be in (0, 1], got {self.lambda_}")
        if not 1 <= self.n <= 99:
            raise InputDataError(f"n (batch size) must be in 1..99, got {self.n}")
        if self.seed < 0:
            raise InputDataError(f"seed must be >= 0, got {self.seed}")
        if not 0 <= self.margin < 1:
            raise InputDataError(f"margin must be in [0, 1), got {self.margin}")
        if self.urdf is not None:
            object.__setattr__(self, "urdf", Path(self.urdf))
            if not self.urdf.is_file():
                raise InputDataError("URDF file not found", self.urdf)

    @property
    def fixed_kappa(self) -> float | None:
        """The constant kappa, or None for Eq. (8) and the modes without UCB."""
        if self.mode != "exploit":
            return None
        return EXPLOIT_KAPPA if self.kappa is None else float(self.kappa)


@dataclass(frozen=True)
class ProposeReport:
    """What ``propose`` wrote: the iteration, its folder, the proposals, and timings."""

    iteration: int
    directory: Path
    mode: str
    proposals: tuple[Proposal, ...]  # the report's line: Proposal's properties
    limits_source: str
    elapsed_s: float
    labels_template: Path
