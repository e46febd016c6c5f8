"""Read one demonstration out of an MCAP file.

Topic discovery by schema name, ROS 2 ``sensor_msgs/msg/JointState`` (CDR, decoded by
mcap-ros2-support), Foxglove JSON ``foxglove.JointStates`` and ``foxglove.PoseInFrame`` (quaternion
signs made continuous), metadata records, chunk CRCs validated, and truncated files recovered by
reading the record stream linearly, as mcap's ``NonSeekingReader`` does (the seeking reader needs
the footer); a file cut inside its summary section keeps all its data and is not partial.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Channel, DataEnd, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from ordirl_batch.constants import (
    FOXGLOVE_JOINT_STATES_SCHEMA,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
)
from ordirl_batch.errors import McapInputError
from ordirl_batch.io.mcap_decode import _why, continuous_quaternions, decode_messages

MCAP_MAGIC = b"\x89MCAP0\r\n"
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


def read_episode(path: str | Path, topic: str | None = None) -> RawEpisode:
    """Read the joint-state (or pose) signal and the metadata records of one MCAP file.

    Raises :class:`McapInputError` for an empty file, a file that is not MCAP, a corrupt chunk
    (CRC mismatch), no usable topic, malformed messages or non-finite positions. A truncated file
    is read as far as it goes and returned with ``partial=True``.
    """
    path = Path(path)
    data = _read_bytes(path)
    try:
        return _read_complete(path, data, topic)
    except _Truncated:
        return _read_truncated(path, data, topic)


# --- the two ways of reading ----------------------------------------------------------------
class _Truncated(Exception):
    """The seeking reader could not find a summary: read the stream linearly instead."""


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


def _read_complete(path: Path, data: bytes, topic: str | None) -> RawEpisode:
    try:
        reader = SeekingReader(io.BytesIO(data), validate_crcs=True)
        summary = reader.get_summary()
    except Exception as e:  # noqa: BLE001 - footer or summary unreadable: truncated
        raise _Truncated() from e
    if summary is None or not summary.chunk_indexes:
        raise _Truncated()
    chosen, note = choose_topic(_topics_from_summary(summary), topic, path)
    try:
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        items = [(s, c, m) for s, c, m in reader.iter_messages(topics=[chosen.topic],
                                                             log_time_order=False)]
    except CRCValidationError as e:
        raise McapInputError(f"corrupt chunk ({e})", path) from None
    except Exception as e:  # noqa: BLE001 - zstd/lz4 errors, bad records inside a chunk
        raise McapInputError(f"corrupt chunk ({_why(e)})", path) from None
    return _decode(path, chosen, items, metadata, partial=False, note=note)


def _read_truncated(path: Path, data: bytes, topic: str | None) -> RawEpisode:
    """One linear pass over the records (what the non-seeking reader does), keeping what
    survives. ``partial`` unless the data section is complete (its DataEnd record was read)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    by_channel: dict[int, list[tuple[Schema | None, Channel, Message]]] = {}
    metadata: dict[str, dict[str, str]] = {}
    complete = False
    try:
        for record in StreamReader(io.BytesIO(data), validate_crcs=True).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message) and record.channel_id in channels:
                ch = channels[record.channel_id]
                by_channel.setdefault(ch.id, []).append((schemas.get(ch.schema_id), ch, record))
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, DataEnd):
                complete = True
                break
    except CRCValidationError as e:
        raise McapInputError(f"corrupt chunk ({e})", path) from None
    except Exception:  # noqa: BLE001 - EndOfFile, RecordLengthLimitExceeded, struct.error...
        pass  # the stream ends inside a record: keep what came before
    partial = not complete
    topics = sorted((TopicInfo(ch.topic, schemas[ch.schema_id].name if ch.schema_id in schemas
                               else "", ch.message_encoding, len(by_channel.get(ch.id, [])))
                     for ch in channels.values()), key=lambda t: t.topic)
    n = sum(len(v) for v in by_channel.values())
    try:
        chosen, note = choose_topic(topics, topic, path)
    except McapInputError as e:
        if not partial:
            raise
        raise McapInputError(f"truncated MCAP file: too little survives ({n} messages "
                             f"recovered, {str(e).removeprefix(f'{path}: ')})", path) from None
    items = [it for ch_id, v in by_channel.items() if channels[ch_id].topic == chosen.topic
             for it in v]
    if partial and not items:
        raise McapInputError(f"truncated MCAP file: too little survives (0 messages on "
                             f"{chosen.topic!r}, {n} in all)", path)
    return _decode(path, chosen, items, metadata, partial=partial, note=note)


# --- decoding -------------------------------------------------------------------------------
def _decode(path: Path, chosen: TopicInfo, items: list, metadata: dict, *, partial: bool,
            note: str | None) -> RawEpisode:
    if not items:
        raise McapInputError(f"topic {chosen.topic!r} holds no messages", path)
    channels, t_ns, Y = decode_messages(path, chosen.schema_name, items)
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
