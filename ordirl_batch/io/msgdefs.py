"""Message definitions we write: ROS 2 ``.msg`` text (for CDR) and Foxglove JSON schemas.

The ROS 2 text uses the concatenated form that rosbag2 stores in MCAP schema records.
"""

from __future__ import annotations

import json

from ordirl_batch.schemas import load_schema

_SEP = "=" * 80

JOINT_STATE_MSGDEF = f"""std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def foxglove_pose_schema_bytes() -> bytes:
    """The ``foxglove.PoseInFrame`` JSON schema, loaded from ``schemas/``."""
    return json.dumps(load_schema("foxglove.PoseInFrame")).encode()
