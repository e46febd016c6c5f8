"""Prior choices of the reward model, compared on the TUNING seeds of the suite only.

Each configuration overrides constants of ``ordirl_batch/model/params.py`` and fits ``OrdinalGP``
(defaults otherwise) on the tuning instances of the chosen families; the printed table gives
the mean raw RMSE, held-out log-likelihood and ECE per configuration. The reporting seeds
(1000 and up) are never touched here.

    nice .venv/bin/python benchmarks/fit_tune.py [--seeds 6] [--families a,b]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.fit import REPORTING_BASE, run_ours  # noqa: E402
from benchmarks.fit_families import make_instance  # noqa: E402

FIRST = {"SIGMA_PRIOR": (0.25, 1.0), "LS_PRIOR": (0.25, 1.5), "OS_PRIOR_SD": 1.0}
CONFIGS = {
    # first round: sigma median 0.25 log-sd 1; lengthscale median span/4 log-sd 1.5
    "first": FIRST,
    "sigma0.5": {**FIRST, "SIGMA_PRIOR": (0.5, 1.0)},
    "ls_sd0.75": {**FIRST, "LS_PRIOR": (0.25, 0.75)},
    "no_ls_prior": {**FIRST, "LS_PRIOR": None},
    "sigma0.5+ls_sd0.75": {**FIRST, "SIGMA_PRIOR": (0.5, 1.0), "LS_PRIOR": (0.25, 0.75)},
    # second round; "sigma0.5+no_ls" became the default
    "sigma0.5+no_ls": {**FIRST, "SIGMA_PRIOR": (0.5, 1.0), "LS_PRIOR": None},
    "sigma0.5+no_ls+os_sd2": {**FIRST, "SIGMA_PRIOR": (0.5, 1.0), "LS_PRIOR": None,
                              "OS_PRIOR_SD": 2.0},
}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6)
    p.add_argument("--families", default="projectile,noisy,synthetic,raters,five")
    p.add_argument("--configs", default=",".join(CONFIGS))
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results"
                   / "fit_tune.json")
    a = p.parse_args(argv)
    import torch

    from ordirl_batch.model import params

    torch.set_num_threads(1)
    seeds = list(range(a.seeds))
    assert max(seeds) < REPORTING_BASE  # tuning seeds only
    insts = [make_instance(f, s) for f in a.families.split(",") for s in seeds]
    defaults = {k: getattr(params, k) for c in CONFIGS.values() for k in c}
    out = {"seeds": seeds, "families": a.families.split(","), "configs": {}}
    for name in a.configs.split(","):
        for k, v in {**defaults, **CONFIGS[name]}.items():
            setattr(params, k, v)
        t0 = time.perf_counter()
        rows = [run_ours(i, ["ordirl"], None)["ordirl"] | {"family": i.family} for i in insts]
        res = {}
        for fam in out["families"] + ["all"]:
            sel = [r for r in rows if fam in ("all", r["family"])]
            res[fam] = {k: float(np.mean([r[k] for r in sel]))
                        for k in ("rmse", "heldout_loglik", "ece")}
        out["configs"][name] = res
        print(f"{name:20s} ({time.perf_counter() - t0:.0f} s) " + "  ".join(
            f"{fam}: {v['rmse']:.3f}/{v['heldout_loglik']:.3f}/{v['ece']:.3f}"
            for fam, v in res.items()), flush=True)
    for k, v in defaults.items():
        setattr(params, k, v)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
