"""Read one demonstration out of an MCAP file.

Topic discovery by schema name, ROS 2 ``sensor_msgs/msg/JointState`` (CDR, numpy fast path with
mcap-ros2-support as the fallback), Foxglove JSON ``foxglove.JointStates`` and
``foxglove.PoseInFrame`` (quaternion signs made continuous), metadata records, chunk CRCs validated.
The file is read in one bounded linear pass (``io.mcap_chunks.scan_file``: chunk sizes capped,
decompression bounded), so a truncated file keeps the records that survive; a file cut inside its
summary section keeps all its data and is not partial.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import SeekingReader

from ordirl_batch.constants import (
    FOXGLOVE_JOINT_STATES_SCHEMA,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
)
from ordirl_batch.errors import McapInputError
from ordirl_batch.io.mcap_chunks import (
    DEFAULT_MAX_CHUNK_BYTES,
    MCAP_MAGIC,
    McapScan,
    MessageBlock,
    _why,
    scan_file,
)
from ordirl_batch.io.mcap_decode import continuous_quaternions, decode_topic

JOINT_SCHEMAS = (JOINT_STATE_SCHEMA, FOXGLOVE_JOINT_STATES_SCHEMA)  # the preferred kind
SUPPORTED_SCHEMAS = (*JOINT_SCHEMAS, FOXGLOVE_POSE_SCHEMA)


@dataclass(frozen=True)
class TopicInfo:
    """One channel of a file: topic, schema, message encoding, message count (None: unknown)."""

    topic: str
    schema_name: str
    message_encoding: str
    n_messages: int | None = None

    def describe(self) -> str:
        return f"{self.topic} ({self.schema_name or 'no schema'})"


@dataclass(frozen=True)
class RawEpisode:
    """The recorded signal of one file, before trimming and alignment.

    Attributes:
        path: the file read.
        topic, schema_name: the channel read.
        channels: channel names in column order (joint names, or ``POSE_CHANNELS``).
        t: sample times in seconds from the first sample, shape ``(T,)``, strictly increasing.
        positions: shape ``(T, d)``, float64, finite.
        metadata: MCAP metadata records, name -> string map.
        partial: True when the file was truncated and only the surviving messages were read.
        topic_note: how the topic was chosen (None when given by the caller).
    """

    path: Path
    topic: str
    schema_name: str
    channels: tuple[str, ...]
    t: np.ndarray
    positions: np.ndarray
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    partial: bool = False
    topic_note: str | None = None

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])


def choose_topic(
    topics: Sequence[TopicInfo], topic: str | None, path: Path
) -> tuple[TopicInfo, str | None]:
    """Pick the channel to read: ``topic`` if given, else by schema name (JointState preferred).

    Returns the channel and a note saying what was chosen (None when ``topic`` was given).
    """
    found = ", ".join(t.describe() for t in topics) or "none"
    if topic is not None:
        match = [t for t in topics if t.topic == topic]
        if not match:
            if not any(t.schema_name in SUPPORTED_SCHEMAS for t in topics):
                raise McapInputError(f"no joint-state or pose topic; topics found: {found} "
                                     f"(looking for {topic!r})", path)
            raise McapInputError(f"topic {topic!r} not in file; topics found: {found}", path)
        if match[0].schema_name not in SUPPORTED_SCHEMAS:
            raise McapInputError(f"topic {topic!r} has schema {match[0].schema_name!r}; supported: "
                                 f"{', '.join(SUPPORTED_SCHEMAS)}", path)
        return match[0], None
    joints = [t for t in topics if t.schema_name in JOINT_SCHEMAS]
    poses = [t for t in topics if t.schema_name == FOXGLOVE_POSE_SCHEMA]
    preferred = joints or poses
    if not preferred:
        raise McapInputError(f"no joint-state or pose topic; topics found: {found}", path)
    if len(preferred) > 1:
        listed = ", ".join(t.describe() for t in preferred)
        raise McapInputError(f"several candidate topics: {listed}; choose one with --topic", path)
    chosen = preferred[0]
    note = f"read {chosen.describe()}"
    if joints and poses:
        note += f", not the pose topic {', '.join(p.topic for p in poses)}"
    return chosen, note


def list_topics(path: str | Path) -> list[TopicInfo]:
    """The channels of a complete MCAP file (from its summary)."""
    path = Path(path)
    data = _read_bytes(path)
    try:
        reader = SeekingReader(io.BytesIO(data))
        summary = reader.get_summary()
    except Exception as e:  # noqa: BLE001 - the mcap reader raises struct.error and others
        raise McapInputError(f"cannot read the MCAP summary ({_why(e)})", path) from None
    if summary is None:
        raise McapInputError("MCAP file has no summary section", path)
    return _topics_from_summary(summary)


def read_episode(path: str | Path, topic: str | None = None, *,
                 max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES) -> RawEpisode:
    """Read the joint-state (or pose) signal and the metadata records of one MCAP file.

    Raises :class:`McapInputError` for an empty file, a file that is not MCAP, a chunk over
    ``max_chunk_bytes`` uncompressed, a corrupt chunk (CRC mismatch), no usable topic, malformed
    messages or non-finite positions. A truncated file is read as far as it goes and returned
    with ``partial=True``.
    """
    path = Path(path)

    def keep(channel, schema) -> bool:  # the messages worth holding: those we can decode
        return channel.topic == topic or (schema is not None and schema.name in SUPPORTED_SCHEMAS)

    scan = scan_file(path, keep, max_chunk_bytes=max_chunk_bytes)
    return _episode_from_scan(path, scan, topic)


def _topics_from_scan(scan: McapScan) -> list[TopicInfo]:
    out = []
    for ch in scan.channels.values():
        schema = scan.schema_of(ch)
        out.append(TopicInfo(ch.topic, schema.name if schema else "", ch.message_encoding,
                             scan.counts.get(ch.id, 0)))
    return sorted(out, key=lambda t: t.topic)


def _episode_from_scan(path: Path, scan: McapScan, topic: str | None) -> RawEpisode:
    """Choose the topic and decode it; ``partial`` unless the data section was whole."""
    partial = not scan.complete
    n = sum(scan.counts.values())
    try:
        chosen, note = choose_topic(_topics_from_scan(scan), topic, path)
    except McapInputError as e:
        if not partial:
            raise
        raise McapInputError(f"truncated MCAP file: too little survives ({n} messages "
                             f"recovered, {str(e).removeprefix(f'{path}: ')})", path) from None
    block = scan.block(chosen.topic)
    if partial and block is None:
        raise McapInputError(f"truncated MCAP file: too little survives (0 messages on "
                             f"{chosen.topic!r}, {n} in all)", path)
    return _decode(path, chosen, block, scan.metadata, partial=partial, note=note)


def _read_bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise McapInputError(f"cannot read file ({e.strerror})", path) from None
    if not data:
        raise McapInputError("empty file (0 bytes)", path)
    if not data.startswith(MCAP_MAGIC):
        raise McapInputError("not an MCAP file (bad magic bytes)", path)
    return data


def _topics_from_summary(summary: Any) -> list[TopicInfo]:
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = []
    for ch in summary.channels.values():
        schema = summary.schemas.get(ch.schema_id)
        out.append(TopicInfo(ch.topic, schema.name if schema else "", ch.message_encoding,
                             counts.get(ch.id)))
    return sorted(out, key=lambda t: t.topic)


# --- decoding -------------------------------------------------------------------------------
def _stamp_or_log_time(stamps: np.ndarray, log_times: np.ndarray) -> np.ndarray:
    return stamps if np.any(stamps != stamps[0]) else log_times


def _decode(path: Path, chosen: TopicInfo, block: MessageBlock | None, metadata: dict, *,
            partial: bool, note: str | None) -> RawEpisode:
    if block is None or not len(block):
        raise McapInputError(f"topic {chosen.topic!r} holds no messages", path)
    arrays = decode_topic(path, block)
    channels, Y = arrays.names, arrays.positions
    if not channels:
        raise McapInputError("message 0: joint names [] empty or repeated", path)
    t_ns = _stamp_or_log_time(arrays.stamp_ns, arrays.log_ns)
    bad = ~np.isfinite(Y)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise McapInputError(f"non-finite position {Y[k, j]} in channel {channels[j]!r} at "
                             f"message {k} ({int(bad.sum())} values in all)", path)
    order = np.argsort(t_ns, kind="stable")
    t_ns, Y = t_ns[order], Y[order]
    keep = np.concatenate([[True], np.diff(t_ns) > 0])  # drop repeated time stamps
    t_ns, Y = t_ns[keep], Y[keep]
    if chosen.schema_name == FOXGLOVE_POSE_SCHEMA:
        Y = continuous_quaternions(Y)
    t = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    return RawEpisode(path, chosen.topic, chosen.schema_name, channels, t, Y, metadata, partial,
                      note)
