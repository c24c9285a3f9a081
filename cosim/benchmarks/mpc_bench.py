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


def _daqp_times(cfg, inputs) -> list:
    """DAQP's own time (setup + solve, measured inside its C code, us) per input on the condensed problems of the
    C core (two samples per step), with the same two-phase slack policy: the hard problem, then the slack
    problem (4.13) if DAQP finds the hard one infeasible."""
    import daqp

    from controllers.alip_mpc_reference import AlipMpcReference

    ref = AlipMpcReference(cfg)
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
    return vals


def _daqp_bench(N_s: int) -> Samples:
    """DAQP on the closed-loop problems of ``_bench``; baseline: our C core."""
    from fmus import alip_mpc_c
    from controllers.alip_mpc import load_config

    cfg = load_config("cassie", N_s=N_s, impact_map="4.12")
    inputs = _inputs(N_s)[::3]
    _, times = alip_mpc_c.run(cfg, inputs, repeats=1)
    return Samples(_daqp_times(cfg, inputs), baseline="alip_mpc C core", baseline_values=times.ravel().tolist())


# ---- one path at a time: no active constraint, active constraints, slack problem; cold and warm -------------

PATH_CASES = 300
PATHS = ("free", "active", "slack")


@lru_cache(maxsize=1)
def _path_cases():
    """Random, unrelated Cassie (3.16) inputs, N_s = 4, impact map (4.12), 300 per path, sorted by what the
    problem needs (decided on the reference's problem, so the same cases for every version of the C core):
    ``free``: the unconstrained minimiser is feasible; ``active``: the hard problem is feasible but not at the
    unconstrained minimiser; ``slack``: the hard problem is infeasible and the slack problem (4.13) feasible
    (tau* in (0, 1), ``mpc_checks.slack_scale``). Each case comes with its predecessor, the controller call
    10 ms earlier (the state moved back along the ALIP flow, plus measurement noise of 1 mm and
    0.1 kg m^2/s), whose solve provides the warm start."""
    from controllers.alip_mpc import MpcInput, load_config
    from controllers.alip_mpc_reference import AlipMpcReference
    from cosim.verification.mpc_checks import SEED, random_input, slack_family_input, slack_scale
    from models import alip

    cfg = load_config("cassie", N_s=4, impact_map="4.12")
    ref = AlipMpcReference(cfg.with_(dt=cfg.p.T_s))          # one sample per step: the C core's endpoint problem
    rng = np.random.default_rng(SEED + 20)
    cases = {k: [] for k in PATHS}
    while min(len(v) for v in cases.values()) < PATH_CASES:
        r = rng.random()
        if r < 0.4:
            inp = random_input(rng, cfg.p, cfg.N_s, hard_states=r < 0.2)
        else:
            inp = slack_family_input(rng, cfg.p, cfg.N_s)
        qp, _ = ref.build(inp, soft=False, endpoints_only=True)
        if qp.violation(np.linalg.solve(qp.H, -qp.f)) <= 0.0:
            kind = "free"
        else:
            tau, _ = slack_scale(ref, inp)
            kind = "active" if tau == 0.0 else ("slack" if tau < 1.0 else None)
        if kind is None or len(cases[kind]) >= PATH_CASES:
            continue
        dt = 0.01
        t_prev = max(inp.t_in_step - dt, 0.0)
        x_prev = (alip.transition(cfg.p, t_prev - inp.t_in_step) @ inp.x
                  + rng.normal(0.0, 1.0, 4) * np.array([1e-3, 1e-3, 0.1, 0.1]))
        prev = MpcInput(x=x_prev, t_in_step=t_prev, stance=inp.stance, v_x_des=inp.v_x_des, v_y_des=inp.v_y_des,
                        k_x=inp.k_x, k_y=inp.k_y, mu=inp.mu, terrain=inp.terrain)
        cases[kind].append((prev, inp))
    return cfg, cases


def _path_bench(path: str, warm: bool) -> Samples:
    from fmus import alip_mpc_c

    cfg, cases = _path_cases()
    inputs = [inp for _, inp in cases[path]]
    if warm:                       # solve the predecessor, then the case (warm start from it); time the case
        seq = [x for pair in cases[path] for x in pair]
        _, times = alip_mpc_c.run(cfg, seq, repeats=3, warm_start=True)
        times = times[1::2]
    else:
        _, times = alip_mpc_c.run(cfg, inputs, repeats=3, warm_start=False)
    return Samples(times.ravel().tolist(), baseline="DAQP (setup + solve, cold)",
                   baseline_values=_daqp_times(cfg, inputs))


def _register_path(path: str, what: str) -> None:
    """Benchmarks ``mpc.cassie_ns4_solve_<path>`` (cold start) and ``..._warm`` (warm-started from the solve of
    the controller call 10 ms earlier), each beside DAQP on the same problems."""
    for warm in (False, True):
        def run(warm=warm):
            return _path_bench(path, warm)
        run.__doc__ = (f"C core of alip_mpc.fmu, Cassie (3.16), N_s = 4, (4.12): {what}; "
                       + ("warm-started from the controller call 10 ms earlier" if warm else "cold start")
                       + "; baseline DAQP (hard, then slack problem) on the same problems.")
        benchmark(f"mpc.cassie_ns4_solve_{path}" + ("_warm" if warm else ""), unit="us")(run)


_register_path("free", "no constraint active (the unconstrained minimiser is feasible)")
_register_path("active", "hard problem feasible, constraints active")
_register_path("slack", "hard problem infeasible, slack problem (4.13) feasible: the hard solve that proves "
               "infeasibility plus the slack solve")


def _register_horizon(N_s: int) -> None:
    """Benchmarks ``mpc.cassie_ns<N_s>_solve`` (the C core on the Fig. 3.5 loop) and ``mpc.daqp_cassie_ns<N_s>_solve``
    (DAQP on the same problems, for the solver choice)."""
    def core():
        return _bench(N_s)
    core.__doc__ = f"One ALIP-MPC solve, Cassie (3.16), N_s = {N_s}, all constraints (C core of alip_mpc.fmu)."
    benchmark(f"mpc.cassie_ns{N_s}_solve", unit="us")(core)

    def daqp():
        return _daqp_bench(N_s)
    daqp.__doc__ = (f"DAQP (C, timed internally) on the condensed N_s = {N_s} problems of mpc.cassie_ns{N_s}_solve "
                    "(solver choice).")
    benchmark(f"mpc.daqp_cassie_ns{N_s}_solve", unit="us")(daqp)


_register_horizon(4)
_register_horizon(8)
