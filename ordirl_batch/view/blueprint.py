"""The default layout of the recording (a ``rerun.blueprint.Blueprint``).

Three columns: on the left what the robot did (end-effector paths and robot model in 3D over the
joint time series, one tab per channel); in the middle the latent space (episodes and the current
batch) over the proposals (table and acquisition surface); on the right the reward model (mean,
std and expected tier per slice, one tab each) over the fit diagnostics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import rerun as rr
import rerun.blueprint as rrb

from ordirl_batch.view.reward import QUANTITIES


@dataclass(frozen=True)
class Layout:
    """What the recording holds, as far as the layout needs to know.

    Attributes:
        channels: joint / pose channel names (one time-series tab each).
        latent_3d: latent points are ``Points3D`` (else ``Points2D``).
        reward_slices: names of the reward slices (``z0_z1``, ...); empty without a model.
        acquisition_slices: names of the acquisition slices (empty when no surface is drawn).
        has_kappa: an Eq. (8) kappa image is logged beside the UCB.
        has_ee: end-effector paths are logged.
    """

    channels: tuple[str, ...]
    latent_3d: bool
    reward_slices: tuple[str, ...] = ()
    acquisition_slices: tuple[str, ...] = ()
    has_kappa: bool = False
    has_ee: bool = False


_TITLES = {"mean": "reward mean", "std": "reward std", "expected_tier": "expected tier"}


def _trajectories(layout: Layout) -> rrb.Container:
    series = rrb.Tabs(*[rrb.TimeSeriesView(origin=rr.new_entity_path(["trajectories", "joints", c]),
                                           name=c) for c in layout.channels],
                      name="joint trajectories")
    if not layout.has_ee:
        return rrb.Vertical(series, name="trajectories")
    space = rrb.Spatial3DView(origin="/trajectories", name="end-effector paths",
                              contents=["/trajectories/ee/**", "/trajectories/robot/**"])
    return rrb.Vertical(space, series, row_shares=[3, 2], name="trajectories")


def _latent(layout: Layout) -> rrb.Container:
    view = rrb.Spatial3DView if layout.latent_3d else rrb.Spatial2DView
    latent = view(origin="/", name="latent space", contents=["/latent/**", "/proposals/points"])
    tabs: list[rrb.View | rrb.Container] = [
        rrb.TextDocumentView(origin="/proposals/table", name="proposals")]
    for s in layout.acquisition_slices:
        images = [rrb.Spatial2DView(origin=f"/proposals/acquisition/{s}", name=f"UCB {s}",
                                    contents=["$origin/ucb", "$origin/points"])]
        if layout.has_kappa:
            images.append(rrb.Spatial2DView(origin=f"/proposals/acquisition/{s}",
                                            name=f"kappa {s}",
                                            contents=["$origin/kappa", "$origin/points"]))
        tabs.append(rrb.Horizontal(*images, name=f"acquisition {s}"))
    return rrb.Vertical(latent, rrb.Tabs(*tabs, name="proposals"), row_shares=[3, 2],
                        name="latent space")


def _reward(layout: Layout) -> rrb.Container:
    fit = rrb.Tabs(
        rrb.TimeSeriesView(origin="/fit", name="tier and accuracy",
                           contents=["/fit/mean_tier", "/fit/kfold_accuracy",
                                     "/fit/train_accuracy"]),
        rrb.TimeSeriesView(origin="/fit/elbo", name="ELBO"),
        rrb.TimeSeriesView(origin="/fit/lengthscale", name="lengthscales"),
        rrb.TextDocumentView(origin="/fit/summary", name="fit summary"),
        name="fit diagnostics")
    if not layout.reward_slices:
        return rrb.Vertical(fit, name="reward")
    tabs = []
    for q in QUANTITIES:
        views = [rrb.Spatial2DView(origin=f"/reward/{s}", name=f"{_TITLES[q]} {s}",
                                   contents=[f"$origin/{q}", "$origin/points"])
                 for s in layout.reward_slices]
        tabs.append(rrb.Horizontal(*views, name=_TITLES[q]))
    tabs.append(rrb.TextDocumentView(origin="/reward/summary", name="summary"))
    return rrb.Vertical(rrb.Tabs(*tabs, name="reward"), fit, row_shares=[3, 2], name="reward")


def build_blueprint(layout: Layout) -> rrb.Blueprint:
    """The default blueprint for a recording holding what ``layout`` says."""
    return rrb.Blueprint(
        rrb.Horizontal(_trajectories(layout), _latent(layout), _reward(layout),
                       column_shares=[1, 1, 1]),
        # The trajectories play on `phase`; latent points and proposals show their latest state
        # there too. Switch to `iteration` to scrub the campaign and plot the fit diagnostics.
        rrb.TimePanel(state="expanded", timeline="phase"),
        collapse_panels=False,
    )


def view_names(layout: Layout) -> Sequence[str]:
    """The names of the views :func:`build_blueprint` lays out (for the CLI report and tests)."""
    names = ["end-effector paths"] if layout.has_ee else []
    names += list(layout.channels) + ["latent space", "proposals"]
    for s in layout.acquisition_slices:
        names.append(f"UCB {s}")
        if layout.has_kappa:
            names.append(f"kappa {s}")
    for q in QUANTITIES if layout.reward_slices else ():
        names += [f"{_TITLES[q]} {s}" for s in layout.reward_slices]
    if layout.reward_slices:
        names.append("summary")
    return names + ["tier and accuracy", "ELBO", "lengthscales", "fit summary"]
