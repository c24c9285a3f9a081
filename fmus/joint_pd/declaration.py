"""joint_pd.fmu: saturated joint PD controller for RABBIT's four actuated joints (posture holding)."""
from __future__ import annotations

import numpy as np

from fmus.toolchain import Case, FMUDeclaration, Integer, Real

JOINTS = ("right_hip", "right_knee", "left_hip", "left_knee")  # models/robots/rabbit.toml [[actuator]] order


def casadi_functions():
    import casadi as ca

    q = ca.SX.sym("q", 4)
    qd = ca.SX.sym("qd", 4)
    q_ref = ca.SX.sym("q_ref", 4)
    p = ca.SX.sym("p", 3)  # K_p, T_d, tau_max
    raw = p[0] * (q_ref - q - p[1] * qd)
    tau = ca.fmin(ca.fmax(raw, -p[2]), p[2])
    return [ca.Function("pd", [q, qd, q_ref, p], [tau, raw], ["q", "qd", "q_ref", "p"], ["tau", "tau_raw"])]


def pd_reference(q, qd, q_ref, K_p, T_d, tau_max):
    """numpy reference: tau = clip(K_p (q_ref - q - T_d qd), -tau_max, tau_max), and how many joints clip."""
    raw = K_p * (np.asarray(q_ref) - np.asarray(q) - T_d * np.asarray(qd))
    tau = np.clip(raw, -tau_max, tau_max)
    return tau, int(np.sum(np.abs(raw) > tau_max))


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    cases = []
    for _ in range(n):
        params = {"K_p": float(rng.uniform(10.0, 800.0)), "T_d": float(rng.uniform(0.0, 0.2)),
                  "tau_max": float(rng.uniform(5.0, 200.0))}
        params.update({f"q_ref_{j}": float(rng.uniform(-1.0, 1.0)) for j in JOINTS})
        steps = []
        for _ in range(int(rng.integers(1, 4))):
            inp = {f"q_{j}": float(rng.uniform(-1.5, 1.5)) for j in JOINTS}
            inp.update({f"qd_{j}": float(rng.uniform(-8.0, 8.0)) for j in JOINTS})
            steps.append(inp)
        cases.append(Case(params, steps, h=float(rng.uniform(1e-4, 1e-2))))
    return cases


def step_outputs(P: dict, x: dict) -> dict:
    """The outputs for parameters ``P`` and inputs ``x`` (stateless: nothing else matters)."""
    tau, n_sat = pd_reference([x[f"q_{j}"] for j in JOINTS], [x[f"qd_{j}"] for j in JOINTS],
                              [P[f"q_ref_{j}"] for j in JOINTS], P["K_p"], P["T_d"], P["tau_max"])
    row = {f"tau_{j}": float(tau[i]) for i, j in enumerate(JOINTS)}
    row["saturated"] = n_sat
    return row


FMU = FMUDeclaration(
    name="joint_pd",
    description="Saturated joint PD controller for RABBIT's four actuated joints (posture holding)",
    variables=[
        Real("K_p", "parameter", "proportional gain, N m per rad (K_d = K_p T_d)", "N.m", start=300.0, min=0.0),
        Real("T_d", "parameter", "derivative time (K_d = K_p T_d)", "s", start=0.05, min=0.0),
        Real("tau_max", "parameter", "torque limit of every joint", "N.m", start=150.0, min=0.0),
        *[Real(f"q_ref_{j}", "parameter", f"reference angle of {j}", "rad", start=0.0) for j in JOINTS],
        *[Real(f"q_{j}", "input", f"measured angle of {j}", "rad", start=0.0) for j in JOINTS],
        *[Real(f"qd_{j}", "input", f"measured angular velocity of {j}", "rad/s", start=0.0) for j in JOINTS],
        *[Real(f"tau_{j}", "output", f"motor torque at {j} (joint side)", "N.m") for j in JOINTS],
        Integer("saturated", "output", "number of joints at the torque limit"),
    ],
    extra_sources=("fmus/fmi2/stateless_model.c",   # model_exit_initialization, model_do_step
                   "fmus/rabbit_common/rabbit_torques.c"),
    codegen_sources=("fmus/joint_pd/declaration.py",),
    step_size=1e-3,
    lifecycle_inputs={"q_right_hip": 0.1, "qd_left_knee": -0.5},
)
