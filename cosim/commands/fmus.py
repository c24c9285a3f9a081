"""``cosim fmus build|list|validate``: build the project's FMUs, list them, validate them."""
from __future__ import annotations

import sys

from cosim.commands import table_lines


def register(sub) -> None:
    p = sub.add_parser("fmus", help="build, list and validate the project's FMUs",
                       description="FMUs are declared in fmus/<name>/declaration.py and built into fmus/<name>.fmu "
                                   "(see fmus/README.md).")
    fsub = p.add_subparsers(dest="fmus_command", metavar="ACTION")
    fsub.required = True
    b = fsub.add_parser("build", help="build every FMU (incremental) and regenerate docs/fmus.md")
    b.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all)")
    b.add_argument("--force", action="store_true", help="rebuild even if nothing changed")
    b.set_defaults(handler=run_build)
    ls = fsub.add_parser("list", help="list the declared FMUs, their state and interface size")
    ls.set_defaults(handler=run_list)
    v = fsub.add_parser("validate", help="fmpy validate + exported-symbol check of each FMU (--all: every "
                                         "fmu.<name>.* verification check)")
    v.add_argument("names", nargs="*", metavar="NAME", help="FMUs to validate (default: all)")
    v.add_argument("--all", action="store_true", help="run all fmu.<name>.* checks (reference, libcosim, "
                                                     "rebuild, bad input, lifecycle)")
    v.set_defaults(handler=run_validate)


def _names(args):
    from cosim.cli import UserError
    from fmus import build

    known = build.fmu_names()
    unknown = sorted(set(args.names) - set(known))
    if unknown:
        raise UserError(f"unknown FMU(s) {unknown}; declared FMUs: {known}")
    return args.names or known


def run_build(args) -> int:
    from cosim.cli import UserError
    from fmus import build

    names = _names(args)
    try:
        build.build(names, force=args.force)
    except build.BuildError as exc:
        raise UserError(str(exc)) from None
    return 0


def run_list(args) -> int:
    from fmus import build

    rows = [("name", "state", "parameters", "inputs", "outputs", "path")]
    for n in build.fmu_names():
        d = build.load_declaration(n)
        path = build.fmu_path(n)
        stamp = build.BUILD_DIR / n / "stamp"
        if not path.is_file():
            state = "not built"
        elif stamp.is_file() and stamp.read_text() == build.input_stamp(n):
            state = "up to date"
        else:
            state = "stale"
        rows.append((n, state, str(len(d.by_causality("parameter"))), str(len(d.by_causality("input"))),
                     str(len(d.by_causality("output"))), str(path.relative_to(build.ROOT))))
    print("\n".join(table_lines(rows)))
    return 0


def run_validate(args) -> int:
    from cosim.commands.verify import format_table
    from cosim.verification import all_checks, run_check

    names = _names(args)
    kinds = None if args.all else ("validate", "exports")
    checks = [c for c in all_checks() if c.name.startswith("fmu.") and c.name.split(".")[1] in names
              and (kinds is None or c.name.split(".")[-1] in kinds)]
    results = []
    for c in checks:
        r = run_check(c)
        results.append(r)
        if r.error:
            print(f"[{c.name}] raised: {r.error.splitlines()[0]}", file=sys.stderr)
        elif not r.passed:
            print(f"[{c.name}] {r.details}", file=sys.stderr)
    print(format_table(results))
    n_fail = sum(not r.passed for r in results)
    print(f"\n{len(results) - n_fail} passed, {n_fail} failed")
    return 1 if n_fail else 0
