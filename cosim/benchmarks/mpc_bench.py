"""Solve time of the ALIP-MPC QP in C (the code inside alip_mpc.fmu's doStep) against the Python reference.

The inputs are replayed from a closed loop with alip_model.fmu that activates the constraints: Cassie walking
forward at 0.7 m/s down a 5 degree incline while the friction ahead drops to 0.2 (thesis Fig. 3.5), so the
solves include hard-feasible ones with active slip and step-length bounds and, on the low-friction ground,
hard-infeasible ones that fall through to the slack problem (4.13). Each solve is timed in C with
``clock_gettime`` around ``alip_mpc_solve`` (warm start as in the FMU: from the previous solve's active set),
three repeats per input; the baseline is the Python reference (sampled form (3.14) + DAQP + KKT polish) on
every 10th input, timed with ``perf_counter``.
"""
import time
from functools import lru_cache

import numpy as np

from .registry import Samples, benchmark


@lru_cache(maxsize=4)
def _inputs(N_s: int):
    from cosim.verification.mpc_checks import friction_drop_inputs

    return friction_drop_inputs(N_s)


def _bench(N_s: int) -> Samples:
    from fmus import alip_mpc_c
    from controllers.alip_mpc import load_config
    from controllers.alip_mpc_reference import AlipMpcReference

    cfg = load_config("cassie", N_s=N_s, impact_map="4.12")
    inputs = _inputs(N_s)
    _, times = alip_mpc_c.run(cfg, inputs, repeats=3)
    ref = AlipMpcReference(cfg)
    base = []
    for inp in inputs[::10]:
        t0 = time.perf_counter()
        ref.solve(inp)
        base.append((time.perf_counter() - t0) * 1e6)
    return Samples(times.ravel().tolist(), baseline="Python reference (DAQP)", baseline_values=base)


@benchmark("mpc.cassie_ns4_solve", unit="us")
def cassie_ns4_solve():
    """One ALIP-MPC solve, Cassie (3.16), N_s = 4, all constraints (C core of alip_mpc.fmu)."""
    return _bench(4)


@benchmark("mpc.cassie_ns8_solve", unit="us")
def cassie_ns8_solve():
    """One ALIP-MPC solve, Cassie (3.16), N_s = 8, all constraints (C core of alip_mpc.fmu)."""
    return _bench(8)


def _daqp_bench(N_s: int) -> Samples:
    """DAQP's own solve time (``info["solve_time"]``, measured inside its C code) on the same condensed problems
    as the C core (two samples per step), with the same two-phase slack policy; baseline: our C core."""
    import daqp

    from fmus import alip_mpc_c
    from controllers.alip_mpc import load_config
    from controllers.alip_mpc_reference import AlipMpcReference

    cfg = load_config("cassie", N_s=N_s, impact_map="4.12")
    ref = AlipMpcReference(cfg)
    inputs = _inputs(N_s)[::3]
    vals = []
    for inp in inputs:
        total = 0.0
        for soft in (False, True):
            qp, _ = ref.build(inp, soft=soft, endpoints_only=True)
            hi = np.where(np.isfinite(qp.hi), qp.hi, 1e30)
            lo = np.where(np.isfinite(qp.lo), qp.lo, -1e30)
            _, _, flag, info = daqp.solve(qp.H, qp.f, qp.A, hi, lo, np.zeros(len(hi), dtype=np.int32))
            total += (info["setup_time"] + info["solve_time"]) * 1e6
            if flag in (1, 2):
                break
        vals.append(total)
    _, times = alip_mpc_c.run(cfg, inputs, repeats=1)
    return Samples(vals, baseline="alip_mpc C core", baseline_values=times.ravel().tolist())


@benchmark("mpc.daqp_cassie_ns4_solve", unit="us")
def daqp_cassie_ns4_solve():
    """DAQP (C, timed internally) on the condensed N_s = 4 problems of mpc.cassie_ns4_solve (solver choice)."""
    return _daqp_bench(4)


@benchmark("mpc.daqp_cassie_ns8_solve", unit="us")
def daqp_cassie_ns8_solve():
    """DAQP (C, timed internally) on the condensed N_s = 8 problems of mpc.cassie_ns8_solve (solver choice)."""
    return _daqp_bench(8)
