"""Algorithm 1 without waiting for labels: a batch of UCB picks with pending points.

The robot runs the whole batch before anyone labels it, so after each pick ``z_s`` the loop
(i) conditions the reward model on ``z_s`` with its most probable tier (a kriging believer; the
model's ``condition_on`` holds the hyperparameters fixed) and (ii) counts ``z_s`` as a sample in
the density of Eq. (8). Picks keep a minimum separation (unit-box coordinates), so the batch is
distinct; each pick's Sobol scramble is seeded from ``(seed, s)``, so a batch is reproducible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ordirl_batch.acquisition.box import SearchBox
from ordirl_batch.acquisition.kappa import KappaRule
from ordirl_batch.acquisition.ucb import RewardPosterior, UcbOptions, maximise_ucb
from ordirl_batch.errors import InputDataError


@dataclass(frozen=True)
class BatchPick:
    """One proposal of the batch.

    ``mu``, ``sigma``, ``kappa`` and ``ucb`` are those the pick was chosen with (the model
    conditioned on the earlier picks); ``believed_tier`` is the tier it was then conditioned on.
    """

    index: int
    z: np.ndarray
    mu: float
    sigma: float
    kappa: float
    ucb: float
    believed_tier: int


@dataclass(frozen=True)
class BatchResult:
    """The batch: ``picks`` in order, and ``Z`` their latent points, shape ``(n, q)``."""

    picks: tuple[BatchPick, ...]
    Z: np.ndarray = field(repr=False)


def select_batch(model: RewardPosterior, box: SearchBox, rule: KappaRule, n: int, *,
                 seed: int = 0, options: UcbOptions | None = None,
                 on_pick: Callable[[BatchPick], None] | None = None,
                 believer_max_iter: int | None = None) -> BatchResult:
    """Choose ``n`` points one after another (Algorithm 1, lines 2-8, labels believed).

    Args:
        model: the fitted reward model over the latent space.
        box: the search box ``B``.
        rule: the kappa (fixed, or Eq. (8) already holding the data samples).
        n: batch size, at least 1.
        seed: base seed; pick ``s`` uses ``SeedSequence([seed, s])``.
        options: maximiser options (candidates, starts, minimum separation).
        on_pick: called with each pick as it is made (progress display).
        believer_max_iter: iteration budget of each ``condition_on`` (None: the model's own).

    Returns:
        The picks, each inside ``box`` and ``options.min_separation`` apart from the others.
    """
    if n < 1:
        raise InputDataError(f"batch size must be at least 1, got {n}")
    options = options or UcbOptions()
    picks: list[BatchPick] = []
    pending = np.zeros((0, box.dim))
    for s in range(n):
        pick_seed = int(np.random.SeedSequence([seed, s]).generate_state(1)[0])
        point = maximise_ucb(model, box, rule, seed=pick_seed, avoid=pending, options=options)
        z = point.z[None, :]
        tier = int(np.argmax(model.predict_proba(z)[0]))  # the believer's label
        picks.append(BatchPick(index=s, z=point.z, mu=point.mu, sigma=point.sigma,
                               kappa=point.kappa, ucb=point.ucb, believed_tier=tier))
        if on_pick is not None:
            on_pick(picks[-1])
        pending = np.vstack([pending, z])
        if s < n - 1:  # Algorithm 1, lines 6-7, with the believed label
            model = model.condition_on(z, np.array([tier], dtype=np.int64),
                                       max_iter=believer_max_iter)
            rule = rule.with_pending(z)
    return BatchResult(picks=tuple(picks), Z=pending)
