"""``cosim bench``: run the benchmarks and print medians, p99 and ratios against side-by-side baselines."""
from __future__ import annotations

import json
import os


def register(sub) -> None:
    p = sub.add_parser("bench", help="run the project's benchmarks",
                       description="Run the benchmarks (OMP_NUM_THREADS=1) and print a table; each baseline is "
                                   "measured side by side in the same run.")
    p.add_argument("--json", metavar="FILE", help="write a JSON list of objects with keys name, unit, median, "
                                                  "p99, repeats, baseline, baseline_median, baseline_p99, ratio")
    p.add_argument("-k", "--filter", metavar="TEXT", help="run only benchmarks whose name contains TEXT")
    p.set_defaults(handler=run)


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def run(args) -> int:
    os.environ["OMP_NUM_THREADS"] = "1"
    from cosim.benchmarks import run_benchmarks

    results = run_benchmarks(args.filter)
    rows = [("name", "unit", "median", "p99", "repeats", "baseline", "baseline_median", "baseline_p99", "ratio")]
    for r in results:
        rows.append((r.name, r.unit, _fmt(r.median), _fmt(r.p99), str(r.repeats), r.baseline or "-",
                     _fmt(r.baseline_median), _fmt(r.baseline_p99), _fmt(r.ratio)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for i, row in enumerate(rows):
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)))
        if i == 0:
            print("  ".join("-" * w for w in widths))
    for r in results:
        if r.error:
            print(f"[{r.name}] failed: {r.error}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.as_json() for r in results], fh, indent=2)
    return 1 if any(r.error for r in results) else 0
