"""Kinesthetic-like demonstrations of the fold, with human variability (``ordirl sim demos``).

Each demonstration is a Cartesian path of the grasped edge: from the towel's far edge, lifted
along an arch, to a laid-down point. A person varies it: the duration and the timing within it
(a monotone time warp), the height of the arch and where its peak is, where the edge is laid
(an offset about the right spot), a slow tremor, the gripper's yaw, short pauses at both ends.
A few demonstrations are clearly bad (dragging the edge, barely folding, folding too far).
The path goes through inverse kinematics on keyframes, then through the same position-controlled
playback and grading as every execution (:mod:`ordirl_batch.sim.rollout`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ordirl_batch.errors import CampaignError, InputDataError
from ordirl_batch.sim.arm import TABLE_TOP_Z, Arm, down_quaternion
from ordirl_batch.sim.fold_task import FoldTask
from ordirl_batch.sim.rollout import LABELS_FILE, Rollout, rollout, write_rollout, write_tables
from ordirl_batch.sim.teacher import Teacher

BAD_KINDS = ("drag", "short", "over")
KEYFRAME_HZ = 25  # IK keyframes; the playback interpolates them to the physics rate


@dataclass(frozen=True)
class DemoConfig:
    """How many demonstrations, how varied, how many clearly bad."""

    n: int = 20
    seed: int = 0
    n_bad: int | None = None  # None: min(3, n // 5)
    duration_s: tuple[float, float] = (4.5, 5.5)
    laid_offset_sd: float = 0.11  # m, about the laid point that centres the fold in the band
    lateral_sd: float = 0.02  # m
    lift: tuple[float, float] = (0.05, 0.28)  # m, height of the arch above the table
    task: FoldTask = field(default_factory=FoldTask)
    teacher: Teacher = field(default_factory=Teacher)

    def __post_init__(self) -> None:
        if self.n < 1:
            raise InputDataError(f"--n must be at least 1, got {self.n}")
        if self.seed < 0:
            raise InputDataError(f"--seed must be >= 0, got {self.seed}")
        if self.n_bad is None:
            object.__setattr__(self, "n_bad", min(3, self.n // 5))
        if not 0 <= self.n_bad <= self.n:
            raise InputDataError(f"--n-bad must be in 0..{self.n}, got {self.n_bad}")
        if self.teacher.n_tiers != self.task.n_tiers:
            raise InputDataError(f"teacher has {self.teacher.n_tiers} tiers, task "
                                 f"{self.task.n_tiers}")

    @property
    def ideal_laid_at(self) -> float:
        """Where a lifted edge must be laid for the fold to land on the band's centre line."""
        return 2 * self.task.band_centre - self.task.length - self.task.towel_near


def demo_path(rng: np.random.Generator, cfg: DemoConfig, kind: str | None) -> tuple[np.ndarray,
                                                                                       np.ndarray]:
    """One demonstrated edge path: keyframe times ``(K,)`` s and poses ``(K, 7)``."""
    task = cfg.task
    duration = rng.uniform(*cfg.duration_s)
    hold0, hold1 = rng.uniform(0.15, 0.4, size=2)
    lift = rng.uniform(*cfg.lift)
    laid_at = cfg.ideal_laid_at + cfg.laid_offset_sd * rng.standard_normal()
    if kind == "drag":
        lift = rng.uniform(0.005, 0.025)
    elif kind == "short":
        laid_at = cfg.ideal_laid_at + rng.uniform(0.2, 0.26)
    elif kind == "over":
        laid_at = task.towel_near - rng.uniform(0.08, 0.12)
    # World x is across the towel, world y along it (see fold_task).
    start = np.array([task.towel_x, task.towel_far, TABLE_TOP_Z + 0.005]) + rng.normal(0, 0.004, 3)
    start[2] = max(start[2], TABLE_TOP_Z + 0.002)
    end = np.array([task.towel_x + cfg.lateral_sd * rng.standard_normal(), laid_at,
                    TABLE_TOP_Z + rng.uniform(0.002, 0.02)])
    warp = rng.uniform(-0.35, 0.35)  # monotone time warp of the phase (|warp| < 1)
    peak = rng.uniform(0.35, 0.65)  # phase of the arch's peak
    tremor = rng.normal(0, 0.003, size=(3, 3))  # three slow modes per axis
    yaw = rng.normal(0, 0.08)

    n_key = int(np.ceil((hold0 + duration + hold1) * KEYFRAME_HZ)) + 1
    t = np.linspace(0, hold0 + duration + hold1, n_key)
    u = np.clip((t - hold0) / duration, 0, 1)
    s = u + warp * np.sin(2 * np.pi * u) / (2 * np.pi)
    ease = s * s * (3 - 2 * s)  # smoothstep
    pos = start + (end - start) * ease[:, None]
    arch = np.sin(np.pi * s ** (np.log(0.5) / np.log(peak)))  # peak of 1 at s = peak
    pos[:, 2] += lift * arch
    modes = np.sin(np.pi * np.outer(s, [1, 2, 3]))  # vanish at both ends
    pos += modes @ tremor
    pos[:, 2] = np.maximum(pos[:, 2], TABLE_TOP_Z + 0.002)
    orn = down_quaternion(yaw)
    return t, np.column_stack([pos, np.tile(orn, (n_key, 1))])


def make_demos(cfg: DemoConfig, out_dir: str | Path,
               on_episode: Callable[[Rollout], None] | None = None) -> list[Rollout]:
    """Record ``cfg.n`` demonstrations ``demo_00.mcap ...`` plus labels.csv and truth.csv."""
    out = Path(out_dir)
    if (out / LABELS_FILE).exists():  # never write over someone's demonstrations
        raise CampaignError(f"{LABELS_FILE} exists already; choose a new --out", out)
    rng = np.random.default_rng(cfg.seed)
    bad = set(rng.choice(cfg.n, size=cfg.n_bad, replace=False).tolist())
    kinds = {i: BAD_KINDS[k % len(BAD_KINDS)] for k, i in enumerate(sorted(bad))}
    width = max(2, len(str(cfg.n - 1)))
    rollouts = []
    with Arm() as arm:
        for i in range(cfg.n):
            ep_rng = np.random.default_rng([cfg.seed, i])
            t, poses = demo_path(ep_rng, cfg, kinds.get(i))
            q = arm.ik(poses)
            ro = rollout(arm, f"demo_{i:0{width}d}", t, q, cfg.task, cfg.teacher)
            write_rollout(out / f"{ro.episode_id}.mcap", ro, cfg.task, cfg.teacher, i)
            rollouts.append(ro)
            if on_episode is not None:
                on_episode(ro)
    write_tables(out, rollouts, note="simulated demonstration")
    return rollouts
