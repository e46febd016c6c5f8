"""A small generator of sample demonstrations (temporary: the pybullet simulator replaces it).

KUKA iiwa joint names (``lbr_iiwa_joint_1..7``, as pybullet_data ``kuka_iiwa/model.urdf``),
a reach from a home posture to a goal posture with a minimum-jerk profile, a via-point bump,
a speed that varies within the motion, and still segments at both ends. A hidden reward (closeness
of the reached posture to a target, minus the size of the bump) gives the tiers ``0 < 1 < 2``.
Files are written only through :func:`ordirl_batch.io.mcap_writer.write_episode`.

    python -m ordirl_batch.samples OUT_DIR [N] [SEED]
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

import numpy as np

from ordirl_batch import atomic
from ordirl_batch.io.mcap_writer import write_episode

JOINT_NAMES = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
HOME = np.array([0.0, 0.3, 0.0, -1.2, 0.0, 1.0, 0.0])
TARGET = np.array([0.6, 0.7, -0.2, -0.9, 0.3, 1.2, 0.4])  # the hidden goal posture


def demo_trajectory(rng: np.random.Generator, rate: float = 100.0,
                    duration: tuple[float, float] = (4.0, 6.0)) -> tuple[np.ndarray, np.ndarray,
                                                                           float]:
    """One demonstration: times ``(T,)`` in ns, positions ``(T, 7)``, hidden reward."""
    total = rng.uniform(*duration)
    still0, still1 = rng.uniform(0.2, 0.5, size=2)
    n = int(round(total * rate)) + 1
    t = np.arange(n) / rate
    u = np.clip((t - still0) / (total - still0 - still1), 0.0, 1.0)
    c = rng.uniform(-0.6, 0.6)
    s = u + c * np.sin(2 * np.pi * u) / (2 * np.pi)  # monotone speed change within the motion
    goal = TARGET + rng.normal(0.0, 0.25, size=7)
    bump = rng.normal(0.0, 0.15, size=7)
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    q = HOME + np.outer(profile, goal - HOME) + np.outer(np.sin(np.pi * s) ** 2, bump)
    q += rng.normal(0.0, 2e-4, size=q.shape)  # sensor noise
    reward = -float(np.linalg.norm(goal - TARGET)) - 0.5 * float(np.linalg.norm(bump))
    return (t * 1e9).astype(np.int64), q, reward


def generate(out_dir: str | Path, n: int = 20, seed: int = 0, rate: float = 100.0) -> Path:
    """Write ``n`` demos ``demo_XX.mcap`` and ``labels.csv`` into ``out_dir``; returns the labels.

    Tiers: the worst 30 % of hidden rewards are 0, the next 35 % are 1, the rest 2.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    rewards = []
    for i in range(n):
        t_ns, q, r = demo_trajectory(rng, rate)
        write_episode(out / f"demo_{i:02d}.mcap", t_ns, q, JOINT_NAMES)
        rewards.append(r)
    rank = np.argsort(np.argsort(rewards)) / max(1, n - 1)
    tiers = np.where(rank < 0.3, 0, np.where(rank < 0.65, 1, 2))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["episode_id", "tier", "rater", "note"])
    for i, tier in enumerate(tiers):
        w.writerow([f"demo_{i:02d}", int(tier), "sample-generator", ""])
    labels = out / "labels.csv"
    atomic.write_text(labels, buf.getvalue())
    return labels


if __name__ == "__main__":  # pragma: no cover
    args = sys.argv[1:]
    generate(args[0], *(int(a) for a in args[1:3]))
