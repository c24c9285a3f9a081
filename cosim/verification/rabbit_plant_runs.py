"""The Appendix A results measured on the Simbody plant: RABBIT co-simulations of the bundled scenarios
(``plant_rabbit.fmu`` driven by ``io_l_rabbit.fmu`` or ``io_nmpc_rabbit.fmu``) and the quantities read from them.

Everything here is computed from the plant's own outputs: the coordinates ``plant.q_*`` (the swing-foot height
uses the kinematics of ``models/robots/rabbit.toml``, the same data the plant is built from), the stance-contact
forces ``plant.F_n_*`` / ``plant.F_t_*`` in the contact frame, the contact modes ``plant.mode_*`` (2 = slip) and
``plant.impact_count``.  :func:`run_scenario` runs a scenario in a fresh process, so that the controller FMU's
binary is never mapped twice in one process (a check that rebuilds an FMU and a run that loads it must not share
a process).
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from cosim.master import RunResult
from models.rabbit_symbolic import COORDINATES, RabbitModel

__all__ = ["coordinates", "load_run", "run_scenario", "run_scenarios", "swing_height", "phase", "slip_samples", "impact_times",
           "completed_steps"]

FEET = ("right_foot", "left_foot")


def coordinates(run: RunResult) -> np.ndarray:
    """Plant coordinates (n, 7) in the order of ``models.rabbit_symbolic.COORDINATES``."""
    return np.column_stack([run[f"plant.q_{c}"] for c in COORDINATES])


def _run_here(scenario, sets: dict, out) -> RunResult:
    import cosim

    r = cosim.run(scenario, out=out if out is not None else False, set=sets or None, plots=out is not None)
    return replace(r, scenario=None)   # the callers need the signals only; keep the pickled result small


def run_scenarios(jobs, workers: int = 1) -> list[RunResult]:
    """Run ``jobs`` = [(scenario, sets dict, out folder or None), ...] in fresh (spawned) processes."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futures = [ex.submit(_run_here, sc, sets, out) for sc, sets, out in jobs]
        return [f.result() for f in futures]


def load_run(folder) -> RunResult | None:
    """The run written by ``cosim run ... --out folder`` (None if the folder holds no complete run)."""
    from pathlib import Path

    from cosim.results import read_metrics, read_results_folder

    folder = Path(folder)
    metrics = read_metrics(folder)
    if metrics is None or not metrics.get("complete"):
        return None
    r = read_results_folder(folder)
    return RunResult(r.names, r.time, r.values, r.events, r.metrics, {}, folder)


def run_scenario(scenario, sets: dict | None = None, out=None) -> RunResult:
    """Run one scenario (bundled name, file or document) with ``--set`` style overrides in a fresh process."""
    return run_scenarios([(scenario, sets or {}, out)])[0]


def swing_height(run: RunResult, rabbit: RabbitModel | None = None) -> np.ndarray:
    """Height of the swing foot above the stance foot (m) at every logged sample, from the plant's coordinates;
    the stance leg is the plant's ``stance`` output (-1 right, +1 left): the ``z_sw`` of (A.18)."""
    rabbit = rabbit or RabbitModel.from_toml()
    out = np.empty(len(run.time))
    for k, (q, st) in enumerate(zip(coordinates(run), run["plant.stance"])):
        stance, swing = ("right", "left") if st < 0 else ("left", "right")
        out[k] = rabbit.foot_position(q, swing)[1] - rabbit.foot_position(q, stance)[1]
    return out


def phase(run: RunResult, gait, rabbit: RabbitModel | None = None) -> np.ndarray:
    """Phase ``s`` of (A.7) of ``gait`` at every logged sample, from the plant's coordinates and stance leg (the
    phase function of the IO-L controller, ``controllers.rabbit_iol``)."""
    from controllers.rabbit_iol import IOLController, gait_parameters

    fun = IOLController(rabbit or RabbitModel.from_toml()).fun
    gp = gait_parameters(gait)
    u = np.column_stack([run[f"plant.qd_{c}"] for c in COORDINATES])
    out = np.empty(len(run.time))
    for k, (q, dq, st) in enumerate(zip(coordinates(run), u, run["plant.stance"])):
        out[k] = float(fun["right" if st < 0 else "left"](q, dq, gp, [1.0, 1.0])[3])
    return out


def slip_samples(run: RunResult) -> int:
    """Logged samples at which a foot was slipping (contact mode 2)."""
    return int(sum(np.count_nonzero(run[f"plant.mode_{f}"] == 2) for f in FEET))


def impact_times(run: RunResult) -> np.ndarray:
    """Times of the logged samples at which the plant's impact count increased (s)."""
    n = run["plant.impact_count"]
    return run.time[1:][np.diff(n) > 0]


def completed_steps(run: RunResult) -> int:
    """Stance changes of the plant (one per completed step)."""
    return int(np.count_nonzero(np.diff(run["plant.stance"]) != 0))
