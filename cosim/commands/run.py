"""``cosim run``: run one scenario and write its results folder."""
from __future__ import annotations

import json
import signal
import sys
from pathlib import Path


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM during a run; ``signame`` goes into the partial metrics."""

    def __init__(self, signame: str):
        super().__init__(signame)
        self.signame = signame


def _raise(signum, frame):
    raise Interrupted(signal.Signals(signum).name)


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="run a co-simulation scenario",
        description="Run SCENARIO (a TOML file or the name of a bundled scenario, see `cosim list`) and write "
                    "its results folder as it goes: timeseries.csv, events.csv, scenario.resolved.toml, "
                    "fmus.json, and at the end metrics.json and plots/*.png. An interrupted run (Ctrl-C, "
                    "SIGTERM) leaves its partial results and a metrics.json that says why it stopped. Exit status: 0, "
                    "1 when a fall rule stopped the run, 2 on an error in the scenario or an FMU, 130 when "
                    "interrupted.")
    p.add_argument("scenario", metavar="SCENARIO", help="scenario file or bundled scenario name")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value (TOML syntax): scenario.stop_time=5, terrain.patches.0.mu=0.3, "
                        "controller.v_x_des=0.3 (COMPONENT.VARIABLE sets a start value); repeatable")
    p.add_argument("--controller", dest="controllers", action="append", default=[], metavar="ROLE=FMU",
                   help="run FMU for the component that plays ROLE (e.g. foot_placement=fmus/alip_mpc.fmu); "
                        "repeatable")
    p.add_argument("--out", metavar="DIR", help="results folder (default: results/<scenario>-<UTC time>)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args) -> int:
    from cosim import default_results_dir
    from cosim.master import Master
    from cosim.scenario import load_scenario

    sc = load_scenario(args.scenario, args.sets, args.controllers)
    out = Path(args.out) if args.out else default_results_dir(sc.name)
    master = Master(sc, out, progress=not args.no_progress)
    for name, c in sc.components.items():
        print(f"{name:>14} ({c['role']}): {c['fmu']}", file=sys.stderr)
    old = signal.signal(signal.SIGTERM, _raise)
    try:
        result = master.run()
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "partial_result", None)
        if partial is not None and not args.no_plots and len(partial.time) > 1:
            from cosim.plots import write_plots
            write_plots(partial, out / "plots")  # the plots of the partial run, too
        print(f"partial results: {out} ({partial.metrics['stop_reason'] if partial else 'interrupted'})",
              file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGTERM, old)
    if not args.no_plots:
        from cosim.plots import write_plots
        write_plots(result, out / "plots")
    m = result.metrics
    keys = ("complete", "stop_reason", "fell", "fell_time", "t_end", "impacts", "footsteps", "slip_events",
            "worst_friction_ratio_over_mu", "velocity_tracking_error", "wall_time", "real_time_factor")
    print(json.dumps({k: m.get(k) for k in keys}, indent=1))
    print(f"results: {out}")
    return 0 if not m["fell"] else 1
