"""One execution on the simulated arm, graded, and the files it leaves: MCAP, labels.csv, truth.csv.

Every simulated episode (a demonstration or an executed proposal) goes through :func:`rollout`
and :func:`write_rollout`, so demos and executions are recorded and graded the same way.

The hidden truth is kept twice, for evaluation only (``ordirl ingest`` never reads it):
an ``ordirl.sim`` MCAP metadata record in each file (``true_reward``, ``fold_at``, ``laid_at``,
``laid_across``, ``slip``, ``peak_lift``, ``grasped``, ``landing_error``, ``perceived_reward``,
``tier``, ``task`` as JSON, ``teacher`` as JSON) and a ``truth.csv`` beside ``labels.csv`` with
the columns of :data:`TRUTH_COLUMNS`.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ordirl_batch import atomic
from ordirl_batch.io.mcap_writer import write_episode
from ordirl_batch.schemas import validate
from ordirl_batch.sim.arm import JOINT_NAMES, Arm
from ordirl_batch.sim.fold_task import FoldOutcome, FoldTask
from ordirl_batch.sim.teacher import RATER, Teacher

SIM_METADATA = "ordirl.sim"
LABELS_FILE = "labels.csv"
TRUTH_FILE = "truth.csv"
LABEL_COLUMNS = ("episode_id", "tier", "rater", "note")
TRUTH_COLUMNS = ("episode_id", "true_reward", "tier", "perceived_reward", "fold_at", "laid_at",
                 "laid_across", "slip", "peak_lift", "grasped")
# Recordings start at a fixed wall-clock epoch (2026-01-01T00:00:00Z), one minute per episode.
EPOCH_NS = 1_767_225_600 * 1_000_000_000


@dataclass(frozen=True)
class Rollout:
    """A recorded, graded execution: ``t (M,)`` s from 0, ``q (M, 7)``, ``poses (M, 7)``."""

    episode_id: str
    t: np.ndarray
    q: np.ndarray
    poses: np.ndarray
    outcome: FoldOutcome
    perceived_reward: float
    tier: int


def rollout(arm: Arm, episode_id: str, t: np.ndarray, q_cmd: np.ndarray, task: FoldTask,
            teacher: Teacher) -> Rollout:
    """Play ``q_cmd (T, 7)`` at times ``t (T,)`` on ``arm``, grade the fold it produced."""
    t_rec, q_rec, poses = arm.play(t, q_cmd)
    outcome = task.outcome(poses)
    perceived, tier = teacher.grade(outcome.true_reward, episode_id)
    return Rollout(episode_id, t_rec, q_rec, poses, outcome, perceived, tier)


def tier_name(tier: int) -> str:
    """The label written in ``labels.csv``: the tier index ``0..C-1`` (worst to best), as
    ``ordirl ingest`` reads it without ``--tiers``."""
    return str(int(tier))


def write_rollout(path: Path, ro: Rollout, task: FoldTask, teacher: Teacher, index: int,
                  metadata: Mapping[str, Mapping[str, str]] | None = None) -> Path:
    """Write the rollout as ROS 2 JointState + Foxglove pose MCAP with its ``ordirl.sim`` record."""
    sim = {
        **{k: json.dumps(v) for k, v in ro.outcome.as_dict().items()},
        "perceived_reward": json.dumps(ro.perceived_reward),
        "tier": str(ro.tier),
        "task": json.dumps(task.as_dict()),
        "teacher": json.dumps(asdict(teacher)),
    }
    validate(sim, "sim_record", path)
    t_ns = EPOCH_NS + index * 60_000_000_000 + np.round(ro.t * 1e9).astype(np.int64)
    return write_episode(path, t_ns, ro.q, JOINT_NAMES, poses=ro.poses,
                         metadata={**(metadata or {}), SIM_METADATA: sim})


def write_tables(out_dir: Path, rollouts: Sequence[Rollout], note: str) -> Path:
    """Write ``labels.csv`` (the teacher's) and ``truth.csv`` (hidden) in ``out_dir``."""
    labels = [{"episode_id": r.episode_id, "tier": tier_name(r.tier), "rater": RATER,
               "note": note} for r in rollouts]
    truth = [{"episode_id": r.episode_id, "true_reward": f"{r.outcome.true_reward:.6f}",
              "tier": r.tier, "perceived_reward": f"{r.perceived_reward:.6f}",
              "fold_at": f"{r.outcome.fold_at:.6f}", "laid_at": f"{r.outcome.laid_at:.6f}",
              "laid_across": f"{r.outcome.laid_across:.6f}", "slip": f"{r.outcome.slip:.6f}",
              "peak_lift": f"{r.outcome.peak_lift:.6f}", "grasped": int(r.outcome.grasped)}
             for r in rollouts]
    atomic.write_text(out_dir / TRUTH_FILE, _csv(TRUTH_COLUMNS, truth))
    path = out_dir / LABELS_FILE
    atomic.write_text(path, _csv(LABEL_COLUMNS, labels))
    return path


def read_truth(path: str | Path) -> dict[str, float]:
    """``episode_id -> true_reward`` from a ``truth.csv``."""
    with open(path, newline="") as f:
        return {row["episode_id"]: float(row["true_reward"]) for row in csv.DictReader(f)}


def _csv(columns: Sequence[str], rows: Sequence[Mapping[str, object]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()
