"""Benchmarks of the RABBIT controllers: IO-NMPC (A.12) solve per control update, FMU vs CasADi + IPOPT."""
from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from .registry import Samples, benchmark

GAIT = "ascent_h100p0mm_v075"      # Fig A.6: 10 cm ascent, 0.75 m/s
DT = 5e-3                          # s, control period (the NMPC's Euler step)
N_IPOPT = 10                       # IPOPT solves per benchmark (about 0.1-0.2 s each)


@lru_cache(maxsize=1)
def _trajectory():
    """States every 5 ms of one perturbed IO-L step on the symbolic model (realistic warm starts)."""
    from controllers.rabbit_iol import simulate_stairs
    from models.hzd import load_gait
    from models.rabbit_symbolic import RabbitModel

    g = load_gait(GAIT)
    q5, dq5 = g.post_impact_state()
    q, dq = RabbitModel.from_toml().pinned("right").to_floating(q5, 1.05 * dq5)
    out = simulate_stairs(g, 1, x0=(q, dq), rtol=1e-8, sample_dt=DT)
    return g, [np.concatenate([s["q"], s["dq"]]) for s in out["samples"] if s["s"] < 0.9]


def _fmu_update_times(N: int, max_iter: int, mu: float, u_max: float):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from pathlib import Path

    from fmus.io_nmpc_rabbit import declaration as d

    path = Path(d.__file__).resolve().parents[1] / "io_nmpc_rabbit.fmu"
    g, states = _trajectory()
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="io_nmpc_rabbit",
                    instanceName=f"bench{N}_{max_iter}")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    P = d.gait_parameters(g)
    fmu.setReal([vr[k] for k in P], list(P.values()))
    fmu.setInteger([vr["N"], vr["max_iter"]], [N, max_iter])
    fmu.setReal([vr["mu"], vr["u_max"], vr["dt"]], [mu, u_max, DT])
    fmu.setReal([vr[n] for n in d.STATE_NAMES], list(states[0]))
    fmu.exitInitializationMode()
    times, t = [], 0.0
    svr = [vr[n] for n in d.STATE_NAMES]
    out_vr = [vr[f"tau_{j}"] for j in d.JOINTS]
    for x in states:
        fmu.setReal(svr, list(x))
        t0 = time.perf_counter()
        fmu.doStep(t, DT)                   # commits the warm start
        fmu.getReal(out_vr)                 # the solve (outputs are computed on demand)
        times.append((time.perf_counter() - t0) * 1e6)
        t += DT
    fmu.terminate()
    fmu.freeInstance()
    return times, states, g


def _ipopt_times(N: int, states, g, mu: float, u_max: float):
    from controllers.rabbit_iol import gait_parameters
    from controllers.rabbit_ionmpc import IONMPC, NMPCSettings, ipopt_reference
    from fmus.io_nmpc_rabbit import declaration as d

    st = NMPCSettings(N=N, dt=DT, mu=mu, u_max=u_max)
    fun = d._functions()
    gp = gait_parameters(g)
    helper = IONMPC(st, functions=fun)
    picks = states[:: max(1, len(states) // N_IPOPT)][:N_IPOPT]
    out = []
    for x in picks:
        n_eff = helper.horizon(x, "right", gp)
        flags = helper.swing_flags(x, "right", gp, np.array([1600.0, 80.0]), n_eff)
        ipopt_reference(fun, st, x, "right", gp, 1600.0, 80.0, n_eff, flags)     # build / warm the cache
        t0 = time.perf_counter()
        ipopt_reference(fun, st, x, "right", gp, 1600.0, 80.0, n_eff, flags)
        out.append((time.perf_counter() - t0) * 1e6)
    return out


def _bench(N: int, max_iter: int, mu: float = 0.9, u_max: float = 150.0):
    times, states, g = _fmu_update_times(N, max_iter, mu, u_max)
    return Samples(times, baseline="CasADi+IPOPT (multiple shooting, converged)",
                   baseline_values=_ipopt_times(N, states, g, mu, u_max))


def _register(name: str, N: int, max_iter: int, doc: str, **constraints) -> None:
    """Benchmark ``ionmpc.<name>``: ``_bench(N, max_iter, **constraints)``."""
    def run():
        return _bench(N, max_iter, **constraints)
    run.__doc__ = doc
    benchmark(f"ionmpc.{name}", unit="us")(run)


_register("rabbit_n10_solve", 10, 1,
          """One control update of io_nmpc_rabbit.fmu through fmpy, N = 10, dt = 5 ms, real-time iteration (one
    Gauss-Newton SQP step, warm-started), mu = 0.9, u_max = 150 N m, along a perturbed 10 cm ascent step;
    baseline: CasADi + IPOPT on the same problem.""")
_register("rabbit_n20_solve", 20, 1, "As ionmpc.rabbit_n10_solve with N = 20.")
_register("rabbit_n10_solve_converged", 10, 20,
          "As ionmpc.rabbit_n10_solve, SQP iterated to convergence (tol 1e-8, at most 20 iterations).")
_register("rabbit_n20_solve_converged", 20, 20, "As ionmpc.rabbit_n20_solve, SQP iterated to convergence.")
_register("rabbit_n20_solve_many_active", 20, 1,
          """As ionmpc.rabbit_n20_solve with mu = 0.5 and u_max = 60 N m: friction and torque rows bind along the
    step (about 12 active-set changes per QP), the expensive case of the active-set QP.""", mu=0.5, u_max=60.0)
