"""alip_model.fmu: the 3D-ALIP as a hybrid reduced plant (flow (3.10), reset (3.11) every T_s)."""
from __future__ import annotations

import math

import numpy as np

from fmus.alip_ports import COM_HEIGHT, GRAVITY, IMPACT_MODEL, MASS, SLOPES, STATE, STEP_DURATION, UNIT
from fmus.toolchain import Case, FMUDeclaration, Integer, Real, StateField

OUTPUTS = STATE + ("t_in_step", "stance", "impact_count", "p_st_x", "p_st_y", "p_st_z")


def casadi_functions():
    import casadi as ca

    from models import alip_casadi as ac

    x = ca.SX.sym("x", 4)
    dt = ca.SX.sym("dt")
    p = ca.SX.sym("p", 3)  # m, z_H, g
    u = ca.SX.sym("u", 2)
    k = ca.SX.sym("k", 2)
    flow = ca.Function("flow", [x, dt, p], [ca.mtimes(ac.transition(p[0], p[1], p[2], dt), x)],
                       ["x", "dt", "p"], ["x_next"])
    f312 = ca.Function("impact_312", [x, u], [x + ca.mtimes(ac.impact_B_312(), u)], ["x", "u"], ["x_plus"])
    v = ac.alip_velocity(p[0], p[1], k[0], k[1], x)
    B = ac.impact_B_412(p[0], k[0], k[1], *v)
    f412 = ca.Function("impact_412", [x, u, k, p], [x + ca.mtimes(B, u)], ["x", "u", "k", "p"], ["x_plus"])
    return [flow, f312, f412]


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """Random parameters, initial states, step sizes (impacts fall inside communication steps), inputs."""
    cases = []
    for _ in range(n):
        T_s = float(rng.uniform(0.25, 0.45))
        params = {"m": float(rng.uniform(10, 60)), "z_H": float(rng.uniform(0.5, 1.1)), "T_s": T_s,
                  "g": float(rng.uniform(9.0, 10.0)), "impact_model": int(rng.integers(0, 2)),
                  "x_c0": float(rng.uniform(-0.2, 0.2)), "y_c0": float(rng.uniform(-0.2, 0.2)),
                  "L_x0": float(rng.uniform(-15, 15)), "L_y0": float(rng.uniform(-15, 15)),
                  "stance0": int(rng.choice([-1, 1])), "t_in_step0": float(rng.uniform(0.0, 0.99 * T_s))}
        steps = int(rng.integers(1, 5))
        inputs = [{"u_x": float(rng.uniform(-0.4, 0.4)), "u_y": float(rng.uniform(-0.5, 0.5)),
                   "k_x": float(rng.uniform(-0.25, 0.25)), "k_y": float(rng.uniform(-0.25, 0.25))}
                  for _ in range(steps)]
        cases.append(Case(params, inputs, h=float(rng.uniform(0.01, 0.5))))
    return cases


def _is_close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


def reference(case: Case) -> list[dict]:
    """The hybrid run composed from :mod:`models.alip` (transition, impact_B_312/412, apply_impact)."""
    from models import alip

    P = case.params
    p = alip.AlipParams(m=P["m"], z_H=P["z_H"], T_s=P["T_s"], g=P["g"])
    x = np.array([P["x_c0"], P["y_c0"], P["L_x0"], P["L_y0"]], dtype=float)
    stance, n = P["stance0"], 0
    t_first = case.start_time + P["T_s"] - P["t_in_step0"]
    pos = np.zeros(3)
    out = []
    for k, inp in enumerate(case.inputs):
        t = case.start_time + k * case.h
        t_end = t + case.h  # as the FMU computes it: currentCommunicationPoint + communicationStepSize
        while True:
            t_imp = t_first + n * P["T_s"]
            if not (t_imp < t_end or _is_close(t_imp, t_end)):
                break
            x = alip.flow(p, x, max(t_imp - t, 0.0))
            u = np.array([inp["u_x"], inp["u_y"]])
            if P["impact_model"] == 1:
                v_x, v_y = x[3] / (p.m * p.z_H), -x[2] / (p.m * p.z_H)
                v = (v_x, v_y, inp["k_x"] * v_x + inp["k_y"] * v_y)
                B = alip.impact_B_412(p.m, inp["k_x"], inp["k_y"], v)
            else:
                B = alip.impact_B_312()
            x = alip.apply_impact(x, u, B)
            pos = pos + [u[0], u[1], inp["k_x"] * u[0] + inp["k_y"] * u[1]]
            stance, n, t = -stance, n + 1, t_imp
        x = alip.flow(p, x, t_end - t)
        o = {s: float(x[i]) for i, s in enumerate(STATE)}
        o.update(t_in_step=max(0.0, t_end - (t_first + (n - 1) * P["T_s"])), stance=stance, impact_count=n,
                 p_st_x=float(pos[0]), p_st_y=float(pos[1]), p_st_z=float(pos[2]))
        out.append(o)
    return out


FMU = FMUDeclaration(
    name="alip_model",
    description="3D-ALIP hybrid reduced plant: flow (3.10) in closed form, impact (3.11) with (3.12)/(4.12) every T_s",
    variables=[
        MASS, COM_HEIGHT, STEP_DURATION, GRAVITY, IMPACT_MODEL,
        Real("x_c0", "parameter", "initial x_c", "m", start=0.0),
        Real("y_c0", "parameter", "initial y_c", "m", start=0.0),
        Real("L_x0", "parameter", "initial L_x", "kg.m2/s", start=0.0),
        Real("L_y0", "parameter", "initial L_y", "kg.m2/s", start=0.0),
        Integer("stance0", "parameter", "initial stance: +1 left, -1 right", start=1, min=-1, max=1,
                allowed=(-1, 1)),
        Real("t_in_step0", "parameter", "time already spent in the initial step (must be < T_s)", "s",
             start=0.0, min=0.0),
        Real("u_x", "input", "foot placement x for the next impact (stance to next contact)", "m", start=0.0),
        Real("u_y", "input", "foot placement y for the next impact (stance to next contact)", "m", start=0.0),
        *SLOPES,
        *[Real(s, "output", f"ALIP state {s} about the stance contact", UNIT[s]) for s in STATE],
        Real("t_in_step", "output", "time since the last impact", "s"),
        Integer("stance", "output", "current stance: +1 left, -1 right"),
        Integer("impact_count", "output", "number of impacts since initialisation"),
        Real("p_st_x", "output", "stance contact position x (heading frame, starts at 0)", "m"),
        Real("p_st_y", "output", "stance contact position y (heading frame, starts at 0)", "m"),
        Real("p_st_z", "output", "stance contact position z on the slope plane (starts at 0)", "m"),
    ],
    state=[
        StateField("double[4]", "x", "ALIP state [x_c (m), y_c (m), L_x, L_y (kg m^2/s)] at snap.time"),
        StateField("double[3]", "p", "stance contact position (m)"),
        StateField("double", "t_first_impact", "time of the first impact (s)"),
        StateField("int", "n_impacts", "impacts so far"),
        StateField("int", "stance", "+1 left, -1 right"),
    ],
    codegen_sources=("models/alip_casadi.py", "fmus/alip_ports.py"),
    step_size=5e-4,
    lifecycle_inputs={"x_c0": 0.05, "L_y0": 10.0, "L_x0": -2.0, "u_x": 0.1, "u_y": -0.2},
)
