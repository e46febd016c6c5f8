"""Benchmark of the reward model: fit time and accuracy by data size, and the Sec. IV-A reward RMSE.

Part 1: ``OrdinalGP`` on n = 20, 100, 500, 2000 labels of a smooth 3-tier function on 2-D and
3-D inputs (uniform in the unit cube, tiers at the function's tertiles): wall and CPU time of
``fit``, training and held-out accuracy (1000 fresh points), mean held-out log p(tier), the time
of one ``condition_on`` (5 points) and whether the sparse model was used. Ratios are against the
n = 20 fit of the same dimension, in the same process.

Part 2: the one-dimensional projectile task of Sec. IV-A (``ProjectileTask``, 3 tiers, no label
noise): 20 uniform samples per seed, RMSE of the posterior mean against the true reward on the
tier scale (``reward_tier_scale``) over 200 uniform pitches; mean, std and 95% t-interval over the
seeds, beside the paper's Table III figure for OrdIRL at noise 0 (0.226 +- 0.091).

    .venv/bin/python benchmarks/fit.py [--seeds 10] [--sizes 20,100,500,2000] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

PAPER_RMSE = (0.226, 0.091)  # Table III, OrdIRL, noise variance 0 (mean, 95% interval)


def smooth_tiers(X: np.ndarray, edges: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A smooth function of the first two coordinates, cut into 3 tiers at ``edges``."""
    f = np.sin(3.0 * X[:, 0]) + 2.0 * X[:, 1] ** 2 + (0.5 * X[:, 2] if X.shape[1] > 2 else 0.0)
    if edges is None:
        edges = np.quantile(f, [1 / 3, 2 / 3])
    return np.digitize(f, edges).astype(np.int64), edges


def part_sizes(sizes: list[int], dims: list[int], seed: int, max_iter: int | None) -> list[dict]:
    from ordirl_batch import OrdinalGP

    rows = []
    for d in dims:
        base = None
        for n in sizes:
            rng = np.random.default_rng(seed + 17 * n + d)
            X = rng.uniform(size=(n, d))
            y, edges = smooth_tiers(X)
            Xt = rng.uniform(size=(1000, d))
            yt, _ = smooth_tiers(Xt, edges)
            kw = {} if max_iter is None else {"max_iter": max_iter}
            gp = OrdinalGP(3, seed=seed, **kw)
            w0, c0 = time.perf_counter(), time.process_time()
            gp.fit(X, y)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            w0 = time.perf_counter()
            gp.condition_on(rng.uniform(size=(5, d)), np.array([0, 1, 2, 1, 0]))
            cond = time.perf_counter() - w0
            base = cpu if base is None else base
            rows.append({"d": d, "n": n, "sparse": gp.sparse, "wall_s": wall, "cpu_s": cpu,
                         "cpu_ratio": cpu / base, "condition_s": cond,
                         "train_acc": float(np.mean(gp.predict_proba(X).argmax(1) == y)),
                         "test_acc": float(np.mean(gp.predict_proba(Xt).argmax(1) == yt)),
                         "test_loglik": float(np.mean(gp.log_predictive(Xt, yt)))})
            r = rows[-1]
            kind = "sparse" if r["sparse"] else "full  "
            print(f"d={d} n={n:5d} {kind} fit {r['wall_s']:7.2f} s "
                  f"wall, {r['cpu_s']:7.2f} s cpu (x{r['cpu_ratio']:.1f} of n={sizes[0]}), "
                  f"condition_on(5) {r['condition_s']:.3f} s, train acc {r['train_acc']:.3f}, "
                  f"test acc {r['test_acc']:.3f}, test log p {r['test_loglik']:.3f}", flush=True)
    return rows


def part_projectile(n_seeds: int, max_iter: int | None) -> dict:
    from scipy.stats import t as student_t

    from ordirl_batch import OrdinalGP
    from ordirl_batch.tasks.projectile import ProjectileTask

    task = ProjectileTask(n_tiers=3)
    grid = np.linspace(task.lower, task.upper, 200)[:, None]
    truth = task.reward_tier_scale(grid)
    rmses, skipped, times = [], 0, []
    for s in range(n_seeds):
        X = task.sample(20, np.random.default_rng(10_000 + s))
        y = task.tiers(X)
        if np.unique(y).size < 2:
            skipped += 1
            continue
        kw = {} if max_iter is None else {"max_iter": max_iter}
        c0 = time.process_time()
        gp = OrdinalGP(3, sigma=0.25, seed=s, **kw).fit(X, y)
        times.append(time.process_time() - c0)
        mean, _ = gp.predict(grid)
        rmses.append(float(np.sqrt(np.mean((mean - truth) ** 2))))
    r = np.asarray(rmses)
    half = float(student_t.ppf(0.975, len(r) - 1) * r.std(ddof=1) / np.sqrt(len(r))) \
        if len(r) > 1 else 0.0
    out = {"n_seeds": len(r), "skipped_single_tier": skipped, "rmse_mean": float(r.mean()),
           "rmse_std": float(r.std(ddof=1)) if len(r) > 1 else 0.0, "rmse_ci95": half,
           "rmse_per_seed": rmses, "fit_cpu_s_mean": float(np.mean(times))}
    print(f"Sec. IV-A projectile (alpha {task.alpha}, 3 tiers, n = 20, noise 0), {len(r)} seeds "
          f"({skipped} skipped: one tier): reward RMSE on the tier scale "
          f"{out['rmse_mean']:.3f} +- {half:.3f} (95% CI; std {out['rmse_std']:.3f}); "
          f"paper Table III OrdIRL {PAPER_RMSE[0]:.3f} +- {PAPER_RMSE[1]:.3f}; "
          f"mean fit {out['fit_cpu_s_mean']:.2f} s cpu", flush=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10, help="projectile seeds (>= 10 for the figure)")
    p.add_argument("--sizes", default="20,100,500,2000", help="label counts, comma-separated")
    p.add_argument("--dims", default="2,3", help="input dimensions, comma-separated")
    p.add_argument("--quick", action="store_true", help="smoke run: tiny sizes and budgets")
    p.add_argument("--skip-sizes", action="store_true", help="only the projectile part")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    max_iter = 20 if args.quick else None
    sizes = [20, 40] if args.quick else [int(v) for v in args.sizes.split(",")]
    dims = [int(v) for v in args.dims.split(",")]
    result = {}
    if not args.skip_sizes:
        result["sizes"] = part_sizes(sizes, dims, 0, max_iter)
    result["projectile"] = part_projectile(2 if args.quick else args.seeds, max_iter)
    return result


if __name__ == "__main__":
    main()
