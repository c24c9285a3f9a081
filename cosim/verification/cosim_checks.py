"""Verification checks of the co-simulation master (``cosim verify -k cosim.`` and pytest).

Each check drives the real master (and, where the check is about the command line, a real ``cosim``
subprocess) on the project's FMUs and returns a measured value with details.
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .registry import check

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "cosim" / "scenarios"
BAD_DIR = SCENARIOS / "bad"
MIN_BAD_SCENARIOS = 15


def _cli_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["OMP_NUM_THREADS"] = "1"
    return env


def _cosim(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True,
                          env=_cli_env(), cwd=kw.pop("cwd", None), timeout=kw.pop("timeout", 120), **kw)


# ---------------------------------------------------------------------------------------------------------
def jacobi_system(stop_time: float = 3.0, step: float = 0.01) -> dict:
    """The ALIP closed loop as a raw scenario both masters can run: Jacobi, one rate, plain connections
    (libcosim has no gains, offsets or terrain source, so the slopes are start values)."""
    comps = {
        "alip": {"fmu": str(ROOT / "fmus" / "alip_model.fmu"),
                 "parameters": {"m": 31.8852, "z_H": 0.8, "T_s": 0.3, "impact_model": 1, "y_c0": -0.1,
                                "L_x0": 1.5, "k_y": 0.05}},
        "controller": {"fmu": str(ROOT / "fmus" / "alip_1step.fmu"),
                       "parameters": {"m": 31.8852, "z_H": 0.8, "T_s": 0.3, "W": 0.27, "v_x_des": 0.4,
                                      "k_y": 0.05}},
    }
    conns = [{"from": f"alip.{v}", "to": f"controller.{v}"}
             for v in ("x_c", "y_c", "L_x", "L_y", "t_in_step", "stance")]
    conns += [{"from": "controller.u_x", "to": "alip.u_x"}, {"from": "controller.u_y", "to": "alip.u_y"}]
    return {"scenario": {"name": "jacobi_check", "stop_time": stop_time, "step": step, "algorithm": "jacobi"},
            "components": comps, "connections": conns, "logging": {"interval": step, "variables": ["*"]}}


def run_libcosim(doc: dict, observe: bool = True) -> tuple[list[str], np.ndarray]:
    """Run ``doc`` (a :func:`jacobi_system`-like raw scenario) in libcosim's fixed-step (Jacobi) algorithm;
    return the output names and an array (steps x outputs) of the outputs after each step (with
    ``observe=False`` all steps run in one ``simulate_until`` call and nothing is read)."""
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    sc = doc["scenario"]
    h_ns = round(sc["step"] * 1e9)
    n_steps = round(sc["stop_time"] / sc["step"])
    ex = CosimExecution.from_step_size(step_size=h_ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    idx, mds = {}, {}
    for name, c in doc["components"].items():
        idx[name] = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=c["fmu"], instance_name=name))
        mds[name] = {v.name: v for v in read_model_description(c["fmu"]).modelVariables}
        for k, v in c.get("parameters", {}).items():
            var = mds[name][k]
            ok = (ex.real_initial_value(idx[name], var.valueReference, float(v)) if var.type == "Real"
                  else ex.integer_initial_value(idx[name], var.valueReference, int(v)))
            if ok is False:
                raise RuntimeError(f"libcosim: initial value {name}.{k} refused")
    for c in doc["connections"]:
        (sc_, sv), (dc, dv) = c["from"].split(".", 1), c["to"].split(".", 1)
        a, b = mds[sc_][sv], mds[dc][dv]
        if a.type == "Real":
            status = ex.connect_real_variables(idx[sc_], a.valueReference, idx[dc], b.valueReference)
        else:  # libcosimpy 0.0.6's connect_integer_variables calls a misspelt attribute; call the C function
            status = ex._CosimExecution__connect_int_variables(ex._CosimExecution__ptr, idx[sc_], a.valueReference,
                                                               idx[dc], b.valueReference)
        if status not in (0, True):
            raise RuntimeError(f"libcosim: connecting {c['from']} -> {c['to']} failed ({status})")
    names, reads = [], []
    for name in doc["components"]:
        outs = [v for v in mds[name].values() if v.causality == "output"]
        for t in ("Real", "Integer"):
            vs = [v for v in outs if v.type == t]
            if vs:
                reads.append((name, t, [v.valueReference for v in vs]))
                names += [f"{name}.{v.name}" for v in vs]
    rows = []
    if not observe:
        if not ex.simulate_until(target_time=n_steps * h_ns):
            raise RuntimeError(f"libcosim: simulate_until failed (status {ex.status()})")
        del ex
        return names, np.zeros((0, len(names)))
    for _ in range(n_steps):
        if not ex.step(step_count=1):
            raise RuntimeError(f"libcosim: step failed (status {ex.status()})")
        row = []
        for name, t, vrs in reads:
            f = obs.last_real_values if t == "Real" else obs.last_integer_values
            row += list(f(idx[name], vrs))
        rows.append(row)
    del ex
    return names, np.array(rows, dtype=float)


@check("cosim.fmpy_equals_libcosim", tolerance=1e-12, unit="-")
def fmpy_equals_libcosim():
    """The ALIP closed loop (alip_model + alip_1step, 300 Jacobi steps with impacts) run by this master and
    by libcosim: the largest difference of any output at any communication point (absolute, scaled by
    max(1, |value|))."""
    import cosim

    doc = jacobi_system()
    r = cosim.run(doc, out=False)
    names, lc = run_libcosim(doc)
    ours = np.column_stack([r[n][1:] for n in names])  # row 0 is t0 (libcosim reports after each step)
    if ours.shape != lc.shape:
        return math.inf, {"shape_master": list(ours.shape), "shape_libcosim": list(lc.shape)}
    err = np.abs(ours - lc) / np.maximum(1.0, np.abs(lc))
    worst = int(np.argmax(err.max(axis=0)))
    impacts = int(r["alip.impact_count"][-1])
    return float(err.max()), {"steps": int(lc.shape[0]), "outputs": len(names), "impacts": impacts,
                              "worst_output": names[worst],
                              "max_abs_state": float(np.abs(lc).max())}


# ---------------------------------------------------------------------------------------------------------
def _swap_target() -> Path | None:
    """A foot-placement FMU other than ALIP-1step, when one is built."""
    for name in ("alip_mpc.fmu",):
        p = ROOT / "fmus" / name
        if p.is_file():
            return p
    return None


@check("cosim.swap_controller", tolerance=0, unit="failures")
def swap_controller():
    """``cosim run alip_closed_loop_flat --controller foot_placement=<other FMU>`` through the CLI: the number
    of failed expectations among: fmus.json and metrics.json name the swapped FMU with its SHA-256, the
    default run names ALIP-1step, the resolved scenario records the override, the swapped controller's
    outputs differ from the default one's. The other FMU is alip_mpc.fmu when built, else a copy of
    alip_1step.fmu re-parameterised (W) so that its outputs differ."""
    import json
    import shutil

    from cosim.component import sha256
    from cosim.results import read_timeseries

    failures, details = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        other = _swap_target()
        extra = []
        if other is None:
            other = tmp / "foot_placement_copy.fmu"
            shutil.copy(ROOT / "fmus" / "alip_1step.fmu", other)
            extra = ["--set", "controller.W=0.3"]
        details["swapped_to"] = other.name
        base = ["run", "alip_closed_loop_flat", "--set", "scenario.stop_time=2.0", "--no-plots", "--no-progress"]
        a = _cosim(*base, "--out", str(tmp / "default"))
        b = _cosim(*base, *extra, "--controller", f"foot_placement={other}", "--out", str(tmp / "swapped"))
        if a.returncode != 0 or b.returncode != 0:
            return math.inf, {"default_rc": a.returncode, "swapped_rc": b.returncode, "stderr": b.stderr[-500:]}
        fa = json.loads((tmp / "default" / "fmus.json").read_text())["controller"]
        fb = json.loads((tmp / "swapped" / "fmus.json").read_text())["controller"]
        mb = json.loads((tmp / "swapped" / "metrics.json").read_text())["controllers"]["controller"]
        want = sha256(other)
        if Path(fa["path"]).name != "alip_1step.fmu":
            failures.append("default run does not record alip_1step.fmu")
        if Path(fb["path"]).resolve() != other.resolve() or fb["sha256"] != want:
            failures.append("fmus.json of the swapped run does not name the swapped FMU and its checksum")
        if mb["fmu"] != fb["path"] or mb["sha256"] != want or mb["role"] != "foot_placement":
            failures.append("metrics.json of the swapped run does not name the swapped FMU")
        resolved = (tmp / "swapped" / "scenario.resolved.toml").read_text()
        if f"controller foot_placement={other.resolve()}" not in resolved:
            failures.append("scenario.resolved.toml does not record the --controller override")
        na, va = read_timeseries(tmp / "default")
        nb, vb = read_timeseries(tmp / "swapped")
        ua, ub = va[:, na.index("controller.u_y")], vb[:, nb.index("controller.u_y")]
        diff = float(np.max(np.abs(ua - ub))) if ua.shape == ub.shape else 0.0
        details["max_u_y_difference"] = diff
        if not diff > 1e-6:
            failures.append("the swapped controller's outputs equal the default one's (or the runs differ in "
                            "length)")
        details["failures"] = failures
        details["swapped_sha256"] = want[:16]
    return float(len(failures)), details


# ---------------------------------------------------------------------------------------------------------
@check("cosim.interrupt_keeps_results", tolerance=0, unit="failures")
def interrupt_keeps_results():
    """SIGINT to a real ``cosim run`` subprocess in the middle of a long run: the number of failed
    expectations among: exit status 130, no traceback, a readable time series with rows and increasing time,
    a metrics.json with complete = false, a stop reason naming SIGINT and a t_end (the last completed step)
    within one logging interval after the last row, impacts counted, a readable events log with them."""
    from cosim.results import read_events, read_metrics, read_timeseries

    failures, details = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        proc = subprocess.Popen(
            [sys.executable, "-m", "cosim.cli", "run", "alip_closed_loop_flat", "--set",
             "scenario.stop_time=100000", "--no-plots", "--no-progress", "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_cli_env())
        ts = out / "timeseries.csv"
        deadline = time.monotonic() + 60
        # wait until the run is well under way: more than 200 logged rows flushed to disk
        while time.monotonic() < deadline and proc.poll() is None:
            if ts.is_file() and ts.stat().st_size > 0 and sum(1 for _ in open(ts)) > 200:
                break
            time.sleep(0.1)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            return math.inf, {"error": "cosim run did not stop within 30 s of SIGINT"}
        details["returncode"] = proc.returncode
        if proc.returncode != 130:
            failures.append(f"exit status {proc.returncode}, expected 130")
        if "Traceback" in err:
            failures.append("a traceback was printed")
        names, data = read_timeseries(out)
        details["rows"] = int(data.shape[0])
        if data.shape[0] < 2 or not np.all(np.diff(data[:, 0]) > 0):
            failures.append("the time series is empty or its time does not increase")
        m = read_metrics(out)
        if m is None:
            failures.append("no metrics.json")
        else:
            details["stop_reason"] = m["stop_reason"]
            if m["complete"] is not False or "SIGINT" not in str(m["stop_reason"]):
                failures.append("metrics.json does not say the run was interrupted by SIGINT")
            # t_end is the last completed base step; rows are logged every 0.01 s, so the last row is at most
            # one logging interval before it (exactly one when the signal came between a step and its row)
            if data.shape[0] and not (-1e-9 <= m["t_end"] - data[-1, 0] <= 0.01 + 1e-9 and m["t_end"] < 100000):
                failures.append("metrics t_end is not within one logging interval after the last logged row")
            if m["impacts"] < 1:
                failures.append("no impacts counted before the interrupt")
        ev = read_events(out)
        details["events"] = len(ev)
        if not any(e["kind"] == "impact" for e in ev):
            failures.append("the events log has no impacts")
    details["failures"] = failures
    return float(len(failures)), details


# ---------------------------------------------------------------------------------------------------------
def _expectation(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    if not first.startswith("# expect:"):
        raise ValueError(f"{path}: the first line must be '# expect: <regular expression>'")
    return first.split(":", 1)[1].strip()


def _bad_one(path: Path, tmp: Path) -> str | None:
    """None when ``cosim run <path>`` fails as it should, else what is wrong."""
    r = _cosim("run", str(path), "--no-plots", "--no-progress", "--out", str(tmp / path.stem), timeout=60)
    err = r.stderr.strip()
    if r.returncode == 0:
        return "exit status 0"
    if "Traceback" in err:
        return "printed a traceback"
    if "\n\n" in err or not err.startswith("cosim run: error: "):
        return f"not one paragraph 'cosim run: error: ...': {err[:200]!r}"
    if str(path) not in err:
        return "the message does not name the file"
    if not re.search(_expectation(path), err):
        return f"message does not match {_expectation(path)!r}: {err[:300]!r}"
    return None


@check("cosim.bad_scenarios", tolerance=0, unit="failures")
def bad_scenarios():
    """Every file of the corpus cosim/scenarios/bad/*.toml (at least 15: missing keys, wrong types, unknown
    keys, variables and components, missing and broken FMUs, bad connections, negative step, ...) run through
    the real ``cosim run``: non-zero exit, one paragraph naming the file, no traceback, and the message
    matching the file's ``# expect:`` line. Value: the failing files, plus the shortfall below 15 files."""
    files = sorted(BAD_DIR.glob("*.toml"))
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(max_workers=2) as pool:
        problems = dict(zip((f.name for f in files), pool.map(lambda f: _bad_one(f, Path(tmp)), files)))
    failing = {k: v for k, v in problems.items() if v is not None}
    return float(len(failing) + max(0, MIN_BAD_SCENARIOS - len(files))), \
        {"files": len(files), "failing": failing}


# ---------------------------------------------------------------------------------------------------------
SWEEP_FILE = SCENARIOS / "sweeps" / "alip_speed.toml"


@check("cosim.sweep_resume", tolerance=0, unit="failures")
def sweep_resume():
    """A 6-run sweep on the process pool; one run folder is then made unfinished (its metrics removed, as an
    interrupted run leaves it) and one made an interrupted run; the sweep is run again. Failed expectations:
    the second pass runs exactly those two, skips the other four, and its summary equals the first one."""
    from cosim.sweep import compare_summaries, run_sweep

    failures, details = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sweep"
        first = run_sweep(SWEEP_FILE, out, workers=2)
        if len(first.ran) != 6:
            failures.append(f"first pass ran {len(first.ran)} runs, expected 6")
        a, b = first.ran[1], first.ran[4]
        (out / a / "metrics.json").unlink()
        import json
        m = json.loads((out / b / "metrics.json").read_text())
        m["complete"], m["stop_reason"] = False, "interrupted (SIGINT) at t = 1.0 s"
        (out / b / "metrics.json").write_text(json.dumps(m))
        second = run_sweep(SWEEP_FILE, out, workers=2)
        details.update(first_ran=len(first.ran), second_ran=sorted(second.ran), second_skipped=len(second.skipped))
        if sorted(second.ran) != sorted([a, b]):
            failures.append(f"second pass ran {second.ran}, expected {[a, b]}")
        if len(second.skipped) != 4:
            failures.append(f"second pass skipped {len(second.skipped)}, expected 4")
        diff = compare_summaries(first.rows, second.rows)
        details["summary_difference"] = diff
        if diff != 0.0:
            failures.append(f"summaries differ by {diff}")
    details["failures"] = failures
    return float(len(failures)), details


@check("cosim.sweep_dask", tolerance=0, unit="-")
def sweep_dask():
    """The same 6-run sweep on the local process pool and on a local Dask cluster (2 in-process workers,
    TCP on 127.0.0.1, reached by its scheduler address): the largest difference between the two summaries
    (timing columns left out; inf when their rows or columns differ)."""
    from distributed import LocalCluster

    from cosim.sweep import compare_summaries, run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        pool = run_sweep(SWEEP_FILE, Path(tmp) / "pool", workers=2)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp",
                          host="127.0.0.1", dashboard_address=None) as cluster:
            # by address, as `cosim sweep --scheduler tcp://HOST:PORT` does
            dask = run_sweep(SWEEP_FILE, Path(tmp) / "dask", scheduler=cluster.scheduler_address)
        diff = compare_summaries(pool.rows, dask.rows)
        return float(diff), {"runs": len(pool.rows), "dask_ran": len(dask.ran),
                             "fell": [r["fell"] for r in dask.rows]}
