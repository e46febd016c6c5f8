"""Task families of the reward-model suite (``benchmarks/fit.py``): each seed draws one instance.

An instance holds training inputs, tiers and rater names, a test grid with the true reward on the
tier scale, and held-out tiers (the same labelling process, fresh noise) at the test points.

Labelling: the true reward is mapped to the tier scale (tier ``k`` spans ``(k - 0.5, k + 0.5]``,
the scale of the ordinal GP's pinned outer edges); rater ``r`` adds Gaussian noise of standard
deviation ``sigma_r`` (tier units, Sec. IV-D) and shifts the edges by ``offset_r`` (a strict rater:
``offset > 0``) before the tier is read off. Unequal tiers move the inner edges.

Families (the axes of issue #11):
  projectile  1-D Sec. IV-A task, C = 3, top tier 15-65% of the domain, noise var 0-0.5, n = 20
  synthetic   2-D to 5-D random smooth reward, C = 3, noise var 0-0.5, n = 25 + 15 d
  binary      2-D/3-D, C = 2, noise var 0-0.5, n = 40
  five        2-D/3-D, C = 5, equal tiers, noise var 0-0.5, n = 60
  unequal     2-D/3-D, C = 5, unequal inner tiers, noise var 0-0.25, n = 80
  noisy       1-D projectile or 2-D synthetic, C = 3, noise var 0.5, n = 30
  raters      2-D, C = 3, three raters (offsets and noises of their own), 60 labels
  large       2-D/3-D, C = 3, noise var 0-0.5, n = 150
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_TEST = 400


@dataclass
class Instance:
    family: str
    seed: int
    n_classes: int
    X: np.ndarray  # (n, d)
    y: np.ndarray  # (n,)
    raters: list[str] | None  # (n,) names, None: one anonymous rater
    Xt: np.ndarray  # (N_TEST, d)
    truth: np.ndarray  # (N_TEST,) true reward on the tier scale
    yt: np.ndarray  # (N_TEST,) held-out tiers
    rt: list[str] | None  # (N_TEST,) rater of each held-out tier
    noise_var: float
    true_raters: dict[str, dict[str, float]] = field(default_factory=dict)
    info: dict[str, float] = field(default_factory=dict)
    truth_train: np.ndarray | None = None  # (n,) true reward on the tier scale at X


def label(t: np.ndarray, edges: np.ndarray, sigma: float, offset: float,
          rng: np.random.Generator) -> np.ndarray:
    """Tiers of the tier-scale reward ``t`` (n,) read by a rater of noise ``sigma`` and edge
    offset ``offset``: ``#{k: t + eps > a_k + offset}``."""
    noisy = t + (rng.normal(0.0, sigma, size=t.shape) if sigma > 0 else 0.0)
    return np.searchsorted(edges + offset, noisy, side="left").astype(np.int64)


def smooth_reward(d: int, rng: np.random.Generator):
    """A random smooth function on ``[0, 1]^d``: a sum of 4 Gaussian bumps of random sign and
    width, plus a random linear trend."""
    centres = rng.uniform(size=(4, d))
    widths = rng.uniform(0.15, 0.4, size=4) * np.sqrt(d)
    weights = rng.uniform(0.5, 1.0, size=4) * rng.choice([-1.0, 1.0], size=4)
    weights[0] = abs(weights[0]) + 0.5  # one clear optimum
    trend = rng.normal(0.0, 0.5, size=d)

    def f(X: np.ndarray) -> np.ndarray:
        d2 = ((X[:, None, :] - centres[None]) ** 2).sum(-1)
        return (np.exp(-0.5 * d2 / widths**2) * weights).sum(1) + X @ trend

    return f


def _tier_scale(r: np.ndarray, lo: float, hi: float, C: int) -> np.ndarray:
    """Eq. (10)'s scale shifted to the GP's: ``(r - lo) / (hi - lo) C - 0.5``."""
    return (r - lo) / (hi - lo) * C - 0.5


def _instance(family: str, seed: int, rng: np.random.Generator, C: int, d: int, n: int,
              noise_var: float, unequal: bool = False, n_raters: int = 1) -> Instance:
    if d == 1 and family in ("projectile", "noisy"):
        from ordirl_batch.tasks.projectile import ProjectileTask

        task = ProjectileTask(alpha=float(rng.uniform(0.16, 0.45)), n_tiers=C)
        X = task.sample(n, rng)
        Xt = np.linspace(task.lower, task.upper, N_TEST)[:, None]
        t_train, truth = task.reward_tier_scale(X), task.reward_tier_scale(Xt)
        info = {"alpha": task.alpha, "top_width": float(np.mean(truth > C - 1.5))}
    else:
        f = smooth_reward(d, rng)
        ref = f(rng.uniform(size=(20_000, d)))
        lo, hi = float(ref.min()), float(ref.max())
        X = rng.uniform(size=(n, d))
        Xt = rng.uniform(size=(N_TEST, d))
        t_train, truth = _tier_scale(f(X), lo, hi, C), _tier_scale(f(Xt), lo, hi, C)
        info = {}
    edges = np.arange(C - 1, dtype=np.float64) + 0.5
    if unequal and C >= 4:
        gaps = (C - 2) * rng.dirichlet(np.full(C - 2, 2.0))
        edges = np.concatenate([[0.5], 0.5 + np.cumsum(gaps)])
        info["edges"] = edges.tolist()
    if n_raters > 1:
        offsets = rng.uniform(-0.4, 0.4, size=n_raters)
        offsets -= offsets.mean()  # the population is the average rater
        sigmas = rng.uniform(0.2, 0.7, size=n_raters)
        names = [f"rater{i}" for i in range(n_raters)]
        who = np.arange(n) % n_raters
        who_t = rng.integers(n_raters, size=N_TEST)
        y = np.array([label(t_train[i:i + 1], edges, sigmas[who[i]], offsets[who[i]], rng)[0]
                      for i in range(n)])
        yt = np.array([label(truth[i:i + 1], edges, sigmas[who_t[i]], offsets[who_t[i]], rng)[0]
                       for i in range(N_TEST)])
        true_raters = {nm: {"offset": float(offsets[i]), "sigma": float(sigmas[i])}
                       for i, nm in enumerate(names)}
        return Instance(family, seed, C, X, y, [names[i] for i in who], Xt, truth, yt,
                        [names[i] for i in who_t], float(np.mean(sigmas**2)), true_raters, info,
                        t_train)
    s = float(np.sqrt(noise_var))
    y = label(t_train, edges, s, 0.0, rng)
    yt = label(truth, edges, s, 0.0, rng)
    return Instance(family, seed, C, X, y, None, Xt, truth, yt, None, noise_var, {}, info,
                    t_train)


def oracle_proba(inst: Instance) -> np.ndarray:
    """The labelling process's own tier probabilities at the test points, ``(N_TEST, C)``: the
    true reward, each test label's rater noise and edge offset (a point mass without noise).
    Its ECE on the held-out tiers is the floor of the ECE estimate from ``N_TEST`` labels."""
    from scipy.special import ndtr

    C = inst.n_classes
    edges = np.asarray(inst.info.get("edges", np.arange(C - 1) + 0.5), dtype=np.float64)
    if inst.rt is None:
        sig = np.full(len(inst.truth), np.sqrt(inst.noise_var))
        off = np.zeros(len(inst.truth))
    else:
        sig = np.array([inst.true_raters[r]["sigma"] for r in inst.rt])
        off = np.array([inst.true_raters[r]["offset"] for r in inst.rt])
    z = edges[None, :] + off[:, None] - inst.truth[:, None]  # (N, C - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cdf = np.where(sig[:, None] > 0, ndtr(z / sig[:, None]), (z >= 0).astype(float))
    cdf = np.concatenate([np.zeros((len(z), 1)), cdf, np.ones((len(z), 1))], 1)
    return np.diff(cdf, axis=1)


def rater_bounds(inst: Instance) -> dict[str, dict[str, float]]:
    """Per rater, the Cramer-Rao bound of its noise and edge offset from its own training
    labels *with the true reward known*: ``{name: {"sigma_rel_sd", "offset_sd"}}`` (the sd of an
    unbiased estimate of sigma_r relative to sigma_r, and of offset_r, both unknown). No model
    that also has to learn the reward can do better without prior information."""
    from scipy.stats import norm

    if inst.raters is None or inst.truth_train is None:
        return {}
    C = inst.n_classes
    edges = np.asarray(inst.info.get("edges", np.arange(C - 1) + 0.5), dtype=np.float64)
    names = np.asarray(inst.raters)
    out = {}
    for r, tr in inst.true_raters.items():
        t = inst.truth_train[names == r]
        s, a = tr["sigma"], edges + tr["offset"]
        z = (a[None, :] - t[:, None]) / s  # (n_r, C - 1)
        pad = lambda v: np.pad(v, ((0, 0), (1, 1)))  # noqa: E731  the end edges contribute 0
        cdf = np.pad(norm.cdf(z), ((0, 0), (1, 0)))
        cdf = np.concatenate([cdf, np.ones((len(t), 1))], 1)
        p = np.clip(np.diff(cdf, axis=1), 1e-300, None)  # (n_r, C)
        d_sigma = np.diff(pad(-norm.pdf(z) * z / s), axis=1)
        d_off = np.diff(pad(norm.pdf(z) / s), axis=1)
        g = np.stack([d_sigma, d_off])  # (2, n_r, C)
        info = np.einsum("aik,bik->ab", g / p, g)
        cov = np.linalg.inv(info)
        out[r] = {"sigma_rel_sd": float(np.sqrt(cov[0, 0]) / s),
                  "offset_sd": float(np.sqrt(cov[1, 1]))}
    return out


def make_instance(family: str, seed: int) -> Instance:
    """The instance of ``family`` drawn from ``seed`` (redrawn until the training tiers hold at
    least two tiers)."""
    for attempt in range(50):
        rng = np.random.default_rng([seed, attempt, sum(map(ord, family))])
        v = float(rng.uniform(0.0, 0.5))
        if family == "projectile":
            inst = _instance(family, seed, rng, 3, 1, 20, v)
        elif family == "synthetic":
            d = int(rng.integers(2, 6))
            inst = _instance(family, seed, rng, 3, d, 25 + 15 * d, v)
        elif family == "binary":
            inst = _instance(family, seed, rng, 2, int(rng.integers(2, 4)), 40, v)
        elif family == "five":
            inst = _instance(family, seed, rng, 5, int(rng.integers(2, 4)), 60, v)
        elif family == "unequal":
            inst = _instance(family, seed, rng, 5, int(rng.integers(2, 4)), 80, v / 2,
                             unequal=True)
        elif family == "noisy":
            d = 1 if seed % 2 == 0 else 2
            inst = _instance(family, seed, rng, 3, d, 30, 0.5)
        elif family == "raters":
            inst = _instance(family, seed, rng, 3, 2, 60, 0.0, n_raters=3)
        elif family == "large":
            inst = _instance(family, seed, rng, 3, int(rng.integers(2, 4)), 150, v)
        else:
            raise ValueError(f"unknown family {family!r}")
        if np.unique(inst.y).size >= 2:
            return inst
    raise RuntimeError(f"{family} seed {seed}: no instance with two tiers in 50 draws")


FAMILIES = ("projectile", "synthetic", "binary", "five", "unequal", "noisy", "raters", "large")
