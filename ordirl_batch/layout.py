""":class:`TopicLayout`: one topic of a campaign's recordings and its columns.

Its own module (re-exported by ``ordirl_batch.campaign``) so that the per-file work of ingest,
which returns layouts, imports neither polars nor jsonschema: a fresh Ray worker imports only what
a recording's read needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ordirl_batch.errors import CampaignError


@dataclass(frozen=True)
class TopicLayout:
    """One topic of the campaign's recordings and its columns (``manifest.channel_layout``).

    Attributes:
        topic: the MCAP topic (one per arm on a bimanual rig).
        schema_name: its schema.
        names: joint names as in the messages' ``name`` field, in column order; ``()`` when the
            recordings had empty name arrays (read positionally).
        channels: the columns of this topic in ``Manifest.channels`` (names prefixed by the topic
            where two topics share a name; ``joint_0``... or ``--joints`` names when unnamed).
    """

    topic: str
    schema_name: str
    names: tuple[str, ...]
    channels: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "channels", tuple(self.channels))
        if self.names and len(self.names) != len(self.channels):
            raise CampaignError(f"channel_layout: topic {self.topic!r} has {len(self.names)} "
                                f"names but {len(self.channels)} channels")

    def to_json(self) -> dict[str, Any]:
        return {"topic": self.topic, "schema_name": self.schema_name, "names": list(self.names),
                "channels": list(self.channels)}
