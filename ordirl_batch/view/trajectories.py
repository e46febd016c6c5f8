"""``/trajectories``: joint trajectories as time series, end-effector paths in 3D, the robot model.

Every episode's trajectory is rebuilt from its ProMP weights (Eq. 9, ``promp.trajectory``) on the
``phase`` timeline (a sequence, step ``k`` of ``n_steps``; with the default 101 steps it reads as
percent of the movement). Proposals not yet executed come from their own MCAP files. Colour is the
tier (grey for unlabelled); proposals are drawn wider than demonstrations.

Entities:
    ``/trajectories/joints/<channel>/<episode>``: ``Scalars`` on ``phase``, ``SeriesLines`` static.
    ``/trajectories/ee/<episode>``: ``LineStrips3D`` static, one strip of the end-effector path.
    ``/trajectories/robot/...``: the URDF (``rr.log_file_from_path``), its root frame attached to
    ``/trajectories``, and joint transforms on ``phase`` that play the best episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from ordirl_batch.constants import POSE_CHANNELS
from ordirl_batch.view import style
from ordirl_batch.view.kinematics import UrdfChain

DEFAULT_N_STEPS = 101
ROOT = "trajectories"


@dataclass(frozen=True)
class Trajectory:
    """One episode on the phase grid.

    Attributes:
        episode_id: the id; tier: tier index (-1 unlabelled); iteration: 0 for demonstrations;
        pending: a proposal not executed yet (read from its MCAP, not in the dataset);
        Y: positions ``(n_steps, d)`` on the phase grid, channels in manifest order.
    """

    episode_id: str
    tier: int
    iteration: int
    pending: bool
    Y: np.ndarray

    @property
    def is_proposal(self) -> bool:
        return self.iteration > 0


def resample(Y: np.ndarray, n_steps: int) -> np.ndarray:
    """A recording ``(T, d)``, taken as equally spaced in phase, resampled to ``n_steps``."""
    Y = np.asarray(Y, dtype=np.float64)
    s_in, s_out = np.linspace(0.0, 1.0, Y.shape[0]), np.linspace(0.0, 1.0, n_steps)
    return np.column_stack([np.interp(s_out, s_in, Y[:, j]) for j in range(Y.shape[1])])


def ee_positions(Y: np.ndarray, channels: Sequence[str],
                 chain: UrdfChain | None) -> np.ndarray | None:
    """End-effector positions ``(T, 3)``: the x, y, z channels of a pose campaign, else the forward
    kinematics of ``chain``, else ``None``."""
    if tuple(channels[:3]) == POSE_CHANNELS[:3]:
        return np.asarray(Y[:, :3], dtype=np.float64)
    if chain is not None:
        return chain.poses(Y)[:, :3]
    return None


def _series_style(t: Trajectory, n_tiers: int) -> rr.SeriesLines:
    color = style.tier_colors([t.tier], n_tiers)[0]
    width = style.PROPOSAL_WIDTH if t.is_proposal else style.DEMO_WIDTH
    return rr.SeriesLines(colors=[color], names=[t.episode_id], widths=[width])


def log_trajectories(rec: rr.RecordingStream, trajectories: Sequence[Trajectory],
                     channels: Sequence[str], tiers: Sequence[str], *,
                     chain: UrdfChain | None = None, animate: Trajectory | None = None,
                     ee_override: dict[str, np.ndarray] | None = None) -> None:
    """Log the ``/trajectories`` subtree.

    Args:
        rec: the recording.
        trajectories: the episodes, each ``Y (n_steps, d)`` on the same phase grid.
        channels: the ``d`` channel names; tiers: tier names, worst to best.
        chain: the URDF chain for forward kinematics and the robot model (``None``: no model).
        animate: the episode the robot model plays on the ``phase`` timeline.
        ee_override: episode id -> end-effector positions ``(T, 3)`` measured elsewhere (the pose
            topic of its MCAP), used when neither pose channels nor ``chain`` give them.
    """
    n_tiers = len(tiers)
    for t in trajectories:
        steps = np.arange(t.Y.shape[0])
        for j, name in enumerate(channels):
            path = rr.new_entity_path([ROOT, "joints", name, t.episode_id])
            rec.log(path, _series_style(t, n_tiers), static=True)
            rec.send_columns(path, indexes=[rr.TimeColumn("phase", sequence=steps)],
                             columns=rr.Scalars.columns(scalars=t.Y[:, j]))
        P = ee_positions(t.Y, channels, chain)
        if P is None and ee_override:
            P = ee_override.get(t.episode_id)
        if P is not None:
            radius = rr.components.Radius.ui_points(
                style.PROPOSAL_WIDTH if t.is_proposal else style.DEMO_WIDTH)
            kind = "proposal" if t.is_proposal else "demo"
            rec.log(rr.new_entity_path([ROOT, "ee", t.episode_id]),
                    rr.LineStrips3D([P], colors=[style.tier_colors([t.tier], n_tiers)[0]],
                                    radii=[radius], labels=[f"{t.episode_id} ({kind})"]),
                    static=True)
    if chain is not None:
        log_robot(rec, chain, animate)


def log_robot(rec: rr.RecordingStream, chain: UrdfChain, animate: Trajectory | None) -> None:
    """The URDF model under ``/trajectories/robot``, posed along ``animate`` on ``phase``."""
    rr.log_file_from_path(chain.urdf, entity_path_prefix=f"{ROOT}/robot", static=True,
                          recording=rec)
    tree = rr.urdf.UrdfTree.from_file_path(chain.urdf)
    # Attach the URDF's root link to the implicit frame of /trajectories, where the paths live.
    rec.log(f"{ROOT}/robot/root_frame",
            rr.Transform3D(translation=[0.0, 0.0, 0.0], parent_frame=f"tf#/{ROOT}",
                           child_frame=tree.root_link().name), static=True)
    if animate is None:
        return
    steps = np.arange(animate.Y.shape[0])
    for j, name in enumerate(chain.joint_names):
        joint = tree.get_joint_by_name(name)
        rec.send_columns(rr.new_entity_path([ROOT, "robot", "joint_transforms", name]),
                         indexes=[rr.TimeColumn("phase", sequence=steps)],
                         columns=joint.compute_transform_columns(animate.Y[:, j].tolist(),
                                                                 clamp=False))
