"""Sec. IV-C and Table II: the robot experiment, on the simulated arm.

A thin front to ``benchmarks/robot_campaign.py`` (the simulator's closed-loop exploit campaigns
over seeds): it runs that benchmark with the same arguments and writes the Table II analogue
beside the paper's figures as ``paper_iv_c.json``.

    .venv/bin/python benchmarks/paper_iv_c.py --seeds 10
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import robot_campaign
from benchmarks.common import parse_args, write_results

# Table II of the paper (one real run): mean tier +- std of the 20 demos, then of each batch of 5.
PAPER_TABLE_II = [(0.85, 0.73), (1.20, 0.40), (1.40, 0.80), (1.60, 0.49), (2.00, 0.0)]


def main(argv: Sequence[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(__doc__.splitlines()[0], default_seeds=10, argv=argv,
                      extra={"--iterations": {"type": int, "default": 4}})
    res = robot_campaign.main(argv)
    rows = [{"iteration": r["iteration"], "mean_tier": r["mean_tier"],
             "ci95_tier": r["ci95_tier"], "share_full_batch": r["share_full_batch"],
             "paper_mean_tier": PAPER_TABLE_II[r["iteration"]][0] if r["iteration"] < 5 else None,
             "paper_std_tier": PAPER_TABLE_II[r["iteration"]][1] if r["iteration"] < 5 else None}
            for r in res["per_iteration"]]
    payload = {"source": "benchmarks/robot_campaign.py", "table_ii": rows,
               "median_first_full": res["median_first_full"], "aim_met": res["aim_met"],
               "seeds": args.seeds, "quick": args.quick}
    name = "paper_iv_c" + ("_quick" if args.quick else "")
    print(f"wrote {write_results(args.out, name, payload)}")
    return payload


if __name__ == "__main__":
    main()
