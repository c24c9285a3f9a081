"""Closed loop ``alip_mpc.fmu`` -> ``alip_model.fmu`` (the 3D-ALIP as a hybrid reduced plant), through fmpy.

Every communication step ``dt``: read the plant (state, time in step, stance, impact count), give the MPC the
terrain of each horizon step by absolute step index (``terrain(k, t)`` may change with time: that is how a
friction drop ahead is announced, thesis Fig. 3.5), solve, hand the foot placement to the plant, step both.
The plant latches the foot placement of the communication step in which its impact happens.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from models import alip
from models.alip import load_alip_params

from controllers.alip_mpc import N_MAX, MpcInput
from fmus.alip_mpc_fmu import MpcFmu, fmu_params


@dataclass
class ClosedLoopLog:
    """Samples after each communication step, and per-step extremes of the CoM offsets."""

    t: list = field(default_factory=list)
    status: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    u: list = field(default_factory=list)
    steps: dict = field(default_factory=dict)   # step index -> {"x": [x_c samples], "y": [y_c samples]}
    slack: list = field(default_factory=list)
    inputs: list = field(default_factory=list)  # the MpcInput of every solve (benchmarks replay them)


def run_closed_loop(robot: str, N_s: int, n_steps: int, terrain: Callable[[int, float], tuple],
                    command: Callable[[float], tuple], dt: float = 0.01, mpc_params: dict | None = None,
                    plant_impact: int = 0, x0=None) -> ClosedLoopLog:
    """Run the loop for ``n_steps`` robot steps.

    Parameters
    ----------
    terrain : callable (step index k, time t) -> (k_x, k_y, mu)
        The ground of step ``k`` (step 0 is the initial stance) as known to the controller at time ``t``.
    command : callable t -> (v_x_des, v_y_des)
    dt : float
        Communication step (s); must divide ``T_s``.
    plant_impact : int
        alip_model ``impact_model`` (0: (3.12), 1: (4.12) with the landing step's slope).
    """
    from fmus import build
    from fmus.toolchain import harness

    p = load_alip_params(robot)
    n_per_step = int(round(p.T_s / dt))
    params = fmu_params(robot, N_s=N_s, **(mpc_params or {}))
    mpc = MpcFmu(params, N_s, h=dt, instance_name=f"mpc_{N_s}")
    plant_decl = build.load_declaration("alip_model")
    plant = harness.FmpySession(build.ensure_built("alip_model"), plant_decl, instance_name="alip_plant")
    v0 = command(0.0)
    L_y, L_x = alip.desired_momenta(p, *v0)
    xs = alip.transition(p, -p.T_s) @ alip.desired_state(p, 1, L_y, L_x) if x0 is None else np.asarray(x0)
    log = ClosedLoopLog()
    try:
        plant.start({"m": p.m, "z_H": p.z_H, "T_s": p.T_s, "g": p.g, "impact_model": plant_impact, "stance0": 1,
                     "x_c0": xs[0], "y_c0": xs[1], "L_x0": xs[2], "L_y0": xs[3], "t_in_step0": 0.0})
        names = ["x_c", "y_c", "L_x", "L_y", "t_in_step", "stance", "impact_count"]
        y = plant.get(names)
        for n in range(n_steps * n_per_step):
            t = n * dt
            k = int(y["impact_count"])
            rows = np.array([terrain(k + 1 + j, t) for j in range(N_MAX)], dtype=float)
            cur = terrain(k, t)
            vx, vy = command(t)
            x = np.array([y["x_c"], y["y_c"], y["L_x"], y["L_y"]])
            inp = MpcInput(x=x, t_in_step=y["t_in_step"], stance=int(y["stance"]), v_x_des=vx, v_y_des=vy,
                           k_x=cur[0], k_y=cur[1], mu=cur[2], terrain=rows)
            r = mpc.solve(inp)
            log.inputs.append(inp)
            log.t.append(t)
            log.status.append(r.status)
            log.iterations.append(r.iterations)
            log.u.append(r.u)
            log.slack.append(float(r.slacks.max()))
            plant.set({"u_x": r.u[0], "u_y": r.u[1], "k_x": rows[0][0], "k_y": rows[0][1]})
            plant.call(plant.fmu.doStep, t, dt)
            y_new = plant.get(names)
            k_new = int(y_new["impact_count"])
            rec = log.steps.setdefault(k, {"x": [], "y": []})
            if k_new != k:
                # impact at the end of this communication step: the pre-impact state is the flow over the
                # remaining time of the step, in the old stance's coordinates
                pre = alip.flow(p, x, max(p.T_s - y["t_in_step"], 0.0))
                rec["x"].append(pre[0])
                rec["y"].append(pre[1])
            else:
                rec["x"].append(y_new["x_c"])
                rec["y"].append(y_new["y_c"])
            if k_new != k or n == 0:
                nxt = log.steps.setdefault(k_new, {"x": [], "y": []})
                nxt["x"].append(y_new["x_c"])     # post-impact (or initial) state of the new step
                nxt["y"].append(y_new["y_c"])
            y = y_new
    finally:
        mpc.close()
        plant.close()
    return log


def bound_violations(log: ClosedLoopLog, robot: str, terrain: Callable[[int, float], tuple], t_truth: float,
                     x_com=(-0.15, 0.15), steps=None) -> dict:
    """Worst violation (m) of the slip bounds (3.20) of each step's true ground (``terrain(k, t_truth)``) and of
    the mechanical bound on x_c, over the recorded samples of the steps ``steps`` (all when None)."""
    p = load_alip_params(robot)
    worst_slip, worst_mech, where = 0.0, 0.0, None
    for k, rec in sorted(log.steps.items()):
        if k == 0 or (steps is not None and k not in steps):
            continue
        kx, ky, mu = terrain(k, t_truth)
        lx, hx = alip.slip_bounds(mu, kx, p.z_H)
        ly, hy = alip.slip_bounds(mu, ky, p.z_H)
        xs, ys = np.array(rec["x"]), np.array(rec["y"])
        v = max(float(np.max(xs - hx)), float(np.max(lx - xs)), float(np.max(ys - hy)), float(np.max(ly - ys)), 0.0)
        vm = max(float(np.max(xs - x_com[1])), float(np.max(x_com[0] - xs)), 0.0)
        if v > worst_slip:
            worst_slip, where = v, k
        worst_mech = max(worst_mech, vm)
    return {"slip": worst_slip, "slip_step": where, "mech": worst_mech}
