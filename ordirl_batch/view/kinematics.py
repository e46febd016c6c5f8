"""Forward kinematics of a serial URDF chain, for the end-effector paths of the recording.

The URDF is parsed with Rerun's own loader (``rerun.urdf.UrdfTree``, the parser that also shows
the robot model), so the path drawn and the robot drawn come from one reading of the file. The
chain runs from the root link to the child link of the last named joint; the kinematics itself is
numpy float64: for each joint ``T_parent_child(q) = Trans(xyz) Rot(rpy) Rot(axis, q)`` (revolute,
continuous) or ``Trans(xyz) Rot(rpy) Trans(axis q)`` (prismatic), ``Trans(xyz) Rot(rpy)`` (fixed),
with the URDF convention ``Rot(rpy) = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from ordirl_batch.errors import InputDataError

_MOVING = ("revolute", "continuous", "prismatic")


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``, shape ``(3, 3)``."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def _axis_angle(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rodrigues rotations about ``axis (3,)`` by angles ``q (T,)``, shape ``(T, 3, 3)``."""
    k = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3)[None] + s * K[None] + (1.0 - c) * (K @ K)[None]


def _matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(T, 3, 3)`` -> unit quaternions ``(T, 4)`` as x, y, z, w (w >= 0)."""
    T = R.shape[0]
    q = np.empty((T, 4))
    tr = np.trace(R, axis1=1, axis2=2)
    for i in range(T):  # Shepperd's method: pick the largest pivot for stability
        m = R[i]
        if tr[i] > 0:
            s = 2.0 * np.sqrt(tr[i] + 1.0)
            q[i] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s,
                    0.25 * s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s,
                    (m[2, 1] - m[1, 2]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q[i] = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s,
                    (m[0, 2] - m[2, 0]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q[i] = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s,
                    (m[1, 0] - m[0, 1]) / s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, 3:4] < 0, -q, q)


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    xyz: np.ndarray  # (3,)
    R0: np.ndarray  # (3, 3), the origin's rotation
    axis: np.ndarray  # (3,)
    column: int  # column of the trajectory feeding this joint, -1 for a fixed joint


@dataclass(frozen=True)
class UrdfChain:
    """The serial chain of a URDF that the named joints drive.

    Attributes:
        urdf: the URDF file.
        robot_name: the robot's name in the URDF (Rerun logs the model under it).
        joint_names: the trajectory's channels, in column order (``d``).
        end_link: the link whose frame is the end effector (child of the last named joint).
    """

    urdf: Path
    robot_name: str
    joint_names: tuple[str, ...]
    end_link: str
    _joints: tuple[_Joint, ...]

    @classmethod
    def from_file(cls, urdf: str | Path, joint_names: Sequence[str]) -> UrdfChain:
        """Read ``urdf`` and find the chain from its root to the child of the last named joint.

        Raises:
            InputDataError: the file does not parse, a named joint is missing, not on the chain,
                or not a single-axis joint.
        """
        urdf = Path(urdf)
        names = tuple(str(n) for n in joint_names)
        if not urdf.is_file():
            raise InputDataError("URDF file not found", urdf)
        try:
            tree = rr.urdf.UrdfTree.from_file_path(urdf)
        except Exception as e:  # the Rust parser raises plain exceptions
            raise InputDataError(f"URDF does not parse ({e})", urdf) from None
        by_child = {j.child_link: j for j in tree.joints()}
        by_name = {j.name: j for j in tree.joints()}
        missing = [n for n in names if n not in by_name]
        if not names or missing:
            raise InputDataError(f"joint(s) {missing or list(names)} of the campaign's channels "
                                 f"are not in the URDF (it has {sorted(by_name)})", urdf)
        end_link = by_name[names[-1]].child_link
        chain, link = [], end_link
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].parent_link
        chain.reverse()
        on_chain = {j.name for j in chain}
        off = [n for n in names if n not in on_chain]
        if off:
            raise InputDataError(f"joint(s) {off} are not on the chain from {link!r} to "
                                 f"{end_link!r}", urdf)
        column = {n: i for i, n in enumerate(names)}
        joints = []
        for j in chain:
            kind = j.joint_type.lower()
            if j.name in column and kind not in _MOVING:
                raise InputDataError(f"joint {j.name!r} is {kind}, not a single-axis joint", urdf)
            joints.append(_Joint(j.name, kind, np.asarray(j.origin_xyz, dtype=np.float64),
                                 _rpy_matrix(j.origin_rpy), np.asarray(j.axis, dtype=np.float64),
                                 column.get(j.name, -1) if kind in _MOVING else -1))
        return cls(urdf, tree.name, names, end_link, tuple(joints))

    def poses(self, Q: np.ndarray) -> np.ndarray:
        """End-link poses in the URDF root frame.

        Args:
            Q: joint positions, shape ``(T, d)``, columns in ``joint_names`` order.

        Returns:
            Poses, shape ``(T, 7)``: ``x, y, z, qx, qy, qz, qw``.
        """
        Q = np.asarray(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != len(self.joint_names):
            raise InputDataError(f"joint positions must be (T, {len(self.joint_names)}), "
                                 f"got {Q.shape}", self.urdf)
        T = Q.shape[0]
        R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        p = np.zeros((T, 3))
        for j in self._joints:
            # Origin of the joint: p += R xyz, R = R R0.
            p = p + R @ j.xyz
            R = R @ j.R0
            if j.column < 0:
                continue
            q = Q[:, j.column]
            if j.kind == "prismatic":
                p = p + (R @ j.axis) * q[:, None]
            else:
                R = R @ _axis_angle(j.axis, q)
        return np.hstack([p, _matrix_to_quat_xyzw(R)])
