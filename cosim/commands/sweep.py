"""``cosim sweep``: run a grid or list of overrides over a base scenario (process pool or Dask)."""
from __future__ import annotations

from pathlib import Path

from cosim.commands import table_lines


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run a parameter sweep over a base scenario",
        description="Run every entry of SWEEP (a TOML file with a [sweep] table: base, set, controller, grid, "
                    "runs; see docs/scenarios.md) into OUT/<run id>/ and write OUT/summary.csv and "
                    "OUT/summary.json. Runs already finished in OUT are skipped, so running the same sweep "
                    "again resumes it.")
    p.add_argument("sweep", metavar="SWEEP", help="sweep file")
    p.add_argument("--out", metavar="DIR", help="sweep folder (default: results/<sweep name>)")
    p.add_argument("--workers", type=int, metavar="N", help="processes of the local pool (default: CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler instead (its workers must see --out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args) -> int:
    from cosim.cli import UserError
    from cosim.sweep import load_sweep, run_sweep

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: expected a positive number of processes")
    out = Path(args.out) if args.out else Path("results") / load_sweep(args.sweep).name
    rep = run_sweep(args.sweep, out, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.no_progress)
    cols = ["run", "complete", "fell", "impacts", "velocity_tracking_error.rms", "worst_friction_ratio_over_mu"]
    extra = [k for k in rep.rows[0] if k not in cols and "." in k and not k.startswith(("velocity", "mean"))] \
        if rep.rows else []
    cols = cols[:1] + extra + cols[1:]

    def fmt(v):
        return "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)

    table = [cols] + [[fmt(r.get(c)) for c in cols] for r in rep.rows]
    print("\n".join(table_lines(table)))
    print(f"\n{len(rep.ran)} ran, {len(rep.skipped)} skipped (already finished); summary: {rep.out / 'summary.csv'}")
    return 0
