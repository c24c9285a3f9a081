"""``cosim verify``: run every verification check and print a table (and optionally JSON)."""
from __future__ import annotations

import json
import sys


def register(sub) -> None:
    p = sub.add_parser("verify", help="run every verification check of the project",
                       description="Run the verification checks (the same ones pytest runs) and print "
                                   "name, measured value, tolerance, unit and pass. Exit status 1 if any fails.")
    p.add_argument("--json", metavar="FILE", help="also write the results as a JSON list of objects with keys "
                                                  "name, value, tolerance, unit, passed")
    p.add_argument("-k", "--filter", metavar="TEXT", help="run only checks whose name contains TEXT")
    p.add_argument("--list", action="store_true", help="list the check names and exit")
    p.set_defaults(handler=run)


def format_table(results) -> str:
    rows = [("name", "value", "tolerance", "unit", "pass")]
    for r in results:
        rows.append((r.name, f"{r.value:.3e}", f"{r.tolerance:.1e}", r.unit, "PASS" if r.passed else "FAIL"))
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run(args) -> int:
    from cosim.verification import all_checks, run_check

    checks = [c for c in all_checks() if not args.filter or args.filter in c.name]
    if args.list:
        for c in checks:
            print(f"{c.name}  (tolerance {c.tolerance:g} {c.unit})")
        return 0
    results = []
    for c in checks:
        r = run_check(c)
        results.append(r)
        if r.error:
            print(f"[{c.name}] raised: {r.error.splitlines()[0]}", file=sys.stderr)
    print(format_table(results))
    n_fail = sum(not r.passed for r in results)
    print(f"\n{len(results) - n_fail} passed, {n_fail} failed")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.as_json() for r in results], fh, indent=2)
    return 1 if n_fail else 0
