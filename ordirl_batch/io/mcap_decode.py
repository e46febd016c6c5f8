"""Decode the messages of one MCAP channel into arrays (times, positions, channel names).

ROS 2 ``sensor_msgs/msg/JointState`` (CDR, mcap-ros2-support's decoder), Foxglove JSON
``foxglove.JointStates`` and ``foxglove.PoseInFrame``. Joints are matched by name, so their order
may change from message to message. Errors name the file, the message and the field.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from mcap.records import Channel, Message
from mcap_ros2.decoder import DecoderFactory

from ordirl_batch.constants import (
    CDR_ENCODING,
    FOXGLOVE_JOINT_STATES_SCHEMA,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
    JSON_ENCODING,
    POSE_CHANNELS,
)
from ordirl_batch.errors import McapInputError


def decode_messages(path: Path, schema_name: str,
                    items: list) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Decode ``(schema, channel, message)`` items of one topic.

    Returns:
        channel names ``(d,)`` (joint names in the first message's order, or ``POSE_CHANNELS``),
        times in ns ``(T,)`` (header stamps, or log times when the stamps are all equal) and
        positions ``(T, d)`` in message order.
    """
    if schema_name == JOINT_STATE_SCHEMA:
        return _decode_joint_state(path, items)
    if schema_name == FOXGLOVE_JOINT_STATES_SCHEMA:
        return _decode_json_joints(path, items)
    if schema_name == FOXGLOVE_POSE_SCHEMA:
        return _decode_pose(path, items)
    raise McapInputError(f"cannot decode schema {schema_name!r}", path)


def _why(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


def _check_encoding(path: Path, ch: Channel, want: str) -> None:
    if ch.message_encoding != want:
        raise McapInputError(f"topic {ch.topic!r} has message encoding {ch.message_encoding!r}, "
                             f"expected {want!r}", path)


def _stamp_or_log_time(stamps: list[int], log_times: list[int]) -> np.ndarray:
    s = np.asarray(stamps, dtype=np.int64)
    return s if np.any(s != s[0]) else np.asarray(log_times, dtype=np.int64)


def _by_name(path: Path, names: Sequence[str], ref: tuple[str, ...], values: Sequence[float],
             k: int) -> list[float]:
    """Reorder one message's values into the first message's joint order."""
    if len(values) != len(names):
        raise McapInputError(f"message {k}: {len(names)} joint names but {len(values)} positions",
                             path)
    if set(names) != set(ref) or len(set(names)) != len(names):
        raise McapInputError(f"message {k}: joint names {sorted(names)} differ from the first "
                             f"message's {sorted(ref)}", path)
    index = {n: i for i, n in enumerate(names)}
    return [values[index[n]] for n in ref]


def _decode_joint_state(path: Path, items: list) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    schema, ch = items[0][0], items[0][1]
    _check_encoding(path, ch, CDR_ENCODING)
    try:
        decoder = DecoderFactory().decoder_for(ch.message_encoding, schema)
    except Exception as e:  # noqa: BLE001 - a schema text the ROS 2 parser rejects
        raise McapInputError(f"cannot parse the {JOINT_STATE_SCHEMA} schema ({_why(e)})",
                             path) from None
    if decoder is None:
        raise McapInputError(f"topic {ch.topic!r}: schema encoding is not ros2msg", path)
    rows, stamps, log_times = [], [], []
    ref: tuple[str, ...] | None = None
    for k, (_, _, m) in enumerate(items):
        try:
            msg = decoder(m.data)
        except Exception as e:  # noqa: BLE001 - CDR that does not match the schema
            raise McapInputError(f"message {k} on {ch.topic!r} is not valid CDR ({_why(e)})",
                                 path) from None
        names, pos = msg.name, msg.position
        if ref is None:
            ref = tuple(names)
            if not ref or len(set(ref)) != len(ref):
                raise McapInputError(f"message 0: joint names {list(ref)} empty or repeated", path)
        if names == list(ref) and len(pos) == len(ref):
            rows.append(pos)
        else:
            rows.append(_by_name(path, names, ref, pos, k))
        stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        log_times.append(m.log_time)
    return ref, _stamp_or_log_time(stamps, log_times), np.asarray(rows, dtype=np.float64)


def _json(path: Path, ch: Channel, m: Message, k: int) -> dict:
    try:
        obj = json.loads(m.data)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise McapInputError(f"message {k} on {ch.topic!r} is not JSON ({e})", path) from None
    if not isinstance(obj, dict):
        raise McapInputError(f"message {k} on {ch.topic!r} is not a JSON object", path)
    return obj


def _json_stamp(path: Path, ch, obj: dict, k: int) -> int:
    """Nanoseconds of a Foxglove ``timestamp{sec,nsec}`` (0 when absent); malformed -> error."""
    try:
        ts = obj.get("timestamp") or {}
        return int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0))
    except (AttributeError, TypeError, ValueError) as e:
        raise McapInputError(f"message {k} on {ch.topic!r}: malformed timestamp ({_why(e)})",
                             path) from None


def _decode_json_joints(path: Path, items: list) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    ch = items[0][1]
    _check_encoding(path, ch, JSON_ENCODING)
    rows, stamps, log_times = [], [], []
    ref: tuple[str, ...] | None = None
    for k, (_, _, m) in enumerate(items):
        obj = _json(path, ch, m, k)
        try:
            joints = obj["joints"]
            names = [str(j["name"]) for j in joints]
            pos = [float(j.get("position", np.nan)) for j in joints]
        except (KeyError, TypeError, ValueError) as e:
            raise McapInputError(f"message {k} on {ch.topic!r}: malformed "
                                 f"{FOXGLOVE_JOINT_STATES_SCHEMA} ({_why(e)})", path) from None
        if ref is None:
            ref = tuple(names)
            if not ref or len(set(ref)) != len(ref):
                raise McapInputError(f"message 0: joint names {list(ref)} empty or repeated", path)
        rows.append(pos if names == list(ref) else _by_name(path, names, ref, pos, k))
        stamps.append(_json_stamp(path, ch, obj, k))
        log_times.append(m.log_time)
    return ref, _stamp_or_log_time(stamps, log_times), np.asarray(rows, dtype=np.float64)


def _decode_pose(path: Path, items: list) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    ch = items[0][1]
    _check_encoding(path, ch, JSON_ENCODING)
    rows, stamps, log_times = [], [], []
    for k, (_, _, m) in enumerate(items):
        obj = _json(path, ch, m, k)
        try:
            p, q = obj["pose"]["position"], obj["pose"]["orientation"]
            rows.append([float(p["x"]), float(p["y"]), float(p["z"]),
                         float(q["x"]), float(q["y"]), float(q["z"]), float(q["w"])])
        except (KeyError, TypeError, ValueError) as e:
            raise McapInputError(f"message {k} on {ch.topic!r}: malformed {FOXGLOVE_POSE_SCHEMA} "
                                 f"({_why(e)})", path) from None
        stamps.append(_json_stamp(path, ch, obj, k))
        log_times.append(m.log_time)
    return POSE_CHANNELS, _stamp_or_log_time(stamps, log_times), np.asarray(rows, np.float64)


def continuous_quaternions(Y: np.ndarray) -> np.ndarray:
    """Pose rows ``(T, 7)`` with quaternion signs made continuous (a copy).

    ``q`` and ``-q`` are the same rotation; a fit through a sign flip would be a fit through a
    jump. Each ``q_t`` is negated when its dot product with the (already fixed) ``q_{t-1}`` is
    negative; then the whole episode is negated if needed so that ``w >= 0`` at the first sample,
    making episodes consistent with one another.
    """
    Y = np.array(Y, dtype=np.float64, copy=True)
    Q = Y[:, 3:7]
    if Q.shape[0] == 0:
        return Y
    dots = np.einsum("ij,ij->i", Q[1:], Q[:-1])  # sign of each step before fixing
    # q_t is flipped relative to the raw q_0 when an odd number of raw steps had a negative dot.
    flips = np.concatenate([[0], np.cumsum(dots < 0) % 2])
    sign = np.where(flips == 1, -1.0, 1.0)
    if Q[0, 3] < 0:
        sign = -sign
    Y[:, 3:7] = Q * sign[:, None]
    return Y
