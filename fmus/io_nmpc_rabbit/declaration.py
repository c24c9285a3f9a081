"""io_nmpc_rabbit.fmu: input-output NMPC of RABBIT (Gibson 2023, (A.12)-(A.18)), self-contained SQP solver."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from fmus import rabbit_gait
from fmus.rabbit_gait import (COORDS, DEGREE, JOINTS, ROWS, gait_library, gait_parameter_variables,  # noqa: F401
                              gait_parameters, output_dynamics_parameters, rabbit_model, state_inputs, state_unit)
from fmus.toolchain import Case, FMUDeclaration, Integer, Real, StateField

STATE_NAMES = tuple(f"q_{c}" for c in COORDS) + tuple(f"qd_{c}" for c in COORDS)
N_MAX = 20
WORK_DOUBLES = 60000        # >= sizeof(IonmpcWork) / 8 (checked at compile time in model.c)


def casadi_functions():
    import casadi as ca

    from controllers.rabbit_ionmpc import stage_functions

    fun = stage_functions()
    out = []
    for kind, short in (("stage", "stage"), ("term", "term"), ("dynamics", "dyn")):
        for leg in ("right", "left"):
            f = fun[kind][leg]
            ins = f.sx_in()
            out.append(ca.Function(f"{short}_{leg}", ins, f.call(ins), f.name_in(), f.name_out(), {"cse": True}))
    return out


@lru_cache(maxsize=1)
def _functions():
    from controllers.rabbit_ionmpc import stage_functions

    return stage_functions(rabbit_model())


def settings_of(P: dict):
    """:class:`controllers.rabbit_ionmpc.NMPCSettings` and ``(gait vector, Kp, Kd)`` of FMU parameters."""
    from controllers.rabbit_iol import pd_gains
    from controllers.rabbit_ionmpc import NMPCSettings

    st = NMPCSettings(N=int(P["N"]), dt=P["dt"], mu=P["mu"], u_max=P["u_max"], z_min=P["z_min"], s_lo=P["s_lo"],
                      s_hi=P["s_hi"], swing_constraint=bool(P["swing_constraint"]), q_y=P["q_y"], q_dy=P["q_dy"],
                      r=P["r"], w_term=P["w_term"], max_iter=int(P["max_iter"]), tol=P["tol"])
    gp = np.array([P[f"alpha_{r}_{k}"] for k in range(DEGREE + 1) for r in ROWS] + [P["theta_begin"],
                                                                                      P["theta_end"]])
    Kp, Kd = pd_gains(P["settling_time"], P["damping"])
    return st, gp, Kp, Kd


def state_near_gait(rng, g, leg, noise_q=0.01, noise_dq=0.1, s_range=(0.0, 0.95)):
    """A floating state ``[q, dq]`` near gait ``g`` at a random phase, for stance ``leg``
    (:func:`fmus.rabbit_gait.state_near_gait`, speed factor 0.9-1.1, stance foot within 1 m of the origin)."""
    q, dq = rabbit_gait.state_near_gait(rng, g, leg, s_range, (0.9, 1.1), 1.0, noise_q, noise_dq)
    return np.concatenate([q, dq])


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """Near-gait states, short horizons (the reference is the Python SQP), constraints sometimes active."""
    lib = gait_library()
    names = sorted(lib)
    cases = []
    while len(cases) < n:
        g = lib[names[int(rng.integers(len(names)))]]
        params = gait_parameters(g)
        params.update(N=int(rng.integers(1, 5)), mu=float(rng.choice([10.0, rng.uniform(0.3, 0.9)])),
                      u_max=float(rng.choice([1e4, rng.uniform(40.0, 150.0)])), q_y=float(rng.choice([0.0, 50.0])),
                      q_dy=float(rng.choice([0.0, 1.0])), swing_constraint=int(rng.integers(2)),
                      z_min=float(rng.uniform(0.02, 0.1)), settling_time=float(rng.uniform(0.1, 0.3)),
                      # a fixed number of SQP iterations (tol = 0): the C and Python solvers take the same path;
                      # a stopping test at tol could stop them one iteration apart
                      max_iter=int(rng.integers(1, 6)), tol=0.0)
        leg = ("right", "left")[int(rng.integers(2))]
        steps = []
        st, gp, Kp, Kd = settings_of(FMU.start_values("parameter", params))
        for _ in range(int(rng.integers(1, 3))):
            x = state_near_gait(rng, g, leg)
            # As for io_l_rabbit: torques and forces are small differences of ~300 N m / N terms, with an
            # absolute rounding error of ~1e-12; the metric is absolute below 1, so keep to loaded stance feet
            # and torques (IO-L values) of at least 3 N m, |lam_x| >= 10 N.
            o = _functions()["dynamics"][leg](x, np.zeros(4), gp, [Kp, Kd], [st.dt, st.mu, st.u_max, st.z_min])
            tau0, lam0 = np.asarray(o[6]).ravel(), np.asarray(o[7]).ravel()
            if lam0[1] < 20.0 or abs(lam0[0]) < 10.0 or np.min(np.abs(tau0)) < 3.0:
                continue
            inp = {nm: float(v) for nm, v in zip(STATE_NAMES, x)}
            inp["stance"] = 1 if leg == "left" else -1
            steps.append(inp)
        if not steps:
            continue
        case = Case(params, steps, h=5e-3)
        # the same conditioning filter on the NMPC solution itself (the metric is absolute below 1)
        if all(min(abs(r[f"tau_{j}"]) for j in JOINTS) >= 3.0 and abs(r["lam_x"]) >= 10.0 for r in reference(case)):
            cases.append(case)
    return cases


def reference(case: Case) -> list[dict]:
    """The Python SQP (:class:`controllers.rabbit_ionmpc.IONMPC`) with the FMU's warm-start rule."""
    from controllers.rabbit_ionmpc import IONMPC

    P = FMU.start_values("parameter", case.params)
    st, gp, Kp, Kd = settings_of(P)
    solver = IONMPC(st, functions=_functions())
    x = FMU.start_values("input")
    warm, warm_leg = None, None
    out = []
    # fmi2ExitInitializationMode computes the outputs once (with the initial inputs); the first fmi2DoStep
    # commits that solve as the warm start, exactly like every later one.
    seq = [(case.inputs[0], False)] if case.inputs else []
    seq += [(inp, True) for inp in case.inputs]
    for inp, record in seq:
        x.update(inp)
        leg = "left" if x["stance"] == 1 else "right"
        x0 = np.array([x[nm] for nm in STATE_NAMES])
        k_td = int(x["preview_step"])
        preview = (k_td, np.array([x[f"preview_w_{nm}"] for nm in STATE_NAMES])) if k_td > 0 else None
        u0 = warm if (P["warm_start"] and warm_leg == leg) else None
        r = solver.solve(x0, leg, gp, Kp, Kd, u_init=u0, preview=preview)
        warm, warm_leg = (np.vstack([r["u"][1:], r["u"][-1:]]) if r["N"] > 0 else None), leg
        if not record:
            continue
        o = _functions()["dynamics"][leg](x0, r["u"][0] if r["N"] > 0 else np.zeros(4), gp, [Kp, Kd],
                                          [st.dt, st.mu, st.u_max, st.z_min])
        lam = np.asarray(o[7]).ravel()
        row = {f"tau_{j}": float(r["tau"][i]) for i, j in enumerate(JOINTS)}
        row.update(status=int(r["status"]), horizon=int(r["N"]), lam_x=float(lam[0]), lam_z=float(lam[1]))
        out.append(row)
    return out


FMU = FMUDeclaration(
    name="io_nmpc_rabbit",
    description="RABBIT input-output NMPC (Gibson 2023, (A.12)-(A.18)): Gauss-Newton SQP, dual active-set QP",
    variables=[
        *gait_parameter_variables(),
        *output_dynamics_parameters(damping_min=0.7072, damping_note=", >= 1/sqrt(2) for the LQR terminal cost"),
        Integer("N", "parameter", "prediction horizon (before shrinking)", start=10, min=1, max=N_MAX),
        Real("dt", "parameter", "forward-Euler step of the prediction", "s", start=5e-3, min=1e-4, max=0.05),
        Real("mu", "parameter", "friction coefficient of (A.17.1)", "1", start=10.0, min=1e-3),
        Real("u_max", "parameter", "torque limit of (A.17.2)", "N.m", start=1e4, min=1e-3),
        Integer("swing_constraint", "parameter", "1: enforce the swing-foot height (A.18)", start=0, min=0, max=1),
        Real("z_min", "parameter", "swing-foot height bound of (A.18), above the stance foot", "m", start=0.08),
        Real("s_lo", "parameter", "phase window start of (A.18)", "1", start=0.45, min=0.0, max=1.0),
        Real("s_hi", "parameter", "phase window end of (A.18)", "1", start=0.6, min=0.0, max=1.0),
        Real("q_y", "parameter", "weight on y in Q", "1", start=0.0, min=0.0),
        Real("q_dy", "parameter", "weight on dy in Q", "1", start=0.0, min=0.0),
        Real("r", "parameter", "weight R on u", "1", start=1e-2, min=1e-8),
        Real("w_term", "parameter", "scale of the CARE terminal cost Q_term", "1", start=1.0, min=0.0),
        Integer("max_iter", "parameter", "SQP iterations per update (1 = real-time iteration)", start=20, min=1,
                max=200),
        Real("tol", "parameter", "SQP stop: max |step| / (1 + max |u|)", "1", start=1e-8, min=0.0),
        Integer("warm_start", "parameter", "1: start from the shifted previous solution", start=1, min=0, max=1),
        *state_inputs(),
        Integer("preview_step", "input", "node k_td of the disturbance preview (A.16); 0 = none", start=0,
                min=0, max=N_MAX),
        *[Real(f"preview_w_{nm}", "input", f"disturbance w of (A.16), component {nm}", state_unit(nm), start=0.0)
          for nm in STATE_NAMES],
        *[Real(f"tau_{j}", "output", f"motor torque at {j}", "N.m") for j in JOINTS],
        Integer("status", "output", "0 solved, 1 iteration limit, 2 QP failed and fell back to IO-L"),
        Integer("iterations", "output", "SQP iterations of the last update"),
        Integer("qp_iterations", "output", "QP active-set changes of the last update, summed"),
        Integer("horizon", "output", "horizon after shrinking (A.5.2)"),
        Real("s", "output", "phase variable (A.7)", "1"),
        Real("lam_x", "output", "predicted stance-foot force at node 0, x", "N"),
        Real("lam_z", "output", "predicted stance-foot force at node 0, z", "N"),
    ],
    state=[StateField(f"double[{WORK_DOUBLES}]", "work", "IonmpcWork (ionmpc_core.h): iterate, QP, solver"),
           StateField(f"double[{4 * N_MAX}]", "u_warm", "committed warm start (4 x n_warm)"),
           StateField(f"double[{4 * N_MAX}]", "u_pending", "warm start from the last solve, committed by doStep"),
           StateField("int", "n_warm", "length of u_warm (nodes)"),
           StateField("int", "n_pending", "length of u_pending (nodes)"),
           StateField("int", "warm_stance", "stance of u_warm (+1 left, -1 right, 0 none)"),
           StateField("int", "pending_stance", "stance of u_pending")],
    extra_sources=("ionmpc_core.c", "fmus/qp/dense_qp.c", "fmus/rabbit_common/rabbit_gait.c",
                   "fmus/rabbit_common/rabbit_torques.c"),
    codegen_sources=("fmus/rabbit_gait.py", "controllers/rabbit_ionmpc.py", "controllers/rabbit_iol.py", "models/hzd.py",
                     "models/rabbit_symbolic.py", "models/robots/rabbit.toml", "fmus/io_nmpc_rabbit/declaration.py"),
    step_size=5e-3,
    lifecycle_inputs={"q_right_hip": 3.3, "qd_x": 0.5},
)
