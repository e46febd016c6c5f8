"""Message definitions we write: ROS 2 ``.msg`` text (for CDR) and Foxglove JSON schemas.

The ROS 2 text uses the concatenated form that rosbag2 stores in MCAP schema records: the
top-level ``.msg`` (field lines of ROS 2's ``sensor_msgs`` / ``trajectory_msgs``, comments left
out), then each dependency after a separator line and ``MSG: package/Type``.
"""

from __future__ import annotations

import json

from ordirl_batch.schemas import load_schema

_SEP = "=" * 80

# The dependencies both messages share: std_msgs/Header and its builtin_interfaces/Time.
_HEADER_DEPS = f"""{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

JOINT_STATE_MSGDEF = (
    """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
"""
    + _HEADER_DEPS
)


# trajectory_msgs/msg/JointTrajectory and JointTrajectoryPoint (ROS 2 Humble ... Rolling), with
# builtin_interfaces/Duration for time_from_start: what joint_trajectory_controller consumes.
JOINT_TRAJECTORY_MSGDEF = (
    """std_msgs/Header header
string[] joint_names
JointTrajectoryPoint[] points
"""
    + _HEADER_DEPS
    + f"""{_SEP}
MSG: trajectory_msgs/JointTrajectoryPoint
float64[] positions
float64[] velocities
float64[] accelerations
float64[] effort
builtin_interfaces/Duration time_from_start
{_SEP}
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
"""
)


def foxglove_pose_schema_bytes() -> bytes:
    """The ``foxglove.PoseInFrame`` JSON schema, loaded from ``schemas/``."""
    return json.dumps(load_schema("foxglove.PoseInFrame")).encode()
