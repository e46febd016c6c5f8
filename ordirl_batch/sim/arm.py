"""The simulated robot: a 7-DoF KUKA iiwa from ``pybullet_data`` on a table, pybullet DIRECT mode.

The arm is mounted at the table's edge: its base sits at the world origin, level with the table
top (``TABLE_TOP_Z = 0``), and the table extends along +x in front of it. The end effector is the
flange frame of ``lbr_iiwa_link_7`` (link index 6); a towel edge held in the gripper moves with it.

Executions are position-controlled playback: the commanded joint trajectory is interpolated to the
physics rate (``SIM_RATE_HZ``), tracked by pybullet's joint position motors with
``stepSimulation``, and recorded at ``RECORD_RATE_HZ``, as a real robot's driver would record its
``/joint_states``. Every playback starts from a fresh state, so a rollout depends only on its input.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pybullet_data

from ordirl_batch.errors import InputDataError


@contextlib.contextmanager
def _fd2_to_devnull() -> Iterator[None]:
    """File descriptor 2 points at /dev/null inside the block and is restored on leaving it
    (C-level ``printf`` to stderr included; Python's own stderr is flushed first)."""
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


@functools.cache
def _pybullet() -> ModuleType:
    """pybullet, imported on first use (the first :class:`Arm`) without its "pybullet build time"
    line, a C printf to stderr at import: importing this module changes no process state."""
    with _fd2_to_devnull():
        import pybullet
    return pybullet


ARM_URDF = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
TABLE_URDF = Path(pybullet_data.getDataPath()) / "table" / "table.urdf"
JOINT_NAMES = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
EE_LINK = 6
TABLE_TOP_Z = 0.0
_TABLE_URDF_TOP = 0.625  # height of table.urdf's top surface above its base
_TABLE_POSITION = (0.55, 0.0, TABLE_TOP_Z - _TABLE_URDF_TOP)

SIM_RATE_HZ = 200
RECORD_RATE_HZ = 100
MOTOR_FORCE = 300.0  # N m, the URDF's effort limit
POSITION_GAIN = 0.3
VELOCITY_GAIN = 1.0

# A planar configuration (joints 1, 3, 5, 7 at zero) with the flange 0.15 m above the towel's
# centre (0.6, 0, 0.15), pointing down: the rest pose of the IK, so that every solution keeps
# this elbow-up posture (no mirrored branches of joints 1/3/5/7 between demonstrations).
HOME_Q = np.array([0.0, 1.1, 0.0, -1.45, 0.0, 0.6, 0.0])


class Arm:
    """One pybullet DIRECT client holding the arm and the table.

    Use as a context manager (``with Arm() as arm:``) or call :meth:`close`.
    """

    def __init__(self) -> None:
        self._p = p = _pybullet()
        self._c = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=self._c)
        p.setTimeStep(1.0 / SIM_RATE_HZ, physicsClientId=self._c)
        self.robot = p.loadURDF(str(ARM_URDF), [0, 0, 0], useFixedBase=True,
                                physicsClientId=self._c)
        self.table = p.loadURDF(str(TABLE_URDF), list(_TABLE_POSITION), useFixedBase=True,
                                physicsClientId=self._c)
        # The towel lies on the table and the gripper touches it: no arm-table contacts.
        for link in range(-1, p.getNumJoints(self.robot, physicsClientId=self._c)):
            p.setCollisionFilterPair(self.robot, self.table, link, -1, 0, physicsClientId=self._c)
        info = [p.getJointInfo(self.robot, j, physicsClientId=self._c) for j in range(7)]
        names = tuple(i[1].decode() for i in info)
        if names != JOINT_NAMES:  # pragma: no cover - a different pybullet_data
            raise InputDataError(f"joint names {names}, expected {JOINT_NAMES}", ARM_URDF)
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    # --- lifecycle -------------------------------------------------------------------------------
    def close(self) -> None:
        if self._c is not None and self._p.isConnected(self._c):
            self._p.disconnect(self._c)
        self._c = None

    def __enter__(self) -> Arm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- kinematics ------------------------------------------------------------------------------
    def _set(self, q: np.ndarray) -> None:
        for j in range(7):
            self._p.resetJointState(self.robot, j, float(q[j]), 0.0, physicsClientId=self._c)

    def _ee(self) -> np.ndarray:
        s = self._p.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True,
                           physicsClientId=self._c)
        return np.array([*s[4], *s[5]], dtype=np.float64)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """End-effector poses ``(T, 7)`` (x, y, z, qx, qy, qz, qw) of joint positions ``(T, 7)``."""
        q = _check_q(q)
        out = np.empty((q.shape[0], 7))
        for i in range(q.shape[0]):
            self._set(q[i])
            out[i] = self._ee()
        return out

    def ik(self, poses: np.ndarray, q0: np.ndarray | None = None) -> np.ndarray:
        """Joint positions ``(T, 7)`` reaching poses ``(T, 7)``, each step seeded by the last.

        The first step starts from ``q0`` (default: ``HOME_Q`` turned by joint 1 towards the
        first pose); the null space is pulled towards ``HOME_Q`` so the posture stays the same.
        """
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 7 or not np.all(np.isfinite(poses)):
            raise InputDataError(f"poses must be finite (T, 7), got shape {poses.shape}")
        q = np.empty((poses.shape[0], 7))
        if q0 is None:
            q0 = HOME_Q.copy()
            q0[0] = np.arctan2(poses[0, 1], poses[0, 0])
        prev = np.asarray(q0, dtype=np.float64)
        ranges = (self.upper - self.lower).tolist()
        for i, pose in enumerate(poses):
            self._set(prev)
            sol = self._p.calculateInverseKinematics(
                self.robot, EE_LINK, pose[:3].tolist(), pose[3:].tolist(),
                lowerLimits=self.lower.tolist(), upperLimits=self.upper.tolist(),
                jointRanges=ranges, restPoses=HOME_Q.tolist(), maxNumIterations=200,
                residualThreshold=1e-6, physicsClientId=self._c)
            prev = np.clip(np.asarray(sol[:7]), self.lower, self.upper)
            q[i] = prev
        return q

    # --- execution -------------------------------------------------------------------------------
    def play(self, t: np.ndarray, q_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position-controlled playback of a joint trajectory, recorded at ``RECORD_RATE_HZ``.

        Args:
            t: command times in seconds, shape ``(T,)``, increasing (any origin).
            q_cmd: commanded joint positions, shape ``(T, 7)``; clipped to the joint limits.

        Returns:
            ``(t_rec (M,), q_rec (M, 7), poses (M, 7))``: record times from 0 s, the measured
            joint positions and the end-effector poses.
        """
        t = np.asarray(t, dtype=np.float64)
        q_cmd = _check_q(q_cmd)
        if t.ndim != 1 or t.shape[0] != q_cmd.shape[0] or t.shape[0] < 2:
            raise InputDataError(f"t must be (T,) with T = {q_cmd.shape[0]} >= 2, got {t.shape}")
        if not np.all(np.diff(t) > 0):
            raise InputDataError("command times must be strictly increasing")
        q_cmd = np.clip(q_cmd, self.lower, self.upper)
        duration = t[-1] - t[0]
        n_sim = int(np.floor(duration * SIM_RATE_HZ + 1e-9)) + 1
        t_sim = np.arange(n_sim) / SIM_RATE_HZ
        target = np.stack([np.interp(t_sim, t - t[0], q_cmd[:, j]) for j in range(7)], axis=1)
        self._set(target[0])
        stride = SIM_RATE_HZ // RECORD_RATE_HZ
        joints = list(range(7))
        rec_t, rec_q, rec_pose = [], [], []
        for k in range(n_sim):
            self._p.setJointMotorControlArray(
                self.robot, joints, self._p.POSITION_CONTROL, targetPositions=target[k].tolist(),
                forces=[MOTOR_FORCE] * 7, positionGains=[POSITION_GAIN] * 7,
                velocityGains=[VELOCITY_GAIN] * 7, physicsClientId=self._c)
            if k % stride == 0:
                states = self._p.getJointStates(self.robot, joints, physicsClientId=self._c)
                rec_t.append(t_sim[k])
                rec_q.append([s[0] for s in states])
                rec_pose.append(self._ee())
            self._p.stepSimulation(physicsClientId=self._c)
        return np.array(rec_t), np.array(rec_q), np.array(rec_pose)


def down_quaternion(yaw: float = 0.0) -> np.ndarray:
    """The gripper pointing down, turned by ``yaw`` about the vertical: shape (4,), x,y,z,w.

    ``yaw = 0`` is the flange orientation of ``HOME_Q`` (a half turn about y), so that joint 7
    stays near the middle of its range.
    """
    return np.array(_pybullet().getQuaternionFromEuler([np.pi, 0.0, np.pi + float(yaw)]))


def _check_q(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 7:
        raise InputDataError(f"joint positions must be (T, 7), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputDataError("joint positions hold NaN or inf")
    return q


@functools.lru_cache(maxsize=1)
def _shared_arm() -> Arm:
    return Arm()


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """End-effector poses of the iiwa: joint positions ``(T, 7)`` -> ``(T, 7)`` x,y,z,qx,qy,qz,qw.

    Joint columns in ``JOINT_NAMES`` order; positions in metres in the world frame (arm base at
    the origin), quaternions as pybullet returns them (x, y, z, w).
    """
    return _shared_arm().fk(q)
