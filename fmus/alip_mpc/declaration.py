"""alip_mpc.fmu: the ALIP-MPC foot-placement controller of Gibson (2023), Cassie form (3.16), Digit form (4.6)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from fmus.alip_ports import STATE, UNIT
from fmus.toolchain import Case, FMUDeclaration, Integer, Real, StateField

N_MAX = 8
ROBOTS = ("cassie", "digit")
SLACK_OUT = ("slack_x_com", "slack_slip_x", "slack_slip_y", "slack_fp_x", "slack_fp_y")
WORK_DOUBLES = 40960   # >= sizeof(AlipMpcWork) / 8 (checked at compile time in model.c)


def casadi_functions():
    from controllers.alip_mpc import preset_function

    return [preset_function("preset")]


# ---- reference --------------------------------------------------------------------------------------------

@lru_cache(maxsize=64)
def _reference_solver(key):
    from controllers.alip_mpc import load_config
    from controllers.alip_mpc_reference import AlipMpcReference
    from models.alip import AlipParams

    robot, N_s, form, impact, period, policy, m, z_H, T_s, W, g, dt, u_x_max, x_com_max = key
    p = load_config(ROBOTS[robot]).p
    p = AlipParams(m=m if m > 0 else p.m, z_H=z_H if z_H > 0 else p.z_H, T_s=T_s if T_s > 0 else p.T_s,
                   W=W if W >= 0 else p.W, g=g if g > 0 else p.g)
    over = dict(p=p, dt=dt, slack_policy=policy)
    if u_x_max > 0:
        over.update(u_x_min=-u_x_max, u_x_max=u_x_max)
    if x_com_max > 0:
        over.update(x_com_min=-x_com_max, x_com_max=x_com_max)
    if N_s > 0:
        over["N_s"] = N_s
    if form >= 0:
        over["form"] = ("cassie", "digit")[form]
    if impact >= 0:
        over["impact_map"] = ("3.12", "4.12")[impact]
    if period >= 0:
        over["terminal_period"] = period
    return AlipMpcReference(load_config(ROBOTS[robot], **over))


def reference_solver(params: dict):
    """The Python reference (:class:`controllers.alip_mpc_reference.AlipMpcReference`) for FMU parameters."""
    P = FMU.start_values("parameter", params)
    key = (int(P["robot"]), int(P["N_s"]), int(P["form"]), int(P["impact_map"]), int(P["terminal_period"]),
           int(P["slack_policy"]), float(P["m"]), float(P["z_H"]), float(P["T_s"]), float(P["W"]), float(P["g"]),
           float(P["dt"]), float(P["u_x_max"]), float(P["x_com_max"]))
    return _reference_solver(key)


def mpc_input(params: dict, inp: dict):
    """:class:`controllers.alip_mpc.MpcInput` from FMU input values (missing ones at their start values); every
    friction coefficient divided by the parameter ``mu_margin`` (the under-approximated mu of (3.20))."""
    from controllers.alip_mpc import MpcInput

    I = FMU.start_values("input", inp)
    margin = float(params.get("mu_margin", 1.0))
    per_step = int(params.get("per_step_terrain", 0))
    if per_step:
        terrain = np.array([[I[f"k_x_{j}"], I[f"k_y_{j}"], I[f"mu_{j}"] / margin] for j in range(N_MAX)])
    else:
        terrain = np.tile([I["k_x"], I["k_y"], I["mu"] / margin], (N_MAX, 1))
    return MpcInput(x=np.array([I[s] for s in STATE]), t_in_step=I["t_in_step"], stance=int(I["stance"]),
                    v_x_des=I["v_x_des"], v_y_des=I["v_y_des"], k_x=I["k_x"], k_y=I["k_y"], mu=I["mu"] / margin,
                    terrain=terrain)


def result_outputs(r, N: int) -> dict:
    out = {"u_x": float(r.u[0]), "u_y": float(r.u[1]), "status": int(r.status), "objective": float(r.objective)}
    for j in range(N_MAX):
        out[f"u_x_{j}"] = float(r.U[j, 0]) if j < N else 0.0
        out[f"u_y_{j}"] = float(r.U[j, 1]) if j < N else 0.0
    mx = r.slacks.max(axis=0) if r.slacks.size else np.zeros(5)
    for k, name in enumerate(SLACK_OUT):
        out[name] = float(mx[k])
    return out


def reference(case: Case) -> list[dict]:
    """Reference outputs after each step. Not compared here: ``iterations`` (solver-specific) and ``objective``
    (with Digit's terminal weight ~1e5 its rounding floor is ~1e-12 absolute, at the toolchain's tolerance);
    ``mpc.fmu_matches_reference`` compares the objective at the issue's 1e-8 relative."""
    ref = reference_solver(case.params)
    out = []
    for inp in case.inputs:
        o = result_outputs(ref.solve(mpc_input(case.params, inp)), ref.cfg.N_s)
        o.pop("objective")
        out.append(o)
    return out


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """Both robots and forms, both impact maps, horizons 1-2, per-step terrain (slopes up to 15 degrees, mu in
    [0.4, 1]), states around the commanded orbit. Short horizons keep the condensed Hessian's condition number
    below ~1e5, so that two correct solvers agree to the toolchain's 1e-12; the full horizons (4 and 8) are
    compared at the issue's tolerances in ``mpc.fmu_matches_reference``."""
    from models import alip
    from models.alip import load_alip_params

    cases = []
    for i in range(n):
        robot = int(rng.integers(0, 2))
        p = load_alip_params(ROBOTS[robot])
        params = {"robot": robot, "N_s": int(rng.integers(1, 3)), "form": int(rng.integers(-1, 2)),
                  "impact_map": int(rng.integers(-1, 2)), "per_step_terrain": int(rng.integers(0, 2)),
                  "slack_policy": int(rng.integers(0, 2))}
        if i % 3 == 1:   # the bound and friction-margin parameters (the R5 and R3/R4 scenarios set them)
            params.update(u_x_max=float(rng.uniform(0.15, 0.5)), x_com_max=float(rng.uniform(0.1, 0.25)),
                          mu_margin=float(rng.uniform(1.0, 1.4)))  # mu / margin > tan 15 deg
        steps = []
        for _ in range(3):
            vx, vy = float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.3, 0.3))
            sigma = int(rng.choice([-1, 1]))
            t_in = float(rng.uniform(0.0, p.T_s))
            Ly, Lx = alip.desired_momenta(p, vx, vy)
            x = alip.transition(p, -(p.T_s - t_in)) @ alip.desired_state(p, sigma, Ly, Lx)
            x = x + rng.normal(0.0, 1.0, 4) * np.array([0.02, 0.02, 2.0, 2.0])
            ang = np.radians(rng.uniform(-15.0, 15.0, size=(N_MAX + 1, 2)))
            mu = rng.uniform(0.4, 1.0, size=N_MAX + 1)
            inp = dict(zip(STATE, map(float, x)))
            inp.update(t_in_step=t_in, stance=sigma, v_x_des=vx, v_y_des=vy, k_x=float(np.tan(ang[0, 0])),
                       k_y=float(np.tan(ang[0, 1])), mu=float(mu[0]))
            for j in range(N_MAX):
                inp[f"k_x_{j}"] = float(np.tan(ang[j + 1, 0]))
                inp[f"k_y_{j}"] = float(np.tan(ang[j + 1, 1]))
                inp[f"mu_{j}"] = float(mu[j + 1])
            steps.append(inp)
        cases.append(Case(params, steps, h=float(rng.choice([0.004, 0.01]))))
    return cases


# ---- interface ----------------------------------------------------------------------------------------

def _variables():
    V = [
        Integer("robot", "parameter", "robot preset: 0 Cassie (form 3.16), 1 Digit (form 4.6); every constant from "
                "models/data/alip_<robot>.toml", start=0, min=0, max=1, allowed=(0, 1)),
        Integer("N_s", "parameter", "robot-step horizon; 0 = the robot's (4)", start=0, min=0, max=N_MAX),
        Real("dt", "parameter", "intra-step sample period of (3.14); must divide T_s (the solution does not depend "
             "on it: two samples per step bound the whole step exactly)", "s", start=0.01, min=1e-4),
        Integer("form", "parameter", "cost: -1 the robot's, 0 Cassie (3.16), 1 Digit (4.6)", start=-1, min=-1,
                max=1, allowed=(-1, 0, 1)),
        Integer("impact_map", "parameter", "impact map: -1 the robot's, 0 (3.12), 1 slope/velocity-aware (4.12)",
                start=-1, min=-1, max=1, allowed=(-1, 0, 1)),
        Integer("terminal_period", "parameter", "period of the DARE terminal cost (4.9)-(4.11): -1 the robot's, "
                "0 N_s, 1..8", start=-1, min=-1, max=N_MAX),
        Integer("slack_policy", "parameter", "0: hard problem first, slacks (4.13) only if infeasible; 1: always "
                "the slack problem (thesis-literal)", start=0, min=0, max=1, allowed=(0, 1)),
        Integer("warm_start", "parameter", "1: start the active-set solver from the last step's active set",
                start=1, min=0, max=1, allowed=(0, 1)),
        Integer("max_iter", "parameter", "active-set iterations per QP before falling back", start=200, min=1,
                max=10000),
        Integer("per_step_terrain", "parameter", "1: horizon terrain from k_x_j, k_y_j, mu_j; 0: the current k_x, "
                "k_y, mu for every step", start=0, min=0, max=1, allowed=(0, 1)),
        Real("m", "parameter", "total mass; 0 = the robot's", "kg", start=0.0, min=0.0),
        Real("z_H", "parameter", "CoM height above the ground plane (3.7); 0 = the robot's", "m", start=0.0, min=0.0),
        Real("T_s", "parameter", "step duration; 0 = the robot's", "s", start=0.0, min=0.0),
        Real("W", "parameter", "step width (3.21); -1 = the robot's", "m", start=-1.0, min=-1.0),
        Real("g", "parameter", "gravitational acceleration; 0 = the robot's", "m/s2", start=0.0, min=0.0),
    ]
    V += [Real(s, "input", f"measured ALIP state {s} about the stance contact", UNIT[s], start=0.0) for s in STATE]
    V += [
        Real("t_in_step", "input", "time since the last impact (prediction (3.13) over max(T_s - t_in_step, 0))",
             "s", start=0.0, min=0.0),
        Integer("stance", "input", "current stance: +1 left, -1 right", start=1, min=-1, max=1, allowed=(-1, 1)),
        Real("k_x", "input", "current ground slope tan(alpha_x)", "1", start=0.0),
        Real("k_y", "input", "current ground slope tan(alpha_y)", "1", start=0.0),
        Real("mu", "input", "current friction coefficient (must exceed |k_x|, |k_y|)", "1", start=0.6, min=0.0),
        Real("v_x_des", "input", "commanded average forward velocity", "m/s", start=0.0),
        Real("v_y_des", "input", "commanded average lateral velocity", "m/s", start=0.0),
    ]
    for q, doc in (("k_x", "ground slope tan(alpha_x)"), ("k_y", "ground slope tan(alpha_y)"),
                   ("mu", "friction coefficient")):
        for j in range(N_MAX):
            V.append(Real(f"{q}_{j}", "input", f"{doc} of horizon step {j} (where u_{j} lands; per_step_terrain = 1)",
                          "1", start=0.6 if q == "mu" else 0.0, **({"min": 0.0} if q == "mu" else {})))
    V += [
        Real("u_x", "output", "foot placement x: stance contact to next contact (first move of the horizon)", "m"),
        Real("u_y", "output", "foot placement y: stance contact to next contact", "m"),
        Integer("status", "output", "0 solved, 1 solved with a slack active, 2 infeasible and fell back"),
        Integer("iterations", "output", "active-set iterations (both phases)"),
        Real("objective", "output", "cost (3.16)/(4.6) at the solution, incl. slack penalties and constants", "1"),
    ]
    V += [Real(name, "output", f"largest {name[6:]} slack (4.13) over the horizon", "m") for name in SLACK_OUT]
    V += [Real(f"u_{a}_{j}", "output", f"predicted foot placement {a} at impact {j} (0 beyond N_s)", "m")
          for j in range(N_MAX) for a in ("x", "y")]
    V.append(Integer("solves", "output", "MPC solves since initialisation: one per distinct set of inputs (reading "
                     "the outputs again, or a doStep with unchanged inputs, reuses the last solve)"))
    V += [  # declared last: the earlier variables keep their value references
        Real("u_x_max", "parameter", "sagittal foot-placement bound: -u_x_max <= u_x <= u_x_max; 0 = the robot's",
             "m", start=0.0, min=0.0),
        Real("x_com_max", "parameter", "mechanical bound -x_com_max <= x_c <= x_com_max; 0 = the robot's", "m",
             start=0.0, min=0.0),
        Real("mu_margin", "parameter", "the slip bounds (3.20) use mu / mu_margin for every friction input (an "
             "under-approximated mu, Sect. 3.3.2); 1 = the thesis's literal (3.20)", "1", start=1.0, min=1.0)]
    return V


FMU = FMUDeclaration(
    name="alip_mpc",
    description="ALIP-MPC foot placement (Gibson 2023, (3.16)/(4.6)): condensed QP, Goldfarb-Idnani active set",
    variables=_variables(),
    state=[StateField(f"double[{WORK_DOUBLES}]", "work", "AlipMpcWork (alip_mpc_core.h): constants, problem, solver"),
           StateField("int[56]", "warm_hard", "active set of the hard problem committed at the last doStep"),
           StateField("int", "n_warm_hard", "its size"),
           StateField("int", "warm_hard_optimal", "1: warm_hard is an optimal active set, 0: an infeasibility proof"),
           StateField("int[56]", "warm_soft", "active set of the slack problem committed at the last doStep"),
           StateField("int", "n_warm_soft", "its size"),
           StateField("int[56]", "pending_hard", "active set of the last solve (committed by doStep)"),
           StateField("int", "n_pending_hard", "its size"),
           StateField("int", "pending_hard_optimal", "1: pending_hard is an optimal active set"),
           StateField("int[56]", "pending_soft", "active set of the last solve (committed by doStep)"),
           StateField("int", "n_pending_soft", "its size"),
           StateField("double[35]", "solved_input", "inputs of the last solve (ALIP_MPC_IN_LEN, the cache key)"),
           StateField("int", "solved", "1: the outputs hold the solve of solved_input")],
    extra_sources=("alip_mpc_core.c", "fmus/qp/dense_qp.c"),
    codegen_sources=("controllers/alip_mpc.py", "models/data/alip_cassie.toml", "models/data/alip_digit.toml",
                     "fmus/alip_ports.py"),
    step_size=4e-3,
    lifecycle_inputs={"x_c": 0.03, "y_c": -0.1, "L_x": 3.0, "L_y": 8.0, "t_in_step": 0.1, "v_x_des": 0.3},
)
