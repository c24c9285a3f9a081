"""Closed-loop Cassie (and Digit) walks in Python: the plant (``plant.Plant``), the walking law of
``controllers/walking.py`` and the ALIP-MPC (``alip_mpc.fmu`` through fmpy, the robot's variant), each at its own
rate. Used by the walking checks and for
iterating on the law; the co-simulation of the three FMUs is the bundled scenario's job.

Loop (Gauss-Seidel in the order plant -> walking -> MPC): every control period the walking law reads the
measured state and the contact modes, manages the step and returns the torques, which are held over the period;
every ``mpc_every`` control periods the MPC reads the walking law's ALIP state, stance and time in step and its
foot placement is used from the next control call on. Falls (pelvis height above the stance point, pelvis tilt)
stop the run; the time is reported.
"""
from __future__ import annotations

import math
import time

import numpy as np


def walk(duration: float = 3.0, v_x_des: float = 0.5, v_y_des: float = 0.0, turn_rate: float = 0.0,
         control_dt: float = 1e-3, mpc_every: int = 4, mu: float = 1.0, N_s: int = 4, wall_limit: float = math.inf,
         settle_s: float = 3.0, ramp_s: float = 0.0, record: bool = False, k_x: float = 0.0,
         k_y: float = 0.0, controller=None, robot: str = "cassie") -> dict:
    """Walk Cassie from its static standing equilibrium on the plane ``z = k_x x + k_y y``
    (``controllers.standing.cassie_standing_on_plane``, the bundled scenarios' start; flat by default; the law and
    the MPC are told the slopes); returns the measured quantities. The velocity command rises linearly
    from 0 over ``ramp_s`` (0: a step to the command at t = 0). ``controller``: the walking law (default
    ``walking_controller(robot)``, the data file's law). ``robot = "digit"``: Digit from its flat standing start
    (``models/data/walking_digit_standing.toml``, :func:`digit_standing_start`; slopes not supported here)."""
    import plant
    from controllers.alip_mpc import MpcInput
    from controllers.standing import cassie_standing_on_plane
    from controllers.walking import OUTPUT_NAMES, euler_zyx, quat_matrix, rot_z, walking_controller
    from fmus.alip_mpc_fmu import MpcFmu, fmu_params

    if robot == "cassie":
        p, eq = cassie_standing_on_plane(k_x, k_y, mu)
        q0, tau0 = eq.q.copy(), eq.tau
    else:
        p, q0, tau0 = digit_standing_start(k_x, k_y, mu)
    ctl = controller if controller is not None else walking_controller(robot)
    cfg = ctl.cfg
    p.set_torques(tau0)
    p.set_state(q0, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    p.core.clear_event_log()
    ctl.start(0.0, q0, stance=1, k_x=k_x, k_y=k_y)
    mpc = MpcFmu(fmu_params(robot, N_s=N_s), N_s, h=control_dt * mpc_every)
    iquat = p.core.coordinate_names.index("qw")
    ix, iy, iz = (p.core.coordinate_names.index(c) for c in "xyz")

    def mpc_solve(out):
        ramp = min(p.t / ramp_s, 1.0) if ramp_s > 0 else 1.0
        r = mpc.solve(MpcInput(x=out.alip, t_in_step=out.t_in_step, stance=out.stance, v_x_des=ramp * v_x_des,
                               v_y_des=ramp * v_y_des, k_x=k_x, k_y=k_y, mu=mu,
                               terrain=np.tile([k_x, k_y, mu], (N_s, 1))))
        return r

    u_fp = np.zeros(2)
    first = True
    n = 0
    rec = {k: [] for k in ("t", "stance", "t_in_step", "alip", "errors", "ik_residual", "ik_converged", "v", "u_fp",
                           "status",
                           "tau", "z", "stance_points_down", "q", "com", "p_st", "yaw", "u", "step_ended",
                           "contact_forces", "contact_positions")}
    fell_at, fall_reason, integrator_error = None, None, None
    statuses = []
    t_wall = time.perf_counter()
    try:
        while p.t < duration - 1e-12 and time.perf_counter() - t_wall < wall_limit:
            q, u = p.q, p.u
            modes = p.modes()
            out = ctl.step(p.t, q, u, {c: m != "free" for c, m in modes.items()}, u_fp, k_x, k_y, turn_rate)
            if first or n % mpc_every == 0:
                r = mpc_solve(out)
                statuses.append(r.status)
                u_fp = np.asarray(r.u, float)
                if first:  # the first torques already use the MPC's first foot placement
                    out = ctl.step(p.t, q, u, {c: m != "free" for c, m in modes.items()}, u_fp, k_x, k_y,
                                   turn_rate)
                    first = False
            R = quat_matrix(q[iquat:iquat + 4])
            _, pitch, roll = euler_zyx(R)
            v = rot_z(ctl.heading(q)).T @ p.com_velocity()
            p_st = ctl.stance_point(q, out.stance, k_x, k_y)
            z_rel = q[iz] - p_st[2] - k_x * (q[ix] - p_st[0]) - k_y * (q[iy] - p_st[1])  # above the plane
            rec["t"].append(p.t), rec["stance"].append(out.stance), rec["t_in_step"].append(out.t_in_step)
            rec["alip"].append(out.alip), rec["errors"].append(out.errors), rec["ik_residual"].append(out.ik_residual)
            rec["ik_converged"].append(out.ik_converged)
            rec["v"].append(v), rec["u_fp"].append(u_fp.copy()), rec["status"].append(statuses[-1])
            rec["tau"].append(out.tau), rec["z"].append(z_rel), rec["yaw"].append(ctl.heading(q))
            rec["q"].append(q.copy()), rec["com"].append(p.com()), rec["p_st"].append(p_st)
            rec["stance_points_down"].append(sum(modes[c] != "free" for c in ctl.contact_names(out.stance)))
            rec["u"].append(u.copy()), rec["step_ended"].append(out.step_ended)
            if z_rel < cfg.pelvis_height_min or max(abs(pitch), abs(roll)) > cfg.tilt_max:
                fell_at = p.t
                fall_reason = (f"pelvis {z_rel:.3f} m above the stance point" if z_rel < cfg.pelvis_height_min
                               else f"pelvis tilt pitch {pitch:.3f} roll {roll:.3f} rad")
                break
            p.set_torques(out.tau)
            if record:  # the contact forces under these torques (world, on the robot) and the sphere centres
                forces = p.contact_forces()
                rec["contact_forces"].append([forces[c] for c in p.contact_names])
                rec["contact_positions"].append([p.contact_position(c, q) for c in p.contact_names])
            p.advance(p.t + control_dt)
            n += 1
    except plant.IntegratorError as exc:  # reported, the run stops with its results
        integrator_error = f"{exc}"
    finally:
        mpc.close()
    wall = time.perf_counter() - t_wall
    t = np.array(rec["t"])
    V = np.array(rec["v"]) if rec["v"] else np.zeros((0, 3))
    E = np.array(rec["errors"]) if rec["errors"] else np.zeros((0, cfg.n_outputs))
    late = t >= settle_s
    yaw = np.unwrap(np.array(rec["yaw"])) if rec["yaw"] else np.zeros(0)
    kinds = [e.kind for e in p.event_log]
    res = np.array(rec["ik_residual"]) if rec["ik_residual"] else np.zeros(0)
    out = {
        "simulated_s": float(p.t), "wall_s": wall, "fell_at_s": fell_at, "fall_reason": fall_reason,
        "integrator_error": integrator_error, "steps": ctl.steps, "guard_steps": ctl.guard_steps,
        "v_x_des": v_x_des, "v_y_des": v_y_des,
        "mean_velocity_error_after_settle": (float(np.linalg.norm(V[late, :2].mean(axis=0) - [v_x_des, v_y_des]))
                                             if late.any() else None),
        "mean_velocity_after_settle": V[late, :2].mean(axis=0).tolist() if late.any() else None,
        "mean_velocity_all": V[:, :2].mean(axis=0).tolist() if len(V) else None,
        "yaw_rate_after_settle": float(np.polyfit(t[late], yaw[late], 1)[0]) if late.sum() > 1 else None,
        "rms_tracking_errors": dict(zip(OUTPUT_NAMES + ("swing_foot_roll",),
                                        np.sqrt((E ** 2).mean(axis=0)).round(5).tolist())) if len(E) else {},
        "ik_residual_max": float(res.max()) if len(res) else None,
        "ik_residual_median": float(np.median(res)) if len(res) else None,
        "ik_not_converged": int(len(res) - sum(rec["ik_converged"])),
        "mpc_status_counts": {s: statuses.count(s) for s in sorted(set(statuses))},
        "impacts": p.impact_count, "zeno_events": kinds.count("zeno"), "liftoff_events": kinds.count("liftoff"),
        "slip_events": kinds.count("stick_to_slip"), "events": {k: kinds.count(k) for k in sorted(set(kinds))},
    }
    if record:
        out["record"] = {k: np.array(v) for k, v in rec.items()}
        out["record"]["contact_names"] = list(p.contact_names)
        out["event_log"] = [(e.t, e.kind, getattr(e, "contact", None)) for e in p.event_log]
    return out


def digit_standing_start(k_x: float = 0.0, k_y: float = 0.0, mu: float = 0.6):
    """(plant, q, tau) of Digit's flat standing start: the static equilibrium of
    ``models/data/walking_digit_standing.toml [flat]`` (experiments/digit_standing.py) on flat ground of friction
    ``mu`` (Table 4.1: 0.6), with its actuator torques."""
    import plant
    from controllers.walking_digit_data import load_digit_standing

    if k_x or k_y:
        raise ValueError(f"digit_standing_start: only the flat start is wired here, got k_x={k_x}, k_y={k_y}")
    st = load_digit_standing("flat")
    p = plant.Plant("digit", terrain={"kind": "flat", "mu": mu})
    q = np.array([st.q[n] for n in p.core.coordinate_names])
    return p, q, np.array([st.tau[n] for n in p.actuated_joints])
