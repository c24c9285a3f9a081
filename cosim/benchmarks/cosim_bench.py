"""Benchmarks of the co-simulation master: cost per communication step per FMU on the ALIP closed loop
(alip_model.fmu + alip_1step.fmu, Jacobi, 1 ms step, 3000 steps), side by side with a bare fmpy call loop
doing the same gets, sets and steps, and with libcosim running the same system."""
from __future__ import annotations

import time

from .registry import Samples, benchmark

N_STEPS = 3000
STEP = 1e-3
REPEATS = 7


def _system():
    from cosim.verification.cosim_checks import jacobi_system

    doc = jacobi_system(stop_time=N_STEPS * STEP, step=STEP)
    doc["logging"] = {"interval": 100 * STEP, "variables": ["alip.x_c"]}
    return doc


def _master_samples(doc) -> list[float]:
    import cosim

    out = []
    for _ in range(REPEATS):
        r = cosim.run(doc, out=False)
        out.append(r.metrics["step_loop_wall_time"] / (r.metrics["base_steps"] * len(doc["components"])) * 1e6)
    return out


def _bare_fmpy_samples(doc) -> list[float]:
    """The same system as a hand-written fmpy loop (FMU2Slave.getReal/getInteger/setReal/setInteger/doStep),
    Jacobi order, no logging: the cost an engineer pays without a master."""
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    comps = doc["components"]
    samples = []
    for _ in range(REPEATS):
        fmus, mds, dirs = {}, {}, []
        for name, c in comps.items():
            md = read_model_description(c["fmu"])
            d = extract(c["fmu"])
            dirs.append(d)
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=name)
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            v = {x.name: x for x in md.modelVariables}
            for k, val in c["parameters"].items():
                (f.setReal if v[k].type == "Real" else f.setInteger)([v[k].valueReference], [val])
            f.enterInitializationMode()
            f.exitInitializationMode()
            fmus[name], mds[name] = f, v
        routes = []  # (src fmu, getter, [vr], dst fmu, setter, [vr])
        for c in doc["connections"]:
            (sc, sv), (dc, dv) = c["from"].split(".", 1), c["to"].split(".", 1)
            a, b = mds[sc][sv], mds[dc][dv]
            real = a.type == "Real"
            routes.append((fmus[sc].getReal if real else fmus[sc].getInteger, [a.valueReference],
                           fmus[dc].setReal if real else fmus[dc].setInteger, [b.valueReference]))
        steppers = [f.doStep for f in fmus.values()]
        t0 = time.perf_counter()
        for n in range(N_STEPS):
            vals = [get(vr) for get, vr, _, _ in routes]
            for (_, _, put, vr), v in zip(routes, vals):
                put(vr, v)
            t = n * STEP
            for step in steppers:
                step(t, STEP)
        samples.append((time.perf_counter() - t0) / (N_STEPS * len(fmus)) * 1e6)
        for f in fmus.values():
            f.terminate()
            f.freeInstance()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    return samples


def _libcosim_samples(doc) -> list[float]:
    """libcosim's stepping cost alone: the time of a 3N-step run minus that of an N-step run (the set-up,
    FMU loading and initialisation cancel), over 2N steps per FMU."""
    import copy

    from cosim.verification import cosim_checks

    long = copy.deepcopy(doc)
    long["scenario"]["stop_time"] = 3 * doc["scenario"]["stop_time"]
    out = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        cosim_checks.run_libcosim(doc, observe=False)
        t1 = time.perf_counter()
        cosim_checks.run_libcosim(long, observe=False)
        t2 = time.perf_counter()
        out.append(((t2 - t1) - (t1 - t0)) / (2 * N_STEPS * len(doc["components"])) * 1e6)
    return out


@benchmark("cosim.master_overhead_per_fmu_step", unit="us")
def master_overhead_per_fmu_step():
    """Wall time of the master's stepping loop per communication step per FMU (routing, sets, gets, doStep,
    stop rules, events, logging every 100 steps), against the bare fmpy loop on the same system (ratio =
    master / bare fmpy; aim <= 1.5)."""
    doc = _system()
    ours = _master_samples(doc)
    base = _bare_fmpy_samples(doc)
    return Samples(ours, baseline="bare fmpy loop", baseline_values=base)


@benchmark("cosim.libcosim_per_fmu_step", unit="us")
def libcosim_per_fmu_step():
    """libcosim (libcosimpy, fixed-step algorithm, its C++ loop; set-up cancelled by differencing two run
    lengths) on the same system, per communication step per FMU, against the bare fmpy loop."""
    doc = _system()
    return Samples(_libcosim_samples(doc), baseline="bare fmpy loop", baseline_values=_bare_fmpy_samples(doc))
