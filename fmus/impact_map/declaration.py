"""impact_map.fmu: the ALIP impact map (3.11) with (3.12) or the slope-aware (4.12), as a stateless FMU."""
from __future__ import annotations

import numpy as np

from fmus.alip_ports import IMPACT_MODEL, MASS, SLOPES, STATE, UNIT
from fmus.toolchain import Case, FMUDeclaration, Real

INPUTS = STATE + ("u_x", "u_y", "k_x", "k_y", "v_x_eos", "v_y_eos", "v_z_eos")


def casadi_functions():
    import casadi as ca

    from models import alip_casadi as ac

    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    k = ca.SX.sym("k", 2)
    v = ca.SX.sym("v_eos", 3)
    m = ca.SX.sym("m")
    f312 = ca.Function("impact_312", [x, u], [x + ca.mtimes(ac.impact_B_312(), u)], ["x", "u"], ["x_plus"])
    B = ac.impact_B_412(m, k[0], k[1], v[0], v[1], v[2])
    f412 = ca.Function("impact_412", [x, u, k, v, m], [x + ca.mtimes(B, u)], ["x", "u", "k", "v_eos", "m"],
                       ["x_plus"])
    return [f312, f412]


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    cases = []
    for _ in range(n):
        params = {"m": float(rng.uniform(5.0, 80.0)), "impact_model": int(rng.integers(0, 2))}
        inp = {"x_c": rng.uniform(-0.3, 0.3), "y_c": rng.uniform(-0.3, 0.3), "L_x": rng.uniform(-30, 30),
               "L_y": rng.uniform(-30, 30), "u_x": rng.uniform(-0.5, 0.5), "u_y": rng.uniform(-0.6, 0.6),
               "k_x": rng.uniform(-0.4, 0.4), "k_y": rng.uniform(-0.4, 0.4), "v_x_eos": rng.uniform(-2, 2),
               "v_y_eos": rng.uniform(-1, 1), "v_z_eos": rng.uniform(-0.5, 0.5)}
        cases.append(Case(params, [{k: float(v) for k, v in inp.items()}], h=float(rng.uniform(1e-3, 0.1))))
    return cases


def step_outputs(P: dict, x: dict) -> dict:
    """The outputs for parameters ``P`` and inputs ``x`` (stateless: nothing else matters)."""
    from models import alip

    u = [x["u_x"], x["u_y"]]
    if P["impact_model"] == 1:
        B = alip.impact_B_412(P["m"], x["k_x"], x["k_y"], (x["v_x_eos"], x["v_y_eos"], x["v_z_eos"]))
    else:
        B = alip.impact_B_312()
    xp = alip.apply_impact([x[s] for s in STATE], u, B)
    return {f"{s}_plus": float(xp[i]) for i, s in enumerate(STATE)}


FMU = FMUDeclaration(
    name="impact_map",
    description="ALIP impact map x+ = x- + B u with B from (3.12) or the slope-aware (4.12)",
    variables=[
        MASS, IMPACT_MODEL,
        *[Real(s, "input", f"pre-impact {s} about the old contact", UNIT[s], start=0.0) for s in STATE],
        Real("u_x", "input", "foot placement, old contact to new contact, x (heading frame)", "m", start=0.0),
        Real("u_y", "input", "foot placement, old contact to new contact, y (heading frame)", "m", start=0.0),
        *SLOPES,
        Real("v_x_eos", "input", "CoM velocity x at the end of the step", "m/s", start=0.0),
        Real("v_y_eos", "input", "CoM velocity y at the end of the step", "m/s", start=0.0),
        Real("v_z_eos", "input", "CoM velocity z at the end of the step", "m/s", start=0.0),
        *[Real(f"{s}_plus", "output", f"post-impact {s} about the new contact", UNIT[s]) for s in STATE],
    ],
    extra_sources=("fmus/fmi2/stateless_model.c",),  # model_exit_initialization, model_do_step
    codegen_sources=("models/alip_casadi.py", "fmus/alip_ports.py"),
    step_size=1e-3,
)
