"""The thesis results R1-R5 on Cassie (docs/architecture.md, issue 19): run the bundled walks and draw their figures.

``python -m experiments.cassie_results [--run] [--only r1,r2,...] [--dir DIR] [--stop-time S]`` runs (with
``--run``) every walk of the selected results into ``DIR/<run>`` (``cosim run`` folders; a run stopped by an
FMU error keeps its partial results and is drawn up to the error) and writes each result's figures into
``DIR/<r>_figures/`` with :mod:`experiments.walking_plots`:

=====  ==========================================  ==============================================================
R      runs (bundled scenario, overrides)            figures
=====  ==========================================  ==============================================================
r1     cassie_r1_lateral_slope5 (+ ``_1step``)       velocity (Fig 3.4a), footholds
r2     cassie_r2_lateral_slope11 (+ ``_1step``)      velocity (Fig 3.4b), footholds
r3     cassie_r3_friction_drop, N_s = 8 and 2        friction ratio (Fig 3.5), footholds
r4     cassie_r4_low_friction, told mu = 0.55, 1.0   slip (Figs 3.14/3.15), friction ratio
r5     the six cassie_r5_* walks                     velocity, momentum (Figs 3.10-3.13), footholds
=====  ==========================================  ==============================================================

The measured figures of each run are those of the registered checks ``walking.cassie.r1_*`` ... ``r5_steep``
(``cosim.verification.walking_checks.walk_summary``), printed as JSON with ``--summary``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

#: run folder: (bundled scenario, --set overrides, label in the figures)
RUNS = {
    "r1_mpc": ("cassie_r1_lateral_slope5", {}, "ALIP-MPC"),
    "r1_1step": ("cassie_r1_lateral_slope5_1step", {}, "ALIP-1step"),
    "r2_mpc": ("cassie_r2_lateral_slope11", {}, "ALIP-MPC"),
    "r2_1step": ("cassie_r2_lateral_slope11_1step", {}, "ALIP-1step"),
    "r3_ns8": ("cassie_r3_friction_drop", {}, "N_s = 8"),
    "r3_ns2": ("cassie_r3_friction_drop", {"components.controller.parameters.N_s": 2}, "N_s = 2"),
    "r4_true": ("cassie_r4_low_friction", {}, "told mu = 0.55 (true)"),
    "r4_mu1": ("cassie_r4_low_friction", {"components.controller.parameters.mu": 1.0}, "told mu = 1.0"),
    "r5_fwd6": ("cassie_r5_forward_slope6", {}, "1.5 m/s up 6 deg"),
    "r5_lat13": ("cassie_r5_lateral_slope13", {}, "0.5 m/s sideways up 13 deg"),
    "r5_fwd22": ("cassie_r5_forward_slope22", {}, "1.0 m/s up 22 deg"),
    "r5_lat22": ("cassie_r5_lateral_slope22", {}, "0.3 m/s sideways up 22 deg"),
    "r5_fwd_onto13": ("cassie_r5_forward_onto_slope13", {}, "1.0 m/s onto 13 deg"),
    "r5_lat_onto13": ("cassie_r5_lateral_onto_slope13", {}, "0.5 m/s sideways onto 13 deg"),
}

#: result: (its runs, [(figure file, walking_plots function name, runs drawn or None for all)])
RESULTS = {
    "r1": (("r1_mpc", "r1_1step"), [("velocity.png", "velocity_figure", None),
                                    ("footholds.png", "foothold_figure", None)]),
    "r2": (("r2_mpc", "r2_1step"), [("velocity.png", "velocity_figure", None),
                                    ("footholds.png", "foothold_figure", None)]),
    "r3": (("r3_ns8", "r3_ns2"), [("friction.png", "friction_figure", None),
                                  ("footholds.png", "foothold_figure", None)]),
    "r4": (("r4_true", "r4_mu1"), [("slip.png", "slip_figure", None), ("friction.png", "friction_figure", None)]),
    "r5": (("r5_fwd6", "r5_lat13", "r5_fwd22", "r5_lat22", "r5_fwd_onto13", "r5_lat_onto13"),
           [("velocity_forward.png", "velocity_figure", ("r5_fwd6", "r5_fwd22", "r5_fwd_onto13")),
            ("velocity_lateral.png", "velocity_figure", ("r5_lat13", "r5_lat22", "r5_lat_onto13")),
            ("momentum_transitions.png", "momentum_figure", ("r5_fwd_onto13", "r5_lat_onto13")),
            ("footholds_forward_onto13.png", "foothold_figure", ("r5_fwd_onto13",)),
            ("footholds_lateral_onto13.png", "foothold_figure", ("r5_lat_onto13",))]),
}


def run_case(name: str, folder: Path, stop_time: float) -> str | None:
    """Run the walk ``name`` of :data:`RUNS` into ``folder``; the FMU error that stopped it, or None."""
    import cosim
    from cosim.master import SimulationError

    scenario, overrides, _ = RUNS[name]
    try:
        cosim.run(scenario, out=folder, plots=False, set={"scenario.stop_time": stop_time, **overrides})
    except SimulationError as exc:
        return str(exc)
    return None


def figures(result: str, folder: Path) -> list[Path]:
    """Write the figures of ``result`` (a key of :data:`RESULTS`) from the run folders under ``folder``."""
    import matplotlib.pyplot as plt

    from experiments import walking_plots

    runs, figs = RESULTS[result]
    out = folder / f"{result}_figures"
    paths = []
    for file, function, subset in figs:
        drawn = [(folder / r, RUNS[r][2]) for r in (subset or runs) if (folder / r / "metrics.json").is_file()]
        if not drawn:
            continue
        paths.append(out / file)
        plt.close(getattr(walking_plots, function)(drawn, out=paths[-1]))
    return paths


def summary(result: str, folder: Path) -> dict:
    """The checks' measured figures (``walk_summary``) of each run of ``result`` found under ``folder``."""
    from cosim.scenario import load_scenario
    from cosim.verification.walking_checks import R3_DROP_X, walk_summary
    from experiments.run_folder import read_run_folder

    out = {}
    for r in RESULTS[result][0]:
        if not (folder / r / "metrics.json").is_file():
            continue
        run = read_run_folder(folder / r)
        settle = load_scenario(RUNS[r][0]).data["metrics"]["settle_time"]
        on_patch = (lambda x, y: x >= R3_DROP_X) if result == "r3" else None
        out[r] = walk_summary(run, float(run.scenario["scenario"]["stop_time"]), settle, on_patch)
        out[r]["stop_reason"] = run.metrics["stop_reason"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.cassie_results", description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="run the walks first (else draw existing folders)")
    ap.add_argument("--only", default=",".join(RESULTS), help="comma-separated results (default: all)")
    ap.add_argument("--dir", default="results/cassie_r", help="folder of the run folders and figures")
    ap.add_argument("--stop-time", type=float, default=10.0, help="walk length (s), default 10")
    ap.add_argument("--summary", action="store_true", help="print the measured figures of each run as JSON")
    a = ap.parse_args(argv)
    chosen = [r.strip() for r in a.only.split(",") if r.strip()]
    unknown = [r for r in chosen if r not in RESULTS]
    if unknown:
        ap.error(f"--only: unknown result(s) {unknown}; expected some of {list(RESULTS)}")
    folder = Path(a.dir)
    for result in chosen:
        if a.run:
            for name in RESULTS[result][0]:
                error = run_case(name, folder / name, a.stop_time)
                reason = json.loads((folder / name / "metrics.json").read_text())["stop_reason"]
                print(f"{name}: {'stopped by an FMU error: ' + error if error else reason}")
        for p in figures(result, folder):
            print(p)
        if a.summary:
            print(json.dumps({result: summary(result, folder)}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
