"""``/latent``: the saved model's latent points of every episode, per iteration.

At iteration ``k`` of the ``iteration`` timeline the points are the episodes of iterations
``0..k`` (demonstrations are iteration 0), at their positions in the saved model's latent space,
so scrubbing the timeline replays how the campaign grew. Every row is also stamped ``phase = 0``,
so that on the ``phase`` timeline (the trajectories') the latest state shows. Class id = tier
index (``C`` for unlabelled), colour = tier, label = episode id, larger points for proposals.

Entities:
    ``/latent`` (static): the tier ``AnnotationContext``.
    ``/latent/episodes``: ``Points3D`` (``q >= 3``: the three drawn dimensions) or ``Points2D``
    (``q = 2``; ``q = 1`` is drawn against the predicted reward mean) on ``iteration``.
    ``/latent/mislabels``: a larger red point under each episode the saved model flags as a likely
    mislabel (``ordirl fit``'s diagnostics), labelled ``mislabel? <id>``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from ordirl_batch.view import style

ROOT = "latent"
MISLABEL_COLOR = np.array([230, 30, 30, 255], dtype=np.uint8)
MISLABEL_RADIUS = rr.components.Radius.ui_points(12.0)


def plot_coordinates(Z: np.ndarray, dims: Sequence[int], mean: np.ndarray | None) -> np.ndarray:
    """The coordinates drawn for latent points ``Z (N, q)``: columns ``dims`` (2 or 3 of them);
    with one dimension, ``(z, mean)``. Shape ``(N, 2)`` or ``(N, 3)``."""
    Z = np.asarray(Z, dtype=np.float64)
    if len(dims) == 1:
        y = np.zeros(Z.shape[0]) if mean is None else np.asarray(mean, dtype=np.float64)
        return np.column_stack([Z[:, dims[0]], y])
    return Z[:, list(dims)]


def log_latent(rec: rr.RecordingStream, Z: np.ndarray, ids: Sequence[str], tier: np.ndarray,
               iteration: np.ndarray, tiers: Sequence[str], dims: Sequence[int], *,
               mean: np.ndarray | None = None, last_iteration: int | None = None,
               mislabels: Sequence[str] = ()) -> None:
    """Log the ``/latent`` subtree.

    Args:
        Z: latent points of all episodes ``(N, q)``, dataset order (the saved model's ``Z``).
        ids, tier, iteration: ``(N,)`` episode ids, tier index (-1 unlabelled), iteration.
        tiers: tier names, worst to best; dims: the latent dimensions drawn (1 to 3).
        mean: predicted reward mean ``(N,)`` (the y axis when ``q = 1``).
        last_iteration: last step of the timeline (default: the largest ``iteration``).
        mislabels: ids of the episodes flagged as likely mislabels.
    """
    n_tiers = len(tiers)
    rec.log(ROOT, style.tier_annotation(tiers), static=True)
    P = plot_coordinates(Z, dims, mean)
    iteration = np.asarray(iteration, dtype=np.int64)
    proposal = iteration > 0
    colors = style.tier_colors(tier, n_tiers)
    classes = style.class_ids(tier, n_tiers)
    labels = np.asarray(list(ids), dtype=object)
    radii = np.where(proposal, style.PROPOSAL_RADIUS, style.DEMO_RADIUS).astype(np.float32)
    last = int(iteration.max()) if last_iteration is None else int(last_iteration)
    archetype = rr.Points3D if P.shape[1] == 3 else rr.Points2D
    flagged = np.isin(labels, list(mislabels))
    for k in range(last + 1):
        rec.set_time("iteration", sequence=k)
        rec.set_time("phase", sequence=0)
        m = iteration <= k
        rec.log(f"{ROOT}/episodes", archetype(P[m], colors=colors[m], class_ids=classes[m],
                                              labels=list(labels[m]), radii=radii[m],
                                              show_labels=False))
        f = m & flagged
        if flagged.any():
            rec.log(f"{ROOT}/mislabels", archetype(
                P[f], colors=np.tile(MISLABEL_COLOR, (int(f.sum()), 1)),
                labels=[f"mislabel? {e}" for e in labels[f]], radii=MISLABEL_RADIUS))
    rec.reset_time()
