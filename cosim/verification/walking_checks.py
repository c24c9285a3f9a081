"""Walking checks of the 3D robots on the full-order plant (thesis Sect. 3.4-3.5): the three FMUs of the bundled
scenarios (plant, walking controller, ALIP-MPC) co-simulated by the master."""
from __future__ import annotations

import numpy as np

from .registry import check, count

#: (default, --full) walk lengths of walking.cassie.flat_forward, s: issue 19 allows a default of at least 10 s
#: (30 steps) while the plant is slow (0.012-0.02 sim s per wall s with the three FMUs on the loaded machine,
#: docs/walking.md); the full length is the issue's 20 s.
FLAT_FORWARD_SECONDS = (10.0, 20.0)
SETTLE_S = 2.5   # s left out of the velocity error: the 1.5 s command ramp and one more second


def flat_forward(duration: float) -> dict:
    """Run ``cosim/scenarios/cassie_walk_flat.toml`` for ``duration`` s; the measured quantities."""
    import cosim

    r = cosim.run("cassie_walk_flat", out=False, plots=False, set={"scenario.stop_time": duration})
    m = r.metrics
    t = np.asarray(r.time)
    vx, vy = np.asarray(r["plant.com_vx"]), np.asarray(r["plant.com_vy"])
    vdes = np.asarray(r["controller.v_x_des"])
    late = t >= SETTLE_S
    err = float(np.hypot(vx[late].mean() - vdes[late].mean(), vy[late].mean())) if late.any() else float("inf")
    status = np.asarray(r["controller.status"])
    res = np.asarray(r["walking.ik_residual"])
    return {"duration_s": duration, "simulated_s": float(t[-1]), "fell": bool(m["fell"]), "fell_time": m["fell_time"],
            "stop_reason": m["stop_reason"], "steps": int(np.asarray(r["walking.steps"])[-1]),
            "guard_steps": int(np.asarray(r["walking.guard_steps"])[-1]),
            "mean_velocity_after_settle": [float(vx[late].mean()), float(vy[late].mean())] if late.any() else None,
            "mean_velocity_error_m_s": err, "impacts": m["impacts"], "slip_events": m["slip_events"],
            "worst_friction_ratio_over_mu": m["worst_friction_ratio_over_mu"],
            "mpc_status_nonzero_samples": int(np.count_nonzero(status)), "ik_residual_max": float(res.max()),
            "wall_s": m["wall_time"], "real_time_factor": m["real_time_factor"]}


@check("walking.cassie.flat_forward", tolerance=0.1, unit="m/s", slow=True, equations=("(3.22)", "(3.23)"))
def cassie_flat_forward():
    """Cassie walks 0.5 m/s forward on flat ground (mu = 1) in the bundled scenario cassie_walk_flat: plant_cassie,
    walking_cassie (virtual constraints (3.22)/(3.23), IK, joint PD, 1 kHz) and alip_mpc (3.16) (N_s = 4, 250 Hz)
    FMUs co-simulated by the master from the static standing equilibrium, command ramped over 1.5 s. Value: the
    mean velocity error after 2.5 s (|mean v_xy - v_des|, m/s); a fall or a shortened run fails the check.
    Length 10 s by default (33 steps measured), 20 s with --full."""
    duration = count(*FLAT_FORWARD_SECONDS)
    d = flat_forward(duration)
    if d["fell"] or d["simulated_s"] < duration - 1e-9:
        return float("inf"), d
    return d["mean_velocity_error_m_s"], d
