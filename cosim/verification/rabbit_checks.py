"""Verification of the RABBIT HZD gait library and controllers (thesis Appendix A).

The gaits are stored in ``models/gaits/*.json`` (made once by ``python -m models.hzd``); these checks
re-verify them with the symbolic model, never re-optimise.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .registry import check, count

N_LIBRARY = 14      # 0 cm x 2 speeds + (5, 7.5, 10 cm) x (ascent, descent) x 2 speeds


@lru_cache(maxsize=1)
def _library():
    from models.hzd import load_library, library_specs

    lib = load_library()
    missing = sorted({s.name for s in library_specs()} - set(lib))
    if missing:
        raise RuntimeError(f"gait library incomplete; missing {missing} (run python -m models.hzd)")
    return lib


@lru_cache(maxsize=1)
def _poincare():
    """Full-order Poincare analysis of every gait under IO-L (pinned model, phase-domain cvodes)."""
    from controllers.rabbit_iol import pinned_poincare

    return {name: pinned_poincare(g) for name, g in _library().items()}


@check("rabbit.gait.periodic", tolerance=1e-8, unit="rad")
def gait_periodic():
    """Every stored gait is a fixed point of the full closed-loop Poincare map: the pinned 5-DoF model under
    IO-L (A.10)-(A.11) integrated by cvodes (tolerance 1e-12) in the phase from s = 0 to the touchdown s = 1,
    then impact (A.3) and relabelling (A.4); max |P(x*) - x*| over the 10 states (rad, rad/s) and 14 gaits."""
    details = {name: res for name, (res, _) in _poincare().items()}
    if len(details) != N_LIBRARY:
        raise RuntimeError(f"expected {N_LIBRARY} gaits, found {len(details)}")
    return max(details.values()), details


@check("rabbit.gait.hybrid_invariance", tolerance=1e-10, unit="rad")
def gait_hybrid_invariance():
    """The zero-dynamics surface maps into itself under impact and reset: for the pre-impact surface state of
    each gait, max |y|, |dy/sdot| of (A.5) after (A.3)-(A.4)."""
    from models.hzd import ZeroDynamics

    details = {name: ZeroDynamics(g).invariance_residual() for name, g in _library().items()}
    return max(details.values()), details


@check("rabbit.gait.poincare_eigenvalues", tolerance=0.99, unit="-", equations=("(A.3)-(A.4)", "(A.10)-(A.11)"))
def gait_poincare_eigenvalues():
    """Largest modulus of the 9 eigenvalues of the full-order IO-L Poincare map (central differences),
    over all gaits; below 1 means every gait is exponentially stable.  Details: per gait, the restricted
    (zero-dynamics) eigenvalue delta^2 A and the largest full-order modulus."""
    details, worst = {}, 0.0
    for name, g in _library().items():
        _, ev = _poincare()[name]
        details[name] = {"restricted": g.eigenvalue, "full_max_modulus": float(np.abs(ev[0]))}
        worst = max(worst, float(np.abs(ev[0])))
    return worst, details


# Tolerance: central differences (eps = 1e-6) of a map integrated to ~1e-10 carry ~1e-10/1e-6 = 1e-4 noise.
@check("rabbit.gait.restricted_eigenvalue_matches_full", tolerance=1e-4, unit="-", equations=("(A.5)", "Sect. A.3"))
def gait_restricted_eigenvalue_matches_full():
    """HZD theory: with high-gain output feedback the dominant eigenvalue of the full Poincare map is the
    eigenvalue delta^2 A of the restricted (zero-dynamics) map.  Max |difference| over the gaits."""
    details = {name: abs(float(np.abs(ev[0])) - _library()[name].eigenvalue)
               for name, (_, ev) in _poincare().items()}
    return max(details.values()), details


# Tolerance: the NLP integrates the zero dynamics with 30 RK4 steps and Simpson's rule, whose error against
# cvodes is ~1e-5 m/s in speed; the touchdown height is exact (a kinematic equality constraint).
@check("rabbit.gait.speed_and_touchdown", tolerance=1e-4, unit="m/s", equations=("(A.7)", "Sect. A.6"))
def gait_speed_and_touchdown():
    """Re-integrated (cvodes) step time T = int ds / sdot on the periodic orbit, step length L and touchdown
    height from the kinematics: max over gaits of |L/T - v| (m/s) and |z_sw(1) - h| (m)."""
    import casadi as ca

    from models.hzd import ZeroDynamics, constraint_surface, zero_dynamics_terms

    details, worst = {}, 0.0
    for name, g in _library().items():
        zd = ZeroDynamics(g)
        s, xi, t = ca.SX.sym("s"), ca.SX.sym("xi"), ca.SX.sym("t")
        ph, dph, ddph = constraint_surface(ca.DM(g.alpha), g.theta_begin, g.theta_end, s)
        a, b, *_ = zero_dynamics_terms(zd.pinned, ph, dph, ddph)
        F = ca.integrator("T", "cvodes", {"x": ca.vertcat(xi, t), "t": s,
                                          "ode": ca.vertcat(-2 * (a * xi + b), 1 / ca.sqrt(xi))},
                          0.0, 1.0, {"abstol": 1e-12, "reltol": 1e-12})
        T = float(F(x0=[g.sdot_plus ** 2, 0.0])["xf"][1])
        p_sw = zd.pinned.swing_foot_position(g.configuration(1.0))
        e_v = abs(p_sw[0] / T - g.speed)
        e_z = abs(p_sw[1] - g.stair_height)
        details[name] = {"L": float(p_sw[0]), "T": T, "speed_error": e_v, "touchdown_error": e_z}
        worst = max(worst, e_v, e_z)
    return worst, details


# ---------------------------------------------------------------------------------------------------------------
# IO-NMPC (A.12)
# ---------------------------------------------------------------------------------------------------------------
NMPC_GAIT = "ascent_h100p0mm_v075"     # the Fig A.6 gait: 10 cm ascent at 0.75 m/s
N_REFERENCE_STATES = (50, 200)   # (default, --full)


def _iol_normal_force(d, x, leg, gp, Kp, Kd) -> float:
    """Vertical stance force under IO-L at state x (N)."""
    o = d._functions()["dynamics"][leg](x, np.zeros(4), gp, [Kp, Kd], [5e-3, 10.0, 1e4, 0.0])
    return float(np.asarray(o[7]).ravel()[1])


def _nmpc_session(params: dict, name: str):
    from fmus.toolchain import harness
    from fmus.io_nmpc_rabbit import declaration as d
    from pathlib import Path

    path = Path(d.__file__).resolve().parents[1] / "io_nmpc_rabbit.fmu"
    if not path.exists():
        raise RuntimeError(f"{path} is not built (cosim fmus build io_nmpc_rabbit)")
    return harness.FmpySession(path, d.FMU, instance_name=name), d


@check("ionmpc.fmu_matches_reference", tolerance=1e-5, unit="rel")
def ionmpc_fmu_matches_reference():
    """First torque of io_nmpc_rabbit.fmu (Gauss-Newton SQP, dual active-set QP, generated C) against CasADi +
    IPOPT (multiple shooting, exact Hessian, tol 1e-12) on the same NLP (A.12), at 50 states (200 with --full) near the 10 cm /
    0.75 m/s ascent gait (phases 0-0.6, so N = 10 is not shrunk), mu = 0.6 and u_max = 150 N m so that the
    friction cone (A.17.1) and torque limit (A.17.2) are active at part of them.  Max |fmu - ipopt| /
    max(1, |ipopt|) over the four torques."""
    from fmus.toolchain import Case

    from controllers.rabbit_ionmpc import ipopt_reference

    rng = np.random.default_rng(2026)
    params = None
    sess, d = _nmpc_session({}, "ionmpc_vs_ipopt")
    g = _library()[NMPC_GAIT]
    params = d.gait_parameters(g) | {"N": 10, "mu": 0.6, "u_max": 150.0, "warm_start": 0, "max_iter": 50,
                                     "tol": 1e-9}
    P = d.FMU.start_values("parameter", params)
    st, gp, Kp, Kd = d.settings_of(P)
    n_states = count(*N_REFERENCE_STATES)
    states, legs = [], []
    while len(states) < n_states:
        leg = ("right", "left")[len(states) % 2]
        x = d.state_near_gait(rng, g, leg, s_range=(0.0, 0.6))
        if _iol_normal_force(d, x, leg, gp, Kp, Kd) < 50.0:     # physical states: the stance foot is loaded
            continue
        states.append(x)
        legs.append(leg)
    inputs = [{nm: float(v) for nm, v in zip(d.STATE_NAMES, x)} | {"stance": 1 if leg == "left" else -1}
              for x, leg in zip(states, legs)]
    try:
        got = sess.run_case(Case(params, inputs, h=st.dt))
    finally:
        sess.close()
    worst, n_active, n_status, ipopt_failed = 0.0, 0, 0, []
    fun = d._functions()
    from controllers.rabbit_ionmpc import IONMPC
    flags_of = IONMPC(st, functions=fun)
    for x, leg, out in zip(states, legs, got):
        N = flags_of.horizon(x, leg, gp)
        flags = flags_of.swing_flags(x, leg, gp, np.array([Kp, Kd]), N)
        U, tau, stats = ipopt_reference(fun, st, x, leg, gp, Kp, Kd, N, flags)
        if not stats["success"]:
            ipopt_failed.append({"status": stats["return_status"], "fmu_status": int(out["status"])})
            continue
        fmu = np.array([out[f"tau_{j}"] for j in d.JOINTS])
        worst = max(worst, float(np.max(np.abs(fmu - tau) / np.maximum(1.0, np.abs(tau)))))
        n_status += int(out["status"] != 0)
        # active constraints at the reference solution: any stage inequality within 1e-6 of its bound
        xk = np.asarray(x, float)
        for k in range(N):
            o = fun["dynamics"][leg](xk, U[k], gp, [Kp, Kd], [st.dt, st.mu, st.u_max, st.z_min])
            if np.max(np.asarray(o[1])) > -1e-6:
                n_active += 1
                break
            xk = np.asarray(o[0]).ravel()
    if len(ipopt_failed) > n_states // 20:
        raise RuntimeError(f"IPOPT failed at {len(ipopt_failed)} of {n_states} states: {ipopt_failed}")
    return worst, {"states": len(states), "compared": len(states) - len(ipopt_failed),
                   "ipopt_failed": ipopt_failed, "with_active_constraints": n_active,
                   "fmu_status_nonzero": n_status, "horizon": st.N, "gait": NMPC_GAIT}


@check("ionmpc.unconstrained_matches_iol", tolerance=1e-6, unit="rel")
def ionmpc_unconstrained_matches_iol():
    """(A.13): with only the ||ydd - v_L||^2 term (Q = 0, Q_term = 0) and no active constraint the IO-NMPC
    torque is the IO-L torque.  io_nmpc_rabbit.fmu (warm-started from the previous, different state, so the
    SQP has to move) against io_l_rabbit.fmu's Python reference (numpy KKT), at 100 states near each of two
    gaits, N = 10; max |nmpc - iol| / max(1, |iol|)."""
    from fmus.toolchain import Case

    from controllers.rabbit_iol_reference import iol_reference
    from models.rabbit_symbolic import RabbitModel

    rabbit = RabbitModel.from_toml()
    rng = np.random.default_rng(13)
    worst, n_iter = 0.0, []
    for name in ("ascent_h100p0mm_v075", "descent_h075p0mm_v050"):
        g = _library()[name]
        sess, d = _nmpc_session({}, f"unconstrained_{name}")
        params = d.gait_parameters(g) | {"N": 10, "q_y": 0.0, "q_dy": 0.0, "w_term": 0.0, "r": 0.5,
                                         "mu": 1e3, "u_max": 1e5, "swing_constraint": 0, "warm_start": 1}
        P = d.FMU.start_values("parameter", params)
        _, gp, Kp, Kd = d.settings_of(P)
        states = []
        while len(states) < 100:
            x = d.state_near_gait(rng, g, "right", s_range=(0.0, 0.9))
            if _iol_normal_force(d, x, "right", gp, Kp, Kd) >= 50.0:   # and the cone mu = 1e3 stays inactive
                states.append(x)
        inputs = [{nm: float(v) for nm, v in zip(d.STATE_NAMES, x)} | {"stance": -1} for x in states]
        try:
            got = sess.run_case(Case(params, inputs, h=5e-3))
        finally:
            sess.close()
        for x, out in zip(states, got):
            ref = iol_reference(rabbit, x[:7], x[7:], "right", g.alpha, g.theta_begin, g.theta_end, Kp, Kd)["u"]
            fmu = np.array([out[f"tau_{j}"] for j in d.JOINTS])
            worst = max(worst, float(np.max(np.abs(fmu - ref) / np.maximum(1.0, np.abs(ref)))))
            n_iter.append(out["iterations"])
    return worst, {"states": 200, "median_sqp_iterations": float(np.median(n_iter))}


# ---------------------------------------------------------------------------------------------------------------
# R9 / R10 on the symbolic model (the bundled scenarios need plant_rabbit.fmu): the FMUs drive the symbolic plant
# ---------------------------------------------------------------------------------------------------------------
class _FmuController:
    """A controller FMU (io_l_rabbit or io_nmpc_rabbit) as a sampled torque law ``(x, stance) -> tau``."""

    def __init__(self, name: str, params: dict, period: float):
        from pathlib import Path

        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        path = Path(__file__).resolve().parents[2] / "fmus" / f"{name}.fmu"
        if not path.exists():
            raise RuntimeError(f"{path} is not built (cosim fmus build {name})")
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=name,
                             instanceName=f"{name}_symbolic_plant")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            if self.types[k] == "Integer":
                self.fmu.setInteger([self.vr[k]], [int(v)])
            else:
                self.fmu.setReal([self.vr[k]], [float(v)])
        self.fmu.exitInitializationMode()
        self.names = [f"q_{c}" for c in ("x", "z", "pitch", "right_hip", "right_knee", "left_hip", "left_knee")]
        self.names += [n.replace("q_", "qd_", 1) for n in self.names]
        self.out = [self.vr[f"tau_{j}"] for j in ("right_hip", "right_knee", "left_hip", "left_knee")]
        self.t, self.h = 0.0, period
        self.n = 0

    def __call__(self, x, stance):
        self.fmu.setReal([self.vr[n] for n in self.names], list(map(float, x)))
        self.fmu.setInteger([self.vr["stance"]], [1 if stance == "left" else -1])
        self.fmu.doStep(self.n * self.h, self.h)
        self.n += 1
        info = {}
        if "status" in self.vr:
            info["status"] = self.fmu.getInteger([self.vr["status"]])[0]
        return np.array(self.fmu.getReal(self.out)), info

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _walk_here(name, params, gait_name, n_steps, period, x0=None):
    from cosim.verification.rabbit_sim import simulate_sampled
    from models.hzd import load_gait

    ctrl = _FmuController(name, params, period)
    try:
        out = simulate_sampled(load_gait(gait_name), ctrl, n_steps, period, x0=x0)
    finally:
        ctrl.close()
    out.pop("x0", None)
    return out


def _walk(name, params, gait, n_steps, period, x0=None):
    """Closed loop of a controller FMU and the symbolic plant, in a fresh process.

    The FMU binary is loaded in a child process so that it never shares a loaded library (same soname) with
    FMUs that other checks load, rebuild or unload in this process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as ex:
        return ex.submit(_walk_here, name, params, gait.name, n_steps, period, x0).result()


@check("ionmpc.r9_friction_ratio_symbolic_plant", tolerance=0.9 + 1e-6, unit="-",
       equations=("(A.12)", "(A.17.1)", "(A.17.2)"))
def ionmpc_r9_friction_ratio():
    """R9 (Fig A.6) on the symbolic plant: 10 cm ascent at 0.75 m/s from a perturbed start (hip +0.05 rad,
    velocities +15 %), 3 steps, mu = 0.9, torque limit 150 N m.  Value: worst |lam_x / lam_z| at the stance foot
    at the samples of io_nmpc_rabbit.fmu (N = 10, dt = 5 ms, real-time iteration); details: the same for
    io_l_rabbit.fmu at 1 kHz with the same torque limit (the thesis: IO-L violates the cone)."""
    from models.rabbit_symbolic import RabbitModel

    g = _library()[NMPC_GAIT]
    q5, dq5 = g.post_impact_state()
    x0 = RabbitModel.from_toml().pinned("right").to_floating(q5 + np.r_[0, 0, 0, 0.05, 0], 1.15 * dq5)
    from fmus.io_nmpc_rabbit import declaration as d

    gpar = d.gait_parameters(g)
    o_iol = _walk("io_l_rabbit", gpar | {"tau_max": 150.0}, g, 3, 1e-3, x0)
    o_mpc = _walk("io_nmpc_rabbit", gpar | {"N": 10, "mu": 0.9, "u_max": 150.0, "max_iter": 1}, g, 3, 5e-3, x0)
    if o_iol["completed"] < 3 or o_mpc["completed"] < 3:
        raise RuntimeError(f"fell: IO-L {o_iol['completed']} steps, IO-NMPC {o_mpc['completed']} steps of 3")
    status = np.bincount([i["status"] for i in o_mpc["info"]], minlength=3).tolist()
    return float(o_mpc["friction_ratio"].max()), {
        "iol_worst_friction_ratio": float(o_iol["friction_ratio"].max()),
        "nmpc_worst_friction_ratio": float(o_mpc["friction_ratio"].max()),
        "nmpc_status_counts_0_1_2": status, "nmpc_max_abs_torque": float(np.abs(o_mpc["tau"]).max())}


@check("ionmpc.r10_swing_height_symbolic_plant", tolerance=2e-3, unit="m")
def ionmpc_r10_swing_height():
    """R10 (Fig A.7) on the symbolic plant, flat 0.5 m/s gait, 2 steps: swing foot at least z_min = 0.22 m above
    the stance foot for s in [0.45, 0.6] (A.18) (the gait itself reaches 0.205 m there).  Value: the largest
    shortfall max(0, z_min - z_sw) at the samples of io_nmpc_rabbit.fmu (N = 20, dt = 5 ms, RTI); the tolerance
    allows the forward-Euler prediction error of (A.12).  Details: the shortfall under io_l_rabbit.fmu."""
    g = _library()["flat_v050"]
    from fmus.io_nmpc_rabbit import declaration as d

    gpar = d.gait_parameters(g)
    z_min = 0.22
    o_iol = _walk("io_l_rabbit", gpar, g, 2, 5e-3)
    o_mpc = _walk("io_nmpc_rabbit", gpar | {"N": 20, "swing_constraint": 1, "z_min": z_min, "max_iter": 1}, g,
                  2, 5e-3)

    def shortfall(o):
        w = (o["s"] >= 0.45) & (o["s"] <= 0.6)
        return float(max(0.0, z_min - o["swing_height"][w].min()))

    if o_mpc["completed"] < 2:
        raise RuntimeError(f"IO-NMPC fell after {o_mpc['completed']} steps")
    return shortfall(o_mpc), {"iol_shortfall": shortfall(o_iol), "nmpc_min_height": z_min - shortfall(o_mpc),
                              "nmpc_status_counts_0_1_2":
                                  np.bincount([i["status"] for i in o_mpc["info"]], minlength=3).tolist()}
