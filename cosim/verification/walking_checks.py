"""Walking checks of the 3D robots on the full-order plant (thesis Sect. 3.4-3.5): the three FMUs of the bundled
scenarios (plant, walking controller, ALIP-MPC) co-simulated by the master."""
from __future__ import annotations

import numpy as np

from .registry import check, count

#: (default, --full) walk lengths of the flat walking checks, s: issue 19 allows a default of at least 10 s
#: (30 steps) while the plant is slow (0.012-0.07 sim s per wall s with the three FMUs, by machine load,
#: docs/walking.md); the full length is the issue's 20 s.
FLAT_WALK_SECONDS = (10.0, 20.0)
SETTLE_S = 2.5   # s left out of the velocity and yaw-rate errors: the 1.5 s command ramp and one more second
#: largest error of the mean yaw rate after SETTLE_S in the turning walk (rad/s): 10 % of its 0.3 rad/s command
#: (a project bar; the issue gives none). Without the law's heading feedback the walk measured 0.377 rad/s.
TURN_RATE_BAR = 0.03


def heading_of(r) -> np.ndarray:
    """The pelvis yaw (Z-Y-X) over a run's logged plant quaternion, unwrapped."""
    w, x, y, z = (np.asarray(r[f"plant.q_q{c}"]) for c in "wxyz")
    return np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def flat_walk(scenario: str, duration: float) -> dict:
    """Run the bundled ``scenario`` for ``duration`` s; the measured quantities. Velocities are the CoM's in the
    heading frame (pelvis yaw, as the commands are); the yaw rate is the net heading change after SETTLE_S over
    that time (the mean rate; a least-squares slope weights the slip events' excursions, docs/walking.md)."""
    import cosim

    r = cosim.run(scenario, out=False, plots=False, set={"scenario.stop_time": duration})
    m = r.metrics
    t = np.asarray(r.time)
    psi = heading_of(r)
    vwx, vwy = np.asarray(r["plant.com_vx"]), np.asarray(r["plant.com_vy"])
    vx, vy = np.cos(psi) * vwx + np.sin(psi) * vwy, -np.sin(psi) * vwx + np.cos(psi) * vwy
    vdx, vdy = np.asarray(r["controller.v_x_des"]), np.asarray(r["controller.v_y_des"])
    late = t >= SETTLE_S
    ok = late.sum() > 1
    err = float(np.hypot(vx[late].mean() - vdx[late].mean(), vy[late].mean() - vdy[late].mean())) if ok \
        else float("inf")
    yaw_rate = float((psi[late][-1] - psi[late][0]) / (t[late][-1] - t[late][0])) if ok else None
    status = np.asarray(r["controller.status"])
    res = np.asarray(r["walking.ik_residual"])
    return {"scenario": scenario, "duration_s": duration, "simulated_s": float(t[-1]), "fell": bool(m["fell"]),
            "fell_time": m["fell_time"], "stop_reason": m["stop_reason"],
            "steps": int(np.asarray(r["walking.steps"])[-1]),
            "guard_steps": int(np.asarray(r["walking.guard_steps"])[-1]),
            "mean_velocity_after_settle": [float(vx[late].mean()), float(vy[late].mean())] if ok else None,
            "mean_velocity_error_m_s": err, "yaw_rate_after_settle_rad_s": yaw_rate,
            "impacts": m["impacts"], "slip_events": m["slip_events"],
            "worst_friction_ratio_over_mu": m["worst_friction_ratio_over_mu"],
            "mpc_status_nonzero_samples": int(np.count_nonzero(status)), "ik_residual_max": float(res.max()),
            "wall_s": m["wall_time"], "real_time_factor": m["real_time_factor"]}


def _walked(d: dict, duration: float) -> bool:
    return not d["fell"] and d["simulated_s"] >= duration - 1e-9


@check("walking.cassie.flat_forward", tolerance=0.1, unit="m/s", slow=True, equations=("(3.22)", "(3.23)"))
def cassie_flat_forward():
    """Cassie walks 0.5 m/s forward on flat ground (mu = 1) in the bundled scenario cassie_walk_flat: plant_cassie,
    walking_cassie (virtual constraints (3.22)/(3.23), IK, joint PD, 1 kHz) and alip_mpc (3.16) (N_s = 4, 250 Hz)
    FMUs co-simulated by the master from the static standing equilibrium, command ramped over 1.5 s. Value: the
    mean velocity error after 2.5 s (|mean v_xy - v_des|, heading frame, m/s); a fall or a shortened run fails
    the check. Length 10 s by default (33 steps measured), 20 s with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat", duration)
    return (d["mean_velocity_error_m_s"] if _walked(d, duration) else float("inf")), d


@check("walking.cassie.flat_lateral", tolerance=0.1, unit="m/s", slow=True, equations=("(3.21)", "(3.22)", "(3.23)"))
def cassie_flat_lateral():
    """Cassie walks sideways at 0.3 m/s on flat ground (mu = 1) in the bundled scenario cassie_walk_flat_lateral
    (the three FMUs as in walking.cassie.flat_forward; the lateral command enters the MPC through L^x,offset of
    (3.21)), command ramped over 1.5 s. Value: the mean velocity error after 2.5 s (heading frame, m/s); a fall or a
    shortened run fails the check. Length 10 s by default, 20 s with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat_lateral", duration)
    return (d["mean_velocity_error_m_s"] if _walked(d, duration) else float("inf")), d


@check("walking.cassie.flat_turn", tolerance=0.1, unit="m/s", slow=True, equations=("(3.22)", "(3.23)"))
def cassie_flat_turn():
    """Cassie walks 0.5 m/s forward turning at 0.3 rad/s on flat ground (mu = 1) in the bundled scenario
    cassie_walk_flat_turn (stance and swing hip yaw blended to -+dpsi/2 of (3.23), the per-step turn with the
    law's heading feedback), commands ramped over 1.5 s. Value: the mean velocity error after 2.5 s (heading frame,
    m/s); a fall, a shortened run or a mean yaw rate after 2.5 s off the command by more than TURN_RATE_BAR
    (0.03 rad/s) fails the check. Length 10 s by default, 20 s with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat_turn", duration)
    rate = d["yaw_rate_after_settle_rad_s"]
    d["yaw_rate_error_rad_s"] = abs(rate - 0.3) if rate is not None else None
    d["yaw_rate_bar_rad_s"] = TURN_RATE_BAR
    if not _walked(d, duration) or d["yaw_rate_error_rad_s"] > TURN_RATE_BAR:
        return float("inf"), d
    return d["mean_velocity_error_m_s"], d
