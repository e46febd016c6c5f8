"""Writing one proposal batch: ``proposals/iter_XXX/`` with the MCAPs, ``manifest.json`` and
``labels_template.csv``, built in a temp folder and renamed into place (never overwritten)."""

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
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
    LABELS_TEMPLATE_FILE,
    MANIFEST_FILE,
    MODEL_DIR,
    PROPOSAL_METADATA,
)
from ordirl_batch.errors import CampaignError
from ordirl_batch.io.mcap_writer import write_episode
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


def _write_mcap(path: Path, t_ns: np.ndarray, Y: np.ndarray, manifest: Manifest,
                record: ProposalRecord) -> None:
    meta = {PROPOSAL_METADATA: record.to_metadata()}
    if manifest.schema_name == JOINT_STATE_SCHEMA:
        write_episode(path, t_ns, Y, manifest.channels, joint_topic=manifest.topic, metadata=meta)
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
                    t_ns: np.ndarray, Y: np.ndarray, records: Sequence[ProposalRecord],
                    batch_manifest: dict[str, Any], model_dir: Path | None = None) -> Path:
    """Write ``proposals/iter_XXX/`` complete or not at all; refuse an existing folder.

    Args:
        Y: trajectories ``(n, T, d)``, one per record.
        batch_manifest: the folder's ``manifest.json`` (checked against
            ``schemas/proposals.schema.json``).
        model_dir: the saved model that proposed the batch, copied to ``iter_XXX/model`` so the
            batch can be explained (``ordirl view``) after later fits replace ``model/``.
    """
    check_writable(campaign, manifest)
    target = campaign.iteration_dir(iteration)
    if target.exists():
        raise CampaignError("proposal folder already exists; it is never overwritten", target)
    validate(batch_manifest, "proposals", target / MANIFEST_FILE)
    try:
        with atomic.atomic_dir(target, replace=False) as tmp:
            for i, rec in enumerate(records):
                _write_mcap(tmp / f"{rec.episode_id}.mcap", t_ns, Y[i], manifest, rec)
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
