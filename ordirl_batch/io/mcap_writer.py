"""Write demonstrations and proposals as real MCAP files (ROS 2 JointState CDR + Foxglove JSON).

One function, :func:`write_episode`, used by the sample-log generator, ``ordirl propose`` and the
simulator, so that every file we write is the file a real robot would record. A proposal also
holds one ``trajectory_msgs/msg/JointTrajectory`` per controller (:class:`TrajectoryMessage`),
the command a ros2_control ``joint_trajectory_controller`` executes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from ordirl_batch import atomic
from ordirl_batch.constants import (
    DEFAULT_JOINT_TOPIC,
    DEFAULT_POSE_TOPIC,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
    JOINT_TRAJECTORY_SCHEMA,
    JSON_ENCODING,
    JSONSCHEMA_ENCODING,
)
from ordirl_batch.errors import InputDataError
from ordirl_batch.io.msgdefs import (
    JOINT_STATE_MSGDEF,
    JOINT_TRAJECTORY_MSGDEF,
    foxglove_pose_schema_bytes,
)


def _stamp(t_ns: int) -> tuple[int, int]:
    return int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)


@dataclass(frozen=True)
class JointStateTopic:
    """One JointState topic of a file: its ``name`` field and its columns of ``positions``
    (several on a bimanual rig, one per arm)."""

    topic: str
    names: tuple[str, ...]
    columns: tuple[int, ...]


@dataclass(frozen=True)
class TrajectoryMessage:
    """One ``trajectory_msgs/msg/JointTrajectory`` with one point per sample.

    Attributes:
        topic: the controller's command topic.
        joint_names: ``d`` names, in column order.
        time_from_start_ns: ``(T,)`` int64, strictly increasing, the first 0.
        positions, velocities, accelerations: ``(T, d)`` float64.
    """

    topic: str
    joint_names: tuple[str, ...]
    time_from_start_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.time_from_start_ns, dtype=np.int64)
        object.__setattr__(self, "time_from_start_ns", t)
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        shape = (t.shape[0], len(self.joint_names))
        for name in ("positions", "velocities", "accelerations"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise InputDataError(f"JointTrajectory {name} must be {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0) or t[0] < 0:
            raise InputDataError("JointTrajectory time_from_start must be >= 0 and strictly "
                                 "increasing")

    def to_ros(self) -> dict:
        """The message as the dict mcap-ros2-support encodes; header stamp 0 = start on receipt
        (joint_trajectory_controller's convention)."""
        points = []
        for i, t in enumerate(self.time_from_start_ns.tolist()):
            sec, nsec = _stamp(t)
            points.append({"positions": self.positions[i].tolist(),
                           "velocities": self.velocities[i].tolist(),
                           "accelerations": self.accelerations[i].tolist(), "effort": [],
                           "time_from_start": {"sec": sec, "nanosec": nsec}})
        return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                "joint_names": list(self.joint_names), "points": points}


def write_episode(
    path: str | Path,
    t_ns: np.ndarray,
    positions: np.ndarray,
    joint_names: Sequence[str],
    *,
    joint_topic: str = DEFAULT_JOINT_TOPIC,
    velocities: np.ndarray | None = None,
    poses: np.ndarray | None = None,
    pose_topic: str = DEFAULT_POSE_TOPIC,
    frame_id: str = "world",
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    trajectories: Sequence[TrajectoryMessage] = (),
    joint_topics: Sequence[JointStateTopic] | None = None,
) -> Path:
    """Write one episode as an MCAP file, atomically.

    Args:
        path: output ``.mcap`` path; its stem is the episode id.
        t_ns: message log times in nanoseconds, shape ``(T,)``, increasing.
        positions: joint positions, shape ``(T, d)``, columns in ``joint_names`` order.
        joint_names: ``d`` joint names, written in the JointState ``name`` field.
        velocities: optional joint velocities, shape ``(T, d)``.
        poses: optional end-effector poses, shape ``(T, 7)`` as ``x, y, z, qx, qy, qz, qw``,
            written as ``foxglove.PoseInFrame`` JSON on ``pose_topic`` at the same times.
        metadata: MCAP metadata records, name -> string map (e.g. ``ordirl.proposal``).
        trajectories: ``JointTrajectory`` messages (one per controller), each written once on
            its topic at the first log time.
        joint_topics: split the columns over several JointState topics (default: one topic,
            ``joint_topic``, with every column named by ``joint_names``); a topic's ``names`` may
            be empty (a driver that leaves the name array empty).

    Returns:
        The written path.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[0] != t_ns.shape[0]:
        raise InputDataError(f"positions must be (T, d) with T = {t_ns.shape[0]}, "
                             f"got {positions.shape}", path)
    if positions.shape[1] != len(joint_names):
        raise InputDataError(
            f"{len(joint_names)} joint names for {positions.shape[1]} columns", path)
    if poses is not None and np.asarray(poses).shape != (t_ns.shape[0], 7):
        raise InputDataError(f"poses must be (T, 7), got {np.asarray(poses).shape}", path)
    if joint_topics is None:
        joint_topics = [JointStateTopic(joint_topic, tuple(str(n) for n in joint_names),
                                        tuple(range(positions.shape[1])))]
    for jt in joint_topics:
        if jt.names and len(jt.names) != len(jt.columns):
            raise InputDataError(f"topic {jt.topic}: {len(jt.names)} names for "
                                 f"{len(jt.columns)} columns", path)

    def _write(tmp: Path) -> None:
        with open(tmp, "wb") as f, Ros2Writer(f) as writer:
            schema = writer.register_msgdef(JOINT_STATE_SCHEMA, JOINT_STATE_MSGDEF)
            pose_channel = None
            if poses is not None:
                # JSON channels go through the underlying mcap writer (the ROS 2 one is CDR only).
                raw = writer._writer
                pose_schema = raw.register_schema(FOXGLOVE_POSE_SCHEMA, JSONSCHEMA_ENCODING,
                                                  foxglove_pose_schema_bytes())
                pose_channel = raw.register_channel(pose_topic, JSON_ENCODING, pose_schema)
            if trajectories:
                traj_schema = writer.register_msgdef(JOINT_TRAJECTORY_SCHEMA,
                                                     JOINT_TRAJECTORY_MSGDEF)
                t0 = int(t_ns[0])
                for traj in trajectories:
                    writer.write_message(traj.topic, traj_schema, traj.to_ros(), log_time=t0,
                                         publish_time=t0, sequence=0)
            for i, t in enumerate(t_ns.tolist()):
                sec, nsec = _stamp(t)
                for jt in joint_topics:
                    cols = list(jt.columns)
                    msg = {
                        "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
                        "name": list(jt.names),
                        "position": positions[i, cols].tolist(),
                        "velocity": ([] if velocities is None
                                     else np.asarray(velocities[i])[cols].tolist()),
                        "effort": [],
                    }
                    writer.write_message(jt.topic, schema, msg, log_time=t, publish_time=t,
                                         sequence=i)
                if pose_channel is not None:
                    p = poses[i]
                    pose_msg = {
                        "timestamp": {"sec": sec, "nsec": nsec},
                        "frame_id": frame_id,
                        "pose": {
                            "position": {"x": p[0], "y": p[1], "z": p[2]},
                            "orientation": {"x": p[3], "y": p[4], "z": p[5], "w": p[6]},
                        },
                    }
                    writer._writer.add_message(pose_channel, log_time=t, publish_time=t,
                                               sequence=i,
                                               data=json.dumps(pose_msg, default=float).encode())
            for name, record in (metadata or {}).items():
                writer.add_metadata(name, {str(k): str(v) for k, v in record.items()})

    path = Path(path)
    atomic.write_with(path, _write)
    return path
