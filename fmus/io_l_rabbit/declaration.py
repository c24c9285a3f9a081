"""io_l_rabbit.fmu: input-output linearising (IO-L) controller of RABBIT, thesis (A.8)-(A.11)."""
from __future__ import annotations

import numpy as np

from fmus.rabbit_gait import (COORDS, DEGREE, JOINTS, ROWS, gait_library, gait_parameter_variables,  # noqa: F401
                              gait_parameters, output_dynamics_parameters, rabbit_model, state_inputs,
                              state_near_gait)
from fmus.toolchain import Case, FMUDeclaration, Integer, Real



def casadi_functions():
    import casadi as ca

    from controllers.rabbit_iol import IOLController

    ctrl = IOLController()
    out = []
    for leg in ("right", "left"):
        f = ctrl.fun[leg]
        ins = f.sx_in()
        out.append(ca.Function(f"iol_{leg}", ins, f.call(ins), f.name_in(), f.name_out(), {"cse": True}))
    return out


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """States near a random gait of the library (random phase, perturbed configuration and velocity,
    either stance, random stance-foot position), random gains and torque limit."""
    from controllers.rabbit_iol import pd_gains
    from controllers.rabbit_iol_reference import iol_reference

    lib = gait_library()
    names = sorted(lib)
    rabbit = rabbit_model()
    cases = []
    while len(cases) < n:
        g = lib[names[int(rng.integers(len(names)))]]
        params = gait_parameters(g)
        params.update(settling_time=float(rng.uniform(0.08, 0.5)), damping=float(rng.uniform(0.7, 1.3)),
                      tau_max=float(rng.choice([1e4, rng.uniform(20.0, 200.0)])))
        steps = []
        for _ in range(int(rng.integers(1, 4))):
            leg = ("right", "left")[int(rng.integers(2))]
            q, dq = state_near_gait(rng, g, leg, s_range=(0.0, 1.0), speed_range=(0.8, 1.2), foot_x=2.0)
            dq[:2] += rng.normal(0.0, 0.01, 2)        # a little stance-foot velocity (the plant's drift)
            r = iol_reference(rabbit, q, dq, leg, g.alpha, g.theta_begin, g.theta_end,
                              *pd_gains(params["settling_time"], params["damping"]))
            if r["lam"][1] < 20.0:                    # physically meaningful: the stance foot stays loaded
                continue
            # The torque is a small difference of large terms (gravity and inertial torques of ~300 N m), so it
            # carries an absolute rounding error of ~1e-12 N m in any implementation (a 1e-16 relative change of
            # q moves it by up to 5e-12 N m). The metric |fmu - ref| / max(1, |ref|) is absolute below 1 N m:
            # keep to states whose torques (and horizontal force, same cancellation) are at least 3 N m (10 N) so
            # that it measures the FMU, not the rounding.
            if np.min(np.abs(r["u"])) < 3.0 or abs(r["lam"][0]) < 10.0:
                continue
            inp = {f"q_{c}": float(q[i]) for i, c in enumerate(COORDS)}
            inp.update({f"qd_{c}": float(dq[i]) for i, c in enumerate(COORDS)})
            inp["stance"] = 1 if leg == "left" else -1
            steps.append(inp)
        if steps:
            cases.append(Case(params, steps, h=float(rng.uniform(1e-4, 5e-3))))
    return cases


def step_outputs(P: dict, x: dict) -> dict:
    """The outputs for parameters ``P`` and inputs ``x`` (stateless: nothing else matters)."""
    from controllers.rabbit_iol import pd_gains
    from controllers.rabbit_iol_reference import iol_reference

    alpha = np.array([[P[f"alpha_{r}_{k}"] for k in range(DEGREE + 1)] for r in ROWS])
    Kp, Kd = pd_gains(P["settling_time"], P["damping"])
    q = np.array([x[f"q_{c}"] for c in COORDS])
    dq = np.array([x[f"qd_{c}"] for c in COORDS])
    leg = "left" if x["stance"] == 1 else "right"
    r = iol_reference(rabbit_model(), q, dq, leg, alpha, P["theta_begin"], P["theta_end"], Kp, Kd)
    tau = np.clip(r["u"], -P["tau_max"], P["tau_max"])
    row = {f"tau_{j}": float(tau[i]) for i, j in enumerate(JOINTS)}
    row.update({f"y_{rw}": float(r["y"][i]) for i, rw in enumerate(ROWS)})
    row.update(s=r["s"], lam_x=float(r["lam"][0]), lam_z=float(r["lam"][1]),
               saturated=int(np.sum(np.abs(r["u"]) > P["tau_max"])))
    return row


FMU = FMUDeclaration(
    name="io_l_rabbit",
    description="RABBIT input-output linearising controller (Gibson 2023, (A.8)-(A.11)), HZD gait as parameters",
    variables=[
        *gait_parameter_variables(),
        *output_dynamics_parameters(damping_min=1e-2),
        Real("tau_max", "parameter", "torque saturation of every joint", "N.m", start=1e4, min=0.0),
        *state_inputs(),
        *[Real(f"tau_{j}", "output", f"motor torque at {j}", "N.m") for j in JOINTS],
        *[Real(f"y_{r}", "output", f"virtual-constraint error (A.5), {r.replace('_', ' ')}", "rad")
          for r in ROWS],
        Real("s", "output", "phase variable (A.7)", "1"),
        Real("lam_x", "output", "predicted stance-foot force, x (A.12)", "N"),
        Real("lam_z", "output", "predicted stance-foot force, z (A.12)", "N"),
        Integer("saturated", "output", "number of joints at the torque limit"),
    ],
    extra_sources=("fmus/rabbit_common/rabbit_gait.c", "fmus/rabbit_common/rabbit_torques.c"),
    codegen_sources=("fmus/rabbit_gait.py", "controllers/rabbit_iol.py", "models/hzd.py", "models/rabbit_symbolic.py",
                     "models/robots/rabbit.toml", "fmus/io_l_rabbit/declaration.py"),
    step_size=1e-3,
    lifecycle_inputs={"q_right_hip": 3.3, "qd_left_knee": -0.5},
)
