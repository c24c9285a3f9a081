"""alip_1step.fmu: the one-step-ahead deadbeat ALIP foot-placement controller [8] (the thesis's ALIP-1step)."""
from __future__ import annotations

import inspect

import numpy as np

from fmus.alip_ports import COM_HEIGHT, GRAVITY, MASS, STATE, STEP_DURATION, UNIT
from fmus.toolchain import Case, FMUDeclaration, Integer, Real



def casadi_functions():
    from controllers.alip_1step import foot_placement_function

    return [foot_placement_function("foot_placement")]


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """Random robots, states, phases, stances, commands; half the cases on flat ground (k = 0)."""
    cases = []
    for i in range(n):
        T_s = float(rng.uniform(0.25, 0.45))
        params = {"m": float(rng.uniform(10, 60)), "z_H": float(rng.uniform(0.5, 1.1)), "T_s": T_s,
                  "W": float(rng.uniform(0.0, 0.35)), "g": float(rng.uniform(9.0, 10.0))}
        sloped = i % 2 == 1
        inp = {"x_c": float(rng.uniform(-0.2, 0.2)), "y_c": float(rng.uniform(-0.2, 0.2)),
               "L_x": float(rng.uniform(-15, 15)), "L_y": float(rng.uniform(-15, 15)),
               "t_in_step": float(rng.uniform(0.0, T_s)), "stance": int(rng.choice([-1, 1])),
               "k_x": float(rng.uniform(-0.25, 0.25)) if sloped else 0.0,
               "k_y": float(rng.uniform(-0.25, 0.25)) if sloped else 0.0,
               "mu": float(rng.uniform(0.2, 1.2)),
               "v_x_des": float(rng.uniform(-1.0, 1.5)), "v_y_des": float(rng.uniform(-0.6, 0.6))}
        cases.append(Case(params, [inp], h=float(rng.uniform(1e-3, 0.02))))
    return cases


def reference_u(P: dict, inp: dict) -> np.ndarray:
    """Reference foot placement from :mod:`models.alip`.

    On flat ground (or when ``models.alip.one_step_foot_placement`` takes the slope) it is that function. On a
    slope with a flat-only reference, the same deadbeat condition is composed from models.alip's maps:
    ``L(next step end) = C exp(A T_s) (x^- + B412(k, v(x^-)) u) = L^des``, solved with numpy.
    """
    from models import alip

    p = alip.AlipParams(m=P["m"], z_H=P["z_H"], T_s=P["T_s"], W=P["W"], g=P["g"])
    x = np.array([inp[s] for s in STATE])
    t_r = max(P["T_s"] - inp["t_in_step"], 0.0)
    k_x, k_y = inp["k_x"], inp["k_y"]
    takes_slope = "k_x" in inspect.signature(alip.one_step_foot_placement).parameters
    if takes_slope:
        return alip.one_step_foot_placement(p, x, t_r, inp["stance"], inp["v_x_des"], inp["v_y_des"],
                                            k_x=k_x, k_y=k_y)
    if k_x == 0.0 and k_y == 0.0:
        return alip.one_step_foot_placement(p, x, t_r, inp["stance"], inp["v_x_des"], inp["v_y_des"])
    xm = alip.predict_end_of_step(p, x, t_r)
    L_y_des, L_x_off = alip.desired_momenta(p, inp["v_x_des"], inp["v_y_des"])
    target = alip.desired_state(p, -inp["stance"], L_y_des, L_x_off)
    v_x, v_y = xm[3] / (p.m * p.z_H), -xm[2] / (p.m * p.z_H)
    B = alip.impact_B_412(p.m, k_x, k_y, (v_x, v_y, k_x * v_x + k_y * v_y))
    M = alip.transition(p, p.T_s)[2:4, :]
    return np.linalg.solve(M @ B, target[2:4] - M @ xm)


def step_outputs(P: dict, x: dict) -> dict:
    """The outputs for parameters ``P`` and inputs ``x`` (stateless: nothing else matters)."""
    u = reference_u(P, x)
    return {"u_x": float(u[0]), "u_y": float(u[1]), "status": 0, "iterations": 0}


FMU = FMUDeclaration(
    name="alip_1step",
    description="ALIP-1step: one-step-ahead deadbeat foot placement of the 3D-ALIP [8] (thesis baseline)",
    variables=[
        MASS, COM_HEIGHT, STEP_DURATION,
        Real("W", "parameter", "step width of the periodic gait (3.21)", "m", start=0.27, min=0.0),
        GRAVITY,
        *[Real(s, "input", f"measured ALIP state {s} about the stance contact", UNIT[s], start=0.0)
          for s in STATE],
        Real("t_in_step", "input", "time since the last impact (prediction horizon T_s - t_in_step, clipped at 0)",
             "s", start=0.0, min=0.0),
        Integer("stance", "input", "current stance: +1 left, -1 right", start=1, min=-1, max=1, allowed=(-1, 1)),
        Real("k_x", "input", "ground slope tan(alpha_x); 0 for the thesis baseline", "1", start=0.0),
        Real("k_y", "input", "ground slope tan(alpha_y); 0 for the thesis baseline", "1", start=0.0),
        Real("mu", "input", "friction coefficient (not used by ALIP-1step; port of the ALIP family)", "1",
             start=1.0, min=0.0),
        Real("v_x_des", "input", "commanded average forward velocity", "m/s", start=0.0),
        Real("v_y_des", "input", "commanded average lateral velocity", "m/s", start=0.0),
        Real("u_x", "output", "foot placement x: stance contact to next contact", "m"),
        Real("u_y", "output", "foot placement y: stance contact to next contact", "m"),
        Integer("status", "output", "0 solved (always: closed form), 1 slack active, 2 infeasible/fallback"),
        Integer("iterations", "output", "solver iterations (0: closed form)"),
    ],
    extra_sources=("fmus/fmi2/stateless_model.c",),  # model_exit_initialization, model_do_step
    codegen_sources=("models/alip_casadi.py", "controllers/alip_1step.py", "fmus/alip_ports.py"),
    step_size=4e-3,
    lifecycle_inputs={"x_c": 0.05, "L_y": 10.0, "L_x": -2.0, "t_in_step": 0.1, "v_x_des": 0.5},
)
