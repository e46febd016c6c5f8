"""Run proposal MCAPs on the simulated arm and let the teacher label them (``ordirl sim execute``).

Each proposal's joint trajectory (or, for a campaign over end-effector poses, its pose path through
inverse kinematics) is played back position-controlled, recorded as a new MCAP that keeps the
proposal's ``ordirl.proposal`` record (and any other record except ``ordirl.sim``, which is
rewritten), graded, and listed in ``labels.csv`` (and the hidden ``truth.csv``) in ``out_dir``.
All proposals are read and checked before anything is run or written.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ordirl_batch.constants import POSE_CHANNELS
from ordirl_batch.errors import CampaignError, McapInputError
from ordirl_batch.io.mcap_reader import read_episode
from ordirl_batch.sim.arm import JOINT_NAMES, Arm
from ordirl_batch.sim.fold_task import FoldTask
from ordirl_batch.sim.rollout import (
    LABELS_FILE,
    SIM_METADATA,
    Rollout,
    rollout,
    write_rollout,
    write_tables,
)
from ordirl_batch.sim.teacher import Teacher

_INDEX_BASE = 1000  # recordings of executions start after those of the demonstrations


def _command(path: Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, dict]:
    """``(t (T,), q (T, 7) or None, poses (T, 7) or None, metadata)`` of one proposal file."""
    raw = read_episode(path)
    if raw.partial:
        raise McapInputError("proposal file is truncated; it will not be run on the arm", path)
    if raw.n_samples < 2:
        raise McapInputError(f"proposal has {raw.n_samples} samples, need at least 2", path)
    channels = tuple(raw.channels)
    if set(channels) == set(JOINT_NAMES):
        order = [channels.index(n) for n in JOINT_NAMES]
        return raw.t, raw.positions[:, order], None, raw.metadata
    if channels == POSE_CHANNELS:
        return raw.t, None, raw.positions, raw.metadata
    raise McapInputError(f"field name holds {list(channels)}; the simulated arm has joints "
                         f"{list(JOINT_NAMES)} (or pose channels {list(POSE_CHANNELS)})", path)


def execute_proposals(
    proposals_dir: str | Path,
    out_dir: str | Path,
    *,
    task: FoldTask | None = None,
    teacher: Teacher | None = None,
    on_episode: Callable[[Rollout], None] | None = None,
) -> Path:
    """Execute every ``*.mcap`` of ``proposals_dir`` (sorted by name); returns the labels path.

    The executed recordings keep the proposal's file stem as the episode id.
    """
    task = task or FoldTask()
    teacher = teacher or Teacher(n_tiers=task.n_tiers)
    src, out = Path(proposals_dir), Path(out_dir)
    if not src.is_dir():
        raise CampaignError("proposals directory does not exist", src)
    files = sorted(src.glob("*.mcap"))
    if not files:
        raise CampaignError("no proposal .mcap files in the directory", src)
    if (out / LABELS_FILE).exists():
        raise CampaignError(f"{LABELS_FILE} exists already; choose a new --out", out)
    if out.resolve() == src.resolve():
        raise CampaignError("--out must differ from the proposals directory", out)
    commands = [(f, *_command(f)) for f in files]  # check them all before running any
    rollouts = []
    with Arm() as arm:
        for i, (f, t, q, poses, meta) in enumerate(commands):
            if q is None:
                q = arm.ik(poses)
            ro = rollout(arm, f.stem, t, q, task, teacher)
            kept = {k: v for k, v in meta.items() if k != SIM_METADATA}
            write_rollout(out / f"{f.stem}.mcap", ro, task, teacher, _INDEX_BASE + i, kept)
            rollouts.append(ro)
            if on_episode is not None:
                on_episode(ro)
    return write_tables(out, rollouts, note="simulated execution of a proposal")
