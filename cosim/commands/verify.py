"""``cosim verify``: run every verification check and print a table (and optionally JSON)."""
from __future__ import annotations

import json
import sys

from cosim.commands import add_json_and_filter, table_lines


def register(sub) -> None:
    p = sub.add_parser("verify", help="run every verification check of the project",
                       description="Run the verification checks (the same ones pytest runs) and print "
                                   "name, measured value, tolerance, unit and pass. Exit status 1 if any fails.")
    add_json_and_filter(p, "checks", "name, value, tolerance, unit, passed")
    p.add_argument("--list", action="store_true",
                   help="list the checks (name, tolerance, unit, tier, the thesis equations each verifies) and exit")
    p.add_argument("--by-equation", action="store_true",
                   help="list the index from thesis equation (figure, table, section) to the checks verifying it, "
                        "in thesis order, then the software checks, and exit (docs/verification.md is this index "
                        "with the docstrings)")
    p.add_argument("--quick", action="store_true",
                   help="leave out the slow checks (long plant runs, minutes each): the main job's tier")
    p.add_argument("--full", action="store_true",
                   help="run every check at its full length (more random cases, longer runs) instead of the "
                        "short default each check's docstring states")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress line per check, only the table")
    p.set_defaults(handler=run)


def progress_line(i: int, n: int, r) -> str:
    """``[  3/120] PASS  name  value (<= tolerance unit)  1.2 s`` for one finished check."""
    verdict = "ERROR" if r.error else ("PASS" if r.passed else "FAIL")
    width = len(str(n))
    return (f"[{i:>{width}}/{n}] {verdict:<5} {r.name}  {r.value:.3e} ({r.compare} "
            f"{r.tolerance:.1e} {r.unit})  {r.seconds:.1f} s")


def list_lines(checks) -> list[str]:
    """One aligned line per check: name, bar (``<= 1e-12``), unit, tier (quick or slow; ``known-failure`` when
    registered as not meeting its bar yet), thesis references
    (``software`` when it verifies none)."""
    rows = [(c.name, f"{c.compare} {c.tolerance:g}", c.unit,
             ("slow" if c.slow else "quick") + (" known-failure" if c.known_failure else ""),
             ", ".join(c.equations) or "software") for c in checks]
    widths = [max((len(row[i]) for row in rows), default=0) for i in range(4)]
    return ["  ".join([*(cell.ljust(w) for cell, w in zip(row, widths)), row[4]]) for row in rows]


def index_lines(checks) -> list[str]:
    """The index from thesis reference to checks: each reference in thesis order, its checks indented below;
    last ``software``, the checks that verify no thesis reference."""
    from cosim.verification.registry import index_by_reference

    lines = []
    for reference, verifying in index_by_reference(checks):
        lines += [reference, *(f"    {c.name}" for c in verifying)]
    software = [c for c in checks if not c.equations]
    if software:
        lines += ["software", *(f"    {c.name}" for c in software)]
    return lines


def format_table(results) -> str:
    rows = [("name", "value", "tolerance", "unit", "pass")]
    for r in results:
        rows.append((r.name, f"{r.value:.3e}", f"{r.tolerance:.1e}", r.unit, "PASS" if r.passed else "FAIL"))
    return "\n".join(table_lines(rows))


def run(args) -> int:
    import os

    from cosim.verification import all_checks, registry, run_check

    previous = os.environ.get(registry.FULL_ENV)
    if args.full:
        os.environ[registry.FULL_ENV] = "1"
    try:
        return _run(args, all_checks, run_check)
    finally:  # --full applies to this command only (a caller in the same process keeps its own setting)
        if previous is None:
            os.environ.pop(registry.FULL_ENV, None)
        else:
            os.environ[registry.FULL_ENV] = previous


def _run(args, all_checks, run_check) -> int:
    import time

    checks = [c for c in all_checks() if (not args.filter or args.filter in c.name)
              and not (args.quick and c.slow)]
    if args.list or args.by_equation:
        for line in index_lines(checks) if args.by_equation else list_lines(checks):
            print(line)
        return 0
    results = []
    started = time.perf_counter()
    for i, c in enumerate(checks, 1):
        r = run_check(c)
        results.append(r)
        if not args.quiet:
            print(progress_line(i, len(checks), r), flush=True)
        if r.error:
            print(f"[{c.name}] raised: {r.error.splitlines()[0]}", file=sys.stderr, flush=True)
    print()
    print(format_table(results))
    n_fail = sum(not r.passed for r in results)
    print(f"\n{len(results) - n_fail} passed, {n_fail} failed in {time.perf_counter() - started:.0f} s"
          f"{' (full-length runs)' if args.full else ''}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.as_json() for r in results], fh, indent=2)
    return 1 if n_fail else 0
