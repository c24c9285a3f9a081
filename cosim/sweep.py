"""Parameter sweeps: many runs of one base scenario, on a local process pool or a Dask cluster.

A sweep file (TOML)::

    [sweep]
    base = "alip_closed_loop_flat"         # bundled scenario name, or a path relative to this file
    description = "forward speed sweep"
    set = { "scenario.stop_time" = 4.0 }   # overrides shared by every run (optional)
    controller = { }                       # ROLE = FMU swaps shared by every run (optional)

    [sweep.grid]                           # the cartesian product of these values ...
    "controller.v_x_des" = [0.0, 0.25, 0.5]

    [[sweep.runs]]                         # ... and/or an explicit list of override tables
    "controller.v_x_des" = 0.75
    controller = { foot_placement = "alip_1step.fmu" }

Each run gets ``OUT/<run id>/`` (a results folder as written by ``cosim run``); ``OUT/summary.csv`` and
``OUT/summary.json`` hold one row of metrics per run. A run whose folder already holds a ``metrics.json`` of
a finished run with the same overrides is skipped, so a sweep that is run again resumes.
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .scenario import ScenarioError, find_scenario, load_scenario
from .results import read_metrics, write_json

SCHEMA_SWEEP = ("base", "name", "description", "set", "controller", "grid", "runs", "plots")
#: metric columns of the summary (nested dicts are flattened with '.')
SUMMARY_METRICS = ("complete", "fell", "fell_time", "stop_reason", "t_end", "impacts", "footsteps",
                   "slip_events", "worst_friction_ratio", "worst_friction_ratio_over_mu",
                   "velocity_tracking_error.rms", "velocity_tracking_error.rms_x",
                   "velocity_tracking_error.rms_y", "mean_velocity.x", "mean_velocity.y",
                   "controller_status_events", "wall_time", "real_time_factor")
#: columns that depend on the machine, not on the simulation (left out when comparing summaries)
TIMING_COLUMNS = ("wall_time", "real_time_factor")


class SweepError(ScenarioError):
    """A sweep file is malformed (the message names the file and the key)."""


@dataclass(frozen=True)
class RunSpec:
    run_id: str
    sets: tuple  # ((key, value), ...)
    controllers: tuple  # ((role, fmu), ...)

    def label(self) -> dict:
        return {**{k: v for k, v in self.sets}, **{f"controller.{r}": f for r, f in self.controllers}}


@dataclass
class Sweep:
    name: str
    source: Path
    base: Path
    runs: list
    plots: bool


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file; every run's scenario is loaded once, so errors show before any run."""
    path = Path(path).resolve()
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise SweepError(f"{path}: no such sweep file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML: {exc}") from None
    if set(raw) != {"sweep"}:
        raise SweepError(f"{path}: expected exactly one table [sweep], got {sorted(raw) or 'none'}")
    s = raw["sweep"]
    for k in s:
        if k not in SCHEMA_SWEEP:
            raise SweepError(f"{path}: key 'sweep.{k}': unknown key. Valid keys: {', '.join(SCHEMA_SWEEP)}")
    if "base" not in s or not isinstance(s["base"], str):
        raise SweepError(f"{path}: key 'sweep.base': missing; expected a bundled scenario name or a path")
    base_arg = s["base"]
    base = (path.parent / base_arg) if (path.parent / base_arg).is_file() else base_arg
    base = find_scenario(base)
    common = s.get("set", {})
    ctl = s.get("controller", {})
    for key, v in (("set", common), ("controller", ctl), ("grid", s.get("grid", {}))):
        if not isinstance(v, dict):
            raise SweepError(f"{path}: key 'sweep.{key}': expected a table, got {v!r}")
    grid = s.get("grid", {})
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise SweepError(f"{path}: key 'sweep.grid.{k}': expected a non-empty array of values, got {vals!r}")
    combos = []
    if grid:
        keys = list(grid)
        for values in itertools.product(*(grid[k] for k in keys)):
            combos.append((dict(zip(keys, values)), {}))
    runs = s.get("runs", [])
    if not isinstance(runs, list):
        raise SweepError(f"{path}: key 'sweep.runs': expected an array of tables ([[sweep.runs]])")
    for i, r in enumerate(runs):
        if not isinstance(r, dict):
            raise SweepError(f"{path}: key 'sweep.runs[{i}]': expected a table of overrides")
        r = dict(r)
        rc = r.pop("controller", {})
        combos.append((r, rc))
    if not combos:
        combos = [({}, {})]
    specs = []
    for i, (sets, ctls) in enumerate(combos):
        all_sets = tuple(sorted({**common, **sets}.items()))
        all_ctl = tuple(sorted({**ctl, **ctls}.items()))
        digest = hashlib.sha1(json.dumps([all_sets, all_ctl], sort_keys=True, default=str).encode()).hexdigest()
        specs.append(RunSpec(f"run{i:03d}-{digest[:8]}", all_sets, all_ctl))
    plots = s.get("plots", False)
    if not isinstance(plots, bool):
        raise SweepError(f"{path}: key 'sweep.plots': expected true or false, got {plots!r}")
    sweep = Sweep(s.get("name", path.stem), path, base, specs, plots)
    for spec in specs:  # fail early, naming the run
        try:
            _load(sweep, spec)
        except ScenarioError as exc:
            raise SweepError(f"{path}: run {spec.run_id} ({spec.label()}): {exc}") from None
    return sweep


def _load(sweep: Sweep, spec: RunSpec):
    ctl = [(r, str(sweep.source.parent / f) if (sweep.source.parent / f).is_file() else f)
           for r, f in spec.controllers]
    return load_scenario(sweep.base, list(spec.sets), ctl)


def _finished(folder: Path, spec: RunSpec) -> dict | None:
    """The metrics of a finished run of ``spec`` in ``folder``, or None."""
    m = read_metrics(folder)
    try:
        with open(folder / "sweep_run.json") as fh:
            same = json.load(fh) == _spec_json(spec)
    except (FileNotFoundError, json.JSONDecodeError):
        same = False
    if m is None or not same:
        return None
    reason = str(m.get("stop_reason", ""))
    if reason.startswith("interrupted") or reason.startswith("error"):
        return None
    return m


def _spec_json(spec: RunSpec) -> dict:
    return json.loads(json.dumps({"run_id": spec.run_id, "sets": spec.sets, "controllers": spec.controllers},
                                 default=str))


def run_one(base: str, source: str, spec: RunSpec, folder: str, plots: bool) -> dict:
    """Run one sweep entry into ``folder`` and return its metrics (executed in a worker)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from .master import Master, SimulationError

    sweep = Sweep("", Path(source), Path(base), [spec], plots)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "sweep_run.json", _spec_json(spec))
    sc = _load(sweep, spec)
    try:
        result = Master(sc, folder).run()
    except SimulationError:
        return read_metrics(folder) or {"stop_reason": "error", "complete": False}
    if plots:
        from .plots import write_plots
        write_plots(result, folder / "plots")
    return result.metrics


def _flatten(m: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in (m or {}).items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def summary_rows(sweep: Sweep, metrics: dict) -> list[dict]:
    rows = []
    for spec in sweep.runs:
        flat = _flatten(metrics.get(spec.run_id))
        row = {"run": spec.run_id, **{k: v for k, v in spec.label().items()}}
        for k in SUMMARY_METRICS:
            row[k] = flat.get(k)
        rows.append(row)
    return rows


def write_summary(out: Path, rows: list[dict]) -> None:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    write_json(out / "summary.json", rows)


@dataclass
class SweepReport:
    out: Path
    rows: list
    ran: list
    skipped: list


def run_sweep(path, out, workers: int | None = None, scheduler: str | None = None, client=None,
              progress: bool = False) -> SweepReport:
    """Run (or resume) a sweep.

    Parameters
    ----------
    path : path
        The sweep file.
    out : path
        Sweep folder: one results folder per run, plus ``summary.csv`` and ``summary.json``.
    workers : int, optional
        Processes of the local pool (default: the number of CPUs, at most the number of runs).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``); the workers must see ``out``.
    client : distributed.Client, optional
        An existing Dask client (instead of ``scheduler``).
    progress : bool
        Show a progress bar over the runs.
    """
    sweep = load_sweep(path)
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    metrics, todo, skipped = {}, [], []
    for spec in sweep.runs:
        m = _finished(out / spec.run_id, spec)
        if m is not None:
            metrics[spec.run_id] = m
            skipped.append(spec.run_id)
        else:
            todo.append(spec)
    args = [(str(sweep.base), str(sweep.source), spec, str(out / spec.run_id), sweep.plots) for spec in todo]
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc=sweep.name)
    try:
        if todo and (scheduler or client is not None):
            own = client is None
            if own:
                from distributed import Client
                client = Client(scheduler)
            try:
                futures = [client.submit(run_one, *a, pure=False, key=f"{sweep.name}-{a[2].run_id}") for a in args]
                from distributed import as_completed
                index = {f.key: a[2].run_id for f, a in zip(futures, args)}
                for f in as_completed(futures):
                    metrics[index[f.key]] = f.result()
                    if bar is not None:
                        bar.update()
            finally:
                if own:
                    client.close()
        elif todo:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed
            n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
            with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn")) as pool:
                futs = {pool.submit(run_one, *a): a[2].run_id for a in args}
                for f in cf_completed(futs):
                    metrics[futs[f]] = f.result()
                    if bar is not None:
                        bar.update()
    finally:
        if bar is not None:
            bar.close()
        rows = summary_rows(sweep, metrics)
        write_summary(out, rows)
    return SweepReport(out, rows, [s.run_id for s in todo], skipped)


def compare_summaries(a: list[dict], b: list[dict]) -> float:
    """Largest difference between two summaries, timing columns left out (inf if their shape differs)."""
    if len(a) != len(b):
        return math.inf
    worst = 0.0
    for ra, rb in zip(a, b):
        if set(ra) != set(rb):
            return math.inf
        for k in ra:
            if k in TIMING_COLUMNS:
                continue
            va, vb = ra[k], rb[k]
            if isinstance(va, (int, float)) and isinstance(vb, (int, float)) and not isinstance(va, bool):
                worst = max(worst, abs(float(va) - float(vb)))
            elif va != vb:
                return math.inf
    return worst
