"""Writing one proposal batch: ``proposals/iter_XXX/`` with the MCAPs, a CSV per proposal,
``manifest.json`` and ``labels_template.csv``, built in a temp folder and renamed into place
(never overwritten).

Each proposal MCAP holds the JointState path on the campaign's topic (what the robot reports,
read back by ``ordirl ingest`` and ``ordirl sim execute``) and, for a joint campaign, one
``trajectory_msgs/msg/JointTrajectory`` per controller (what ros2_control's
``joint_trajectory_controller`` executes): :func:`controller_layout` maps each controller topic
to its joints, one topic for a single arm. The CSV (``time_s`` and one position column per
joint) is for robots without ROS.
"""

from __future__ import annotations

import csv
import io
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ordirl_batch import atomic
from ordirl_batch.campaign import Campaign, Manifest
from ordirl_batch.constants import (
    DEFAULT_CONTROLLER_TOPIC,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
    LABELS_TEMPLATE_FILE,
    MANIFEST_FILE,
    MODEL_DIR,
    PROPOSAL_METADATA,
)
from ordirl_batch.errors import CampaignError
from ordirl_batch.io.mcap_writer import TrajectoryMessage, write_episode
from ordirl_batch.propose.motion import Motion
from ordirl_batch.propose.record import ProposalRecord
from ordirl_batch.schemas import validate

# A pose campaign's proposals also carry the channels as a JointState on this side topic (the
# MCAP writer always writes one); ingest reads the manifest's topic.
POSE_SIDE_TOPIC = "/ordirl/pose_channels"


def next_iteration(campaign: Campaign, manifest: Manifest) -> int:
    """One past both ``manifest.iteration`` and every ``proposals/iter_XXX`` folder present."""
    return max([manifest.iteration, *(k for k, _ in campaign.iteration_dirs())]) + 1


def labels_template(episode_ids: Sequence[str]) -> str:
    """``episode_id,tier,rater,note`` with the ids and empty cells for the teacher."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["episode_id", "tier", "rater", "note"])
    for eid in episode_ids:
        w.writerow([eid, "", "", ""])
    return buf.getvalue()


def controller_layout(manifest: Manifest,
                      controller_topic: str = DEFAULT_CONTROLLER_TOPIC) -> dict[str, list[str]]:
    """Controller command topic -> the joints it drives, in the campaign's channel order.

    One controller for all joints today; a campaign recorded over several topics (one per arm)
    maps to one controller per arm here. A pose campaign has no joints: no controller.
    """
    if manifest.schema_name != JOINT_STATE_SCHEMA:
        return {}
    return {controller_topic: list(manifest.channels)}


def trajectory_messages(motion: Motion, channels: Sequence[str],
                        controllers: dict[str, list[str]]) -> list[TrajectoryMessage]:
    """One ``JointTrajectory`` per controller, its columns picked from the motion by name."""
    out = []
    for topic, joints in controllers.items():
        cols = [list(channels).index(j) for j in joints]
        out.append(TrajectoryMessage(topic, tuple(joints), motion.t_ns - motion.t_ns[0],
                                     motion.positions[:, cols], motion.velocities[:, cols],
                                     motion.accelerations[:, cols]))
    return out


def motion_csv(motion: Motion, channels: Sequence[str]) -> str:
    """``time_s`` then one position column per channel, one row per sample."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s", *channels])
    for t, row in zip(motion.t_ns.tolist(), motion.positions.tolist(), strict=True):
        w.writerow([f"{t * 1e-9:.9f}", *(repr(float(v)) for v in row)])
    return buf.getvalue()


def _write_mcap(path: Path, motion: Motion, manifest: Manifest, record: ProposalRecord,
                controllers: dict[str, list[str]]) -> None:
    meta = {PROPOSAL_METADATA: record.to_metadata()}
    t_ns, Y = motion.t_ns, motion.positions
    if manifest.schema_name == JOINT_STATE_SCHEMA:
        write_episode(path, t_ns, Y, manifest.channels, joint_topic=manifest.topic, metadata=meta,
                      velocities=motion.velocities,
                      trajectories=trajectory_messages(motion, manifest.channels, controllers))
    else:  # FOXGLOVE_POSE_SCHEMA (check_writable)
        poses = Y.copy()
        q = poses[:, 3:7]
        poses[:, 3:7] = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        write_episode(path, t_ns, Y, manifest.channels, joint_topic=POSE_SIDE_TOPIC,
                      poses=poses, pose_topic=manifest.topic, metadata=meta)


def check_writable(campaign: Campaign, manifest: Manifest) -> None:
    """Proposals are written in the demos' message type: JointState or PoseInFrame."""
    if manifest.schema_name not in (JOINT_STATE_SCHEMA, FOXGLOVE_POSE_SCHEMA):
        raise CampaignError(f"field schema_name: proposals cannot be written as "
                            f"{manifest.schema_name!r} (supported: {JOINT_STATE_SCHEMA}, "
                            f"{FOXGLOVE_POSE_SCHEMA})", campaign.manifest_path)


def write_iteration(campaign: Campaign, manifest: Manifest, iteration: int,
                    motions: Sequence[Motion], records: Sequence[ProposalRecord],
                    batch_manifest: dict[str, Any], model_dir: Path | None = None,
                    controllers: dict[str, list[str]] | None = None) -> Path:
    """Write ``proposals/iter_XXX/`` complete or not at all; refuse an existing folder.

    Args:
        motions: one per record (times, positions, velocities, accelerations).
        batch_manifest: the folder's ``manifest.json`` (checked against
            ``schemas/proposals.schema.json``).
        model_dir: the saved model that proposed the batch, copied to ``iter_XXX/model`` so the
            batch can be explained (``ordirl view``) after later fits replace ``model/``.
        controllers: controller topic -> joints (default :func:`controller_layout`).
    """
    if len(motions) != len(records):
        raise CampaignError(f"{len(motions)} motions for {len(records)} proposal records")
    controllers = controller_layout(manifest) if controllers is None else controllers
    check_writable(campaign, manifest)
    target = campaign.iteration_dir(iteration)
    if target.exists():
        raise CampaignError("proposal folder already exists; it is never overwritten", target)
    validate(batch_manifest, "proposals", target / MANIFEST_FILE)
    try:
        with atomic.atomic_dir(target, replace=False) as tmp:
            for motion, rec in zip(motions, records, strict=True):
                _write_mcap(tmp / f"{rec.episode_id}.mcap", motion, manifest, rec, controllers)
                atomic.write_text(tmp / f"{rec.episode_id}.csv",
                                  motion_csv(motion, manifest.channels))
            atomic.write_json(tmp / MANIFEST_FILE, batch_manifest)
            atomic.write_text(tmp / LABELS_TEMPLATE_FILE,
                              labels_template([r.episode_id for r in records]))
            if model_dir is not None:
                shutil.copytree(model_dir, tmp / MODEL_DIR)
    except OSError as e:  # the folder appeared while we wrote (another propose): keep it
        if target.exists():
            raise CampaignError("proposal folder appeared while writing; not overwritten",
                                target) from None
        raise CampaignError(f"cannot write the proposal folder ({e})", target) from None
    return target
