"""``cosim bench``: run the benchmarks and print medians, p99 and ratios against side-by-side baselines."""
from __future__ import annotations

import json
import os

from cosim.commands import add_json_and_filter, table_lines


def register(sub) -> None:
    p = sub.add_parser("bench", help="run the project's benchmarks",
                       description="Run the benchmarks (OMP_NUM_THREADS=1) and print a table; each baseline is "
                                   "measured side by side in the same run.")
    add_json_and_filter(p, "benchmarks", "name, unit, median, p99, repeats, baseline, baseline_median, "
                                         "baseline_p99, ratio")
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
    print("\n".join(table_lines(rows)))
    for r in results:
        if r.error:
            print(f"[{r.name}] failed: {r.error}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.as_json() for r in results], fh, indent=2)
    return 1 if any(r.error for r in results) else 0
