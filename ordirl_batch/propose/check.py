"""``ordirl check FILE.mcap``: the pre-flight report of any proposal file.

Reads what the controller would receive (the file's JointTrajectory messages, one per arm, joined
in file order) and the ``ordirl.proposal`` record (time scaling, clipped joints, and the limits
the proposal was planned against). Limits given here (a URDF, ``LimitOptions``) replace the
recorded ones; the demonstrations come from the campaign (by default the one the file sits in,
``CAMPAIGN/proposals/iter_XXX/FILE.mcap``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ordirl_batch.campaign import Campaign
from ordirl_batch.constants import PROPOSAL_METADATA
from ordirl_batch.errors import McapInputError
from ordirl_batch.io.trajectory_reader import read_metadata, read_trajectories
from ordirl_batch.propose import limits as joint_limits
from ordirl_batch.propose import preflight
from ordirl_batch.propose.motion import path_samples
from ordirl_batch.propose.record import parse_proposal_record


def campaign_of(path: Path) -> Path | None:
    """The campaign a proposal file sits in (``CAMPAIGN/proposals/iter_XXX/``), or None."""
    root = path.resolve().parent.parent.parent
    return root if Campaign(root).exists() else None


def check_file(path: str | Path, campaign: str | Path | None = None,
               urdf: str | Path | None = None,
               options: joint_limits.LimitOptions | None = None,
               start_tolerance: float = preflight.DEFAULT_START_TOLERANCE) -> preflight.Preflight:
    """The pre-flight report of one proposal file (see the module docstring)."""
    path = Path(path)
    trajectories = read_trajectories(path)
    if not trajectories:
        raise McapInputError("no trajectory_msgs/msg/JointTrajectory message in the file (a pose "
                             "campaign's proposals have none; only joint proposals are checked)",
                             path)
    t = trajectories[0].time_from_start_ns
    if any(not np.array_equal(tr.time_from_start_ns, t) for tr in trajectories[1:]):
        raise McapInputError("the file's JointTrajectory messages have different times", path)
    names = tuple(n for tr in trajectories for n in tr.joint_names)
    Y, V, A = (np.concatenate([getattr(tr, k) for tr in trajectories], axis=1)
               for k in ("positions", "velocities", "accelerations"))
    metadata = read_metadata(path)
    record = (parse_proposal_record(metadata[PROPOSAL_METADATA], path)
              if PROPOSAL_METADATA in metadata else None)
    root = Path(campaign) if campaign is not None else campaign_of(path)
    demos, channels, df, n_basis = None, names, None, None
    if root is not None:
        camp = Campaign(root)
        manifest = camp.read_manifest()
        df = camp.read_dataset(manifest)
        n_basis = manifest.n_basis
        if len(manifest.channels) == len(names):
            channels = tuple(manifest.channels)
            demos = preflight.DemoSet.from_dataset(df, manifest.n_basis, manifest.n_dofs)
    if urdf is not None or options is not None:
        if df is None or n_basis is None:
            raise McapInputError("limits from a URDF or options need the campaign (--campaign) "
                                 "for the demonstrations' peaks", path)
        limits = joint_limits.resolve(channels, df, n_basis, urdf, options)
    elif record is not None and record.joint_limits is not None:
        limits = joint_limits.JointLimits.from_json(record.joint_limits)
        if len(limits.lower) != len(names):
            raise McapInputError(f"the record's joint_limits have {len(limits.lower)} joints, "
                                 f"the JointTrajectory {len(names)}", path)
    else:
        raise McapInputError("the file records no joint limits: give --urdf or limit options "
                             "with --campaign", path)
    episode = record.episode_id if record is not None else path.stem
    scale = record.time_scale if record is not None and record.time_scale is not None else 1.0
    clipped = record.clipped_channels if record is not None else ()
    stop_steps = t.shape[0] - path_samples(t, record.stop_s if record is not None else None)
    return preflight.report(episode, channels, t * 1e-9, Y, V, A, limits, scale, demos,
                            clipped, start_tolerance, stop_steps=stop_steps)


def near_limit_of(path: str | Path) -> np.ndarray | None:
    """``(T, d)`` bool, where a proposal file's JointTrajectory is within 10% of the limits it
    was planned against (``preflight.near_limit``); None for a file without them (a pose
    campaign's, or one not written by ``ordirl propose``)."""
    path = Path(path)
    trajectories = read_trajectories(path)
    metadata = read_metadata(path)
    if not trajectories or PROPOSAL_METADATA not in metadata:
        return None
    record = parse_proposal_record(metadata[PROPOSAL_METADATA], path)
    if record.joint_limits is None:
        return None
    limits = joint_limits.JointLimits.from_json(record.joint_limits)
    Y, V, A = (np.concatenate([getattr(tr, k) for tr in trajectories], axis=1)
               for k in ("positions", "velocities", "accelerations"))
    if Y.shape[1] != limits.n_dofs:
        return None
    return preflight.near_limit(Y, V, A, limits)
