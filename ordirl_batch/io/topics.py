"""Which topics of a recording are read: by name (``--topic``, repeatable) or by schema name.

JointState (ROS 2 ``sensor_msgs/msg/JointState`` or ``foxglove.JointStates``) is preferred over
``foxglove.PoseInFrame``; several candidates of the preferred kind need ``--topic``. Several
topics are read together only when all are joint-state topics (one per arm on a bimanual rig).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ordirl_batch.constants import (
    FOXGLOVE_JOINT_STATES_SCHEMA,
    FOXGLOVE_POSE_SCHEMA,
    JOINT_STATE_SCHEMA,
)
from ordirl_batch.errors import McapInputError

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
        raise McapInputError(f"several candidate topics: {listed}; choose one with --topic, or "
                             "repeat --topic to read several arms as one episode", path)
    chosen = preferred[0]
    note = f"read {chosen.describe()}"
    if joints and poses:
        note += f", not the pose topic {', '.join(p.topic for p in poses)}"
    return chosen, note


def choose_topics(topics: Sequence[TopicInfo], wanted: Sequence[str] | None,
                  path: Path) -> tuple[tuple[TopicInfo, ...], str | None]:
    """The channels to read, in ``wanted`` order (``None``: one, found by schema name)."""
    if not wanted:
        chosen, note = choose_topic(topics, None, path)
        return (chosen,), note
    if len(set(wanted)) != len(wanted):
        raise McapInputError(f"--topic given twice for the same topic: {list(wanted)}", path)
    chosen = tuple(choose_topic(topics, w, path)[0] for w in wanted)
    if len(chosen) > 1 and any(c.schema_name not in JOINT_SCHEMAS for c in chosen):
        listed = ", ".join(c.describe() for c in chosen)
        raise McapInputError(f"several topics are read together only when all are joint states; "
                             f"got {listed}", path)
    return chosen, None
