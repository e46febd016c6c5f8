"""Write demonstrations and proposals as real MCAP files (ROS 2 JointState CDR + Foxglove JSON).

One function, :func:`write_episode`, used by the sample-log generator, ``ordirl propose`` and the
simulator, so that every file we write is the file a real robot would record.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer

from ordirl_batch import atomic
from ordirl_batch.constants import (
    DEFAULT_JOINT_TOPIC,
    DEFAULT_POSE_TOPIC,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
    JSON_ENCODING,
    JSONSCHEMA_ENCODING,
)
from ordirl_batch.errors import InputDataError
from ordirl_batch.io.msgdefs import JOINT_STATE_MSGDEF, foxglove_pose_schema_bytes


def _stamp(t_ns: int) -> tuple[int, int]:
    return int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)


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
    names = [str(n) for n in joint_names]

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
            for i, t in enumerate(t_ns.tolist()):
                sec, nsec = _stamp(t)
                msg = {
                    "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
                    "name": names,
                    "position": positions[i].tolist(),
                    "velocity": [] if velocities is None else np.asarray(velocities[i]).tolist(),
                    "effort": [],
                }
                writer.write_message(joint_topic, schema, msg, log_time=t, publish_time=t,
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
