"""Walking checks of the 3D robots on the full-order plant (thesis Sect. 3.4-3.5): the three FMUs of the bundled
scenarios (plant, walking controller, ALIP-MPC) co-simulated by the master."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .registry import check, count

#: (default, --full) walk lengths of the flat walking checks, s: the issue's 20 s in both since session 10 (the
#: one-step plant integrator walks the three FMUs at a real-time factor of about 0.4 on an idle machine;
#: docs/walking.md)
FLAT_WALK_SECONDS = (20.0, 20.0)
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
    r = _flat_run(scenario, duration)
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


@lru_cache(maxsize=2)
def _flat_run(scenario: str, duration: float):
    """The run of ``scenario`` for ``duration`` s, kept for the checks that read the same walk (flat_forward and
    alip_prediction) when they run in one process."""
    import cosim

    return cosim.run(scenario, out=False, plots=False, set={"scenario.stop_time": duration})


def _walked(d: dict, duration: float) -> bool:
    return not d["fell"] and d["simulated_s"] >= duration - 1e-9


@check("walking.cassie.flat_forward", tolerance=0.1, unit="m/s", slow=True, equations=("(3.22)", "(3.23)"))
def cassie_flat_forward():
    """Cassie walks 0.5 m/s forward on flat ground (mu = 1) in the bundled scenario cassie_walk_flat: plant_cassie,
    walking_cassie (virtual constraints (3.22)/(3.23), IK, joint PD, 1 kHz) and alip_mpc (3.16) (N_s = 4, 250 Hz)
    FMUs co-simulated by the master from the static standing equilibrium, command ramped over 1.5 s. Value: the
    mean velocity error after 2.5 s (|mean v_xy - v_des|, heading frame, m/s); a fall or a shortened run fails
    the check. Length 20 s (66 steps measured), also with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat", duration)
    return (d["mean_velocity_error_m_s"] if _walked(d, duration) else float("inf")), d


@check("walking.cassie.flat_lateral", tolerance=0.1, unit="m/s", slow=True,
       equations=("(3.21)", "(3.22)", "(3.23)"))
def cassie_flat_lateral():
    """Cassie walks sideways at 0.3 m/s on flat ground (mu = 1) in the bundled scenario cassie_walk_flat_lateral
    (the three FMUs as in walking.cassie.flat_forward; the lateral command enters the MPC through L^x,offset of
    (3.21)), command ramped over 1.5 s. Value: the mean velocity error after 2.5 s (heading frame, m/s); a fall or a
    shortened run fails the check. Length 20 s, also with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat_lateral", duration)
    return (d["mean_velocity_error_m_s"] if _walked(d, duration) else float("inf")), d


@check("walking.cassie.flat_turn", tolerance=0.1, unit="m/s", slow=True, equations=("(3.22)", "(3.23)"))
def cassie_flat_turn():
    """Cassie walks 0.5 m/s forward turning at 0.3 rad/s on flat ground (mu = 1) in the bundled scenario
    cassie_walk_flat_turn (stance and swing hip yaw blended to -+dpsi/2 of (3.23), the per-step turn with the
    law's heading feedback), commands ramped over 1.5 s. Value: the mean velocity error after 2.5 s (heading frame,
    m/s); a fall, a shortened run or a mean yaw rate after 2.5 s off the command by more than TURN_RATE_BAR
    (0.03 rad/s) fails the check. Length 20 s, also with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    d = flat_walk("cassie_walk_flat_turn", duration)
    rate = d["yaw_rate_after_settle_rad_s"]
    d["yaw_rate_error_rad_s"] = abs(rate - 0.3) if rate is not None else None
    d["yaw_rate_bar_rad_s"] = TURN_RATE_BAR
    if not _walked(d, duration) or d["yaw_rate_error_rad_s"] > TURN_RATE_BAR:
        return float("inf"), d
    return d["mean_velocity_error_m_s"], d


# ---- thesis results R1-R5 (docs/architecture.md) and the ALIP-prediction premise --------------------------
#
#: (default, --full) walk lengths of the R checks, s: the issue's 20 s in both (see FLAT_WALK_SECONDS)
R_SECONDS = (20.0, 20.0)
STANCE_SETTLED_S = 0.05  # s after a touchdown: the friction ratio of the stance phase leaves out the touchdown
                         # burst (toe/heel touchdown-release cycles within a few ms, docs/walking.md)
#: Cassie's contact points by foot (the plant's contact order) and the foot's sign in ``walking.stance``
FOOT_POINTS = {1: ("left_toe", "left_heel"), -1: ("right_toe", "right_heel")}


def stance_friction(r) -> dict:
    """Per logged sample, the friction demand at the walking law's stance foot (``walking.stance``) from the
    plant's per-point contact forces (terrain frame: ``F_n``, ``F_t1``, ``F_t2``) and modes:

    * ``single``: single support (every point of the other foot free, the stance foot in contact);
    * ``foot``: the stance foot's resultant ratio ``|sum F_t| / sum F_n``, the quantity (3.18)-(3.20) bound;
    * ``point``: the largest ``|F_t| / F_n`` over the stance foot's points in contact, the one that decides a slip
      (a point slips on its own); it exceeds ``foot`` by the torsion about the normal, which a line foot carries
      as opposite tangential forces at toe and heel (docs/walking.md, "Friction demand");
    * ``alip``: the 3D-ALIP's demand at the plant's state: its leg force along ``r = p_CoM - p_st`` (3.17)/(3.18)
      split on the ground under the stance contact (normal ``n`` of ``terrain.k_x, k_y``),
      ``|r - (r.n) n| / (r.n)``; on flat ground ``|r_xy| / r_z``.

    The plant's ``friction_ratio`` output is the largest point ratio over both feet: in double support it also
    holds the landing or lifting foot (1.0 = mu in the touchdown bursts)."""
    stance = np.asarray(r["walking.stance"])
    n = stance.size
    inc = {f: np.zeros(n, bool) for f in FOOT_POINTS}
    fn = {f: np.zeros(n) for f in FOOT_POINTS}
    ft = {f: np.zeros((2, n)) for f in FOOT_POINTS}
    point = {f: np.zeros(n) for f in FOOT_POINTS}
    for f, names in FOOT_POINTS.items():
        for c in names:
            on = np.asarray(r[f"plant.mode_{c}"]) != 0
            N = np.asarray(r[f"plant.F_n_{c}"])
            T = np.array([np.asarray(r[f"plant.F_t1_{c}"]), np.asarray(r[f"plant.F_t2_{c}"])])
            inc[f] |= on
            fn[f] += np.where(on, N, 0.0)
            ft[f] += np.where(on, T, 0.0)
            loaded = on & (N > 0)
            point[f] = np.maximum(point[f], np.where(loaded, np.hypot(*T) / np.where(loaded, N, 1.0), 0.0))
    left = stance > 0
    sel = lambda a, b: np.where(left, a, b)  # noqa: E731 - the stance foot's value per sample
    N_st = sel(fn[1], fn[-1])
    T_st = np.where(left, ft[1], ft[-1])
    single = sel(inc[1], inc[-1]) & ~sel(inc[-1], inc[1]) & (N_st > 0)
    rel = np.array([np.asarray(r[f"plant.com_rel_{a}"]) for a in "xyz"])
    k_x, k_y = np.asarray(r["terrain.k_x"]), np.asarray(r["terrain.k_y"])
    normal = np.array([-k_x, -k_y, np.ones_like(k_x)]) / np.sqrt(1.0 + k_x ** 2 + k_y ** 2)
    r_n = (rel * normal).sum(0)
    r_t = np.sqrt(np.maximum((rel * rel).sum(0) - r_n ** 2, 0.0))
    return {"single": single, "foot": np.hypot(*T_st) / np.where(N_st > 0, N_st, 1.0),
            "point": sel(point[1], point[-1]), "alip": r_t / r_n}


def walks(d: dict) -> bool:
    """A summarised run (:func:`walk_summary`) walked: no fall and its whole duration simulated."""
    return _walked(d, d["duration_s"])


def walk_summary(r, duration: float, settle: float, on_patch=None) -> dict:
    """The measured figures of a walk ``r`` (a :class:`cosim.master.RunResult` or
    its results folder read by :func:`cosim.results.read_results_folder`; a bundled Cassie scenario):
    fall and its time, steps, mean CoM velocity after ``settle`` s against the command (world frame), v_z RMS,
    CoM height above the stance contact, slip events, the friction ratio over the ground's mu (the plant's
    largest point ratio, worst; and in single support at least STANCE_SETTLED_S after a touchdown, from
    :func:`stance_friction`: the stance foot's largest point ratio, its resultant ratio and the ALIP's (3.18)
    demand, worst and 95th percentile; ``on_patch(p_st_x, p_st_y)`` restricts all of them to stance feet where it
    is true), MPC status and IK residual."""
    m = r.metrics
    t = np.asarray(r.time)
    col = {n: np.asarray(r[n]) for n in ("plant.com_vx", "plant.com_vy", "plant.com_vz", "plant.com_rel_z",
                                         "plant.friction_ratio", "plant.p_st_x", "plant.p_st_y", "terrain.mu",
                                         "walking.t_in_step", "controller.status", "walking.ik_residual",
                                         "controller.v_x_des", "controller.v_y_des")}
    late = t >= settle
    v = [float(col[c][late].mean()) if late.any() else float("nan") for c in ("plant.com_vx", "plant.com_vy")]
    cmd = [float(col[c][late].mean()) if late.any() else float("nan")
           for c in ("controller.v_x_des", "controller.v_y_des")]
    where = np.ones_like(t, bool) if on_patch is None else on_patch(col["plant.p_st_x"], col["plant.p_st_y"])
    ratio = col["plant.friction_ratio"] / col["terrain.mu"]
    demand = stance_friction(r)
    stance = where & (col["walking.t_in_step"] >= STANCE_SETTLED_S) & demand["single"]

    def over_mu(kind: str, q: float | None = None):
        x = demand[kind][stance] / col["terrain.mu"][stance]
        return None if not x.size else float(x.max() if q is None else np.percentile(x, q))
    slip_times = np.array([float(e["time"]) for e in r.events if e["kind"] == "slip"])
    status = col["controller.status"]
    return {
        "duration_s": duration, "simulated_s": float(t[-1]), "fell": bool(m["fell"]), "fell_time": m["fell_time"],
        "stop_reason": m["stop_reason"], "steps": int(np.asarray(r["walking.steps"])[-1]),
        "guard_steps": int(np.asarray(r["walking.guard_steps"])[-1]), "settle_s": settle,
        "mean_velocity_after_settle": v if late.any() else None, "command_after_settle": cmd if late.any() else None,
        "mean_velocity_error_m_s": float(np.hypot(v[0] - cmd[0], v[1] - cmd[1])) if late.any() else float("inf"),
        "v_z_rms_after_settle": float(np.sqrt(np.mean(col["plant.com_vz"][late] ** 2))) if late.any() else None,
        "com_above_stance_mean_std_m": ([float(col["plant.com_rel_z"][late].mean()),
                                         float(col["plant.com_rel_z"][late].std())] if late.any() else None),
        "impacts": m["impacts"], "slip_events": int(slip_times.size),
        "frictionless_fallback_impacts": int(np.asarray(r["plant.frictionless_fallbacks"])[-1]),
        "worst_friction_ratio_over_mu": float(ratio[where].max()) if where.any() else None,
        "single_support_stance_samples": int(stance.sum()),
        "worst_stance_friction_ratio_over_mu": over_mu("point"),
        "stance_friction_ratio_over_mu_p95": over_mu("point", 95),
        "worst_stance_foot_ratio_over_mu": over_mu("foot"),
        "stance_foot_ratio_over_mu_p95": over_mu("foot", 95),
        "stance_alip_ratio_over_mu_p95": over_mu("alip", 95),
        "mpc_status_nonzero_samples": int(np.count_nonzero(status)),
        "mpc_status_first_nonzero_s": float(t[np.flatnonzero(status)[0]]) if np.any(status) else None,
        "mpc_infeasible_samples": int(np.count_nonzero(status == 2)),
        "ik_residual_max": float(np.asarray(col["walking.ik_residual"]).max()),
        "wall_s": m["wall_time"], "real_time_factor": m["real_time_factor"]}


def run_walk(name: str, duration: float, settings: dict | None = None, on_patch=None) -> dict:
    """Run the bundled scenario ``name`` for ``duration`` s with the overrides ``settings``; its summary, read
    from the results folder (also after an FMU error: the run stops, its partial results are kept on disk and the
    error is reported as ``error``; a run stopped by an error did not walk)."""
    import tempfile
    from pathlib import Path

    import cosim
    from cosim.master import SimulationError
    from cosim.results import read_results_folder
    from cosim.scenario import load_scenario

    settle = load_scenario(name).data["metrics"]["settle_time"]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        try:
            cosim.run(name, out=folder, plots=False, set={"scenario.stop_time": duration, **(settings or {})})
            error = None
        except SimulationError as exc:
            error = str(exc)
        d = walk_summary(read_results_folder(folder), duration, settle, on_patch)
    d["error"] = error
    return d


@check("walking.cassie.r1_lateral_slope_hold", tolerance=0.05, unit="m/s", slow=True,
       equations=("(3.10)", "(3.16)", "(3.23)"))
def cassie_r1_lateral_slope_hold():
    """R1 (thesis Fig 3.4a, Sect. 3.5): Cassie on a 5 deg lateral slope (k_y = tan 5 deg), zero velocity command,
    in the bundled scenarios cassie_r1_lateral_slope5 (ALIP-MPC (3.16), told the slope) and
    cassie_r1_lateral_slope5_1step (ALIP-1step), both from the static equilibrium on the slope. Value: the
    ALIP-MPC's downhill drift, |mean v_y| after 2.5 s (m/s, bar 0.05). The check passes only if the MPC walks the
    whole run and drifts less than the 1-step controller (or the 1-step falls); both runs' figures are reported.
    Length 20 s, also with --full."""
    duration = count(*R_SECONDS)
    mpc = run_walk("cassie_r1_lateral_slope5", duration)
    one = run_walk("cassie_r1_lateral_slope5_1step", duration)
    drift = {k: abs(d["mean_velocity_after_settle"][1]) if d["mean_velocity_after_settle"] else float("inf")
             for k, d in (("mpc", mpc), ("1step", one))}
    ok = walks(mpc) and (not walks(one) or drift["mpc"] < drift["1step"])
    return (drift["mpc"] if ok else float("inf")), {"alip_mpc": mpc, "alip_1step": one,
                                                    "drift_m_s": drift, "claims_hold": ok}


@check("walking.cassie.r2_steep_lateral", tolerance=0.1, unit="m/s", slow=True,
       equations=("(3.10)", "(3.16)", "(3.23)"))
def cassie_r2_steep_lateral():
    """R2 (thesis Fig 3.4b): Cassie walking sideways downhill at 0.5 m/s on an 11 deg lateral slope, bundled
    scenarios cassie_r2_lateral_slope11 (ALIP-MPC (3.16)) and cassie_r2_lateral_slope11_1step (ALIP-1step).
    Value: the ALIP-MPC's mean velocity error after the settle time (|mean v_xy - v_des|, m/s; bar 0.1, the flat
    walk's). Passes only if the MPC walks the whole run and the 1-step falls or tracks worse; both reported.
    Length 20 s, also with --full."""
    duration = count(*R_SECONDS)
    mpc = run_walk("cassie_r2_lateral_slope11", duration)
    one = run_walk("cassie_r2_lateral_slope11_1step", duration)
    ok = walks(mpc) and (not walks(one) or one["mean_velocity_error_m_s"] > mpc["mean_velocity_error_m_s"])
    return (mpc["mean_velocity_error_m_s"] if ok else float("inf")), {"alip_mpc": mpc, "alip_1step": one,
                                                                      "claims_hold": ok}


R3_DROP_X = 3.0   # m: cassie_r3_friction_drop's mu = 0.2 patch starts here (experiments/cassie_scenarios.py)


@check("walking.cassie.r3_friction_drop", tolerance=0.0, unit="-", slow=True,
       known_failure=("issue 19: with the margin mu / 1.8 both horizons walk alike up to the patch and both fall on "
                      "the mu = 0.2 patch, at 7.882 s and 7.884 s (127 and 126 slip events; session 10, plant method 2): "
                      "the law's own friction demand exceeds 0.2"),
       equations=("(3.16)", "(3.20)", "Fig. 3.5"))
def cassie_r3_friction_drop():
    """R3 (thesis Fig 3.5): Cassie walking forward at 0.5 m/s on flat ground onto a mu = 0.2 patch (x >= 3 m),
    bundled scenario cassie_r3_friction_drop: the ALIP-MPC is told the friction of every horizon step
    (per_step_terrain = 1, a time schedule from the nominal gait), so its slip constraints (3.20) see the drop
    N_s steps ahead, with the measured margin mu / 1.8 (``mu_margin``, experiments/cassie_scenarios.py);
    N_s = 8 (the scenario) against N_s = 2 (--set). Measured on the low-friction patch, in single support 50 ms
    after each touchdown on (:func:`stance_friction`): the stance foot's resultant friction ratio over mu (the
    quantity (3.20) bounds), worst and 95th percentile, its largest point ratio (what slips) and the slip events.
    Value: worst resultant ratio/mu of N_s = 8 minus that of N_s = 2 (must be < 0: the longer horizon keeps the
    ratio further under the cone), or -1 if only N_s = 2 falls; inf if N_s = 8 does not walk or the robot never
    reaches the patch. Length 20 s, also with --full."""
    duration = count(*R_SECONDS)

    def on_low(x, y):
        return x >= R3_DROP_X
    runs = {n: run_walk("cassie_r3_friction_drop", duration, {"components.controller.parameters.N_s": n}, on_low)
            for n in (8, 2)}
    w8, w2 = (runs[n]["worst_stance_foot_ratio_over_mu"] for n in (8, 2))
    if not walks(runs[8]) or w8 is None:
        value = float("inf")
    elif not walks(runs[2]):
        value = -1.0
    else:
        value = w8 - w2 if w2 is not None and w8 != w2 else float("inf")
    return value, {"N_s_8": runs[8], "N_s_2": runs[2]}


@check("walking.cassie.r4_low_friction", tolerance=0.0, unit="-", slow=True,
       equations=("(3.20)", "Fig. 3.14", "Fig. 3.15"),
       known_failure=("issue 19: told mu = 1.0 the walk does not fall on mu = 0.55 (20 s, 460 slip events); its fall "
                      "at 1.155 s under the plant's Adams method at rtol 1e-8 was integration error (no fall with "
                      "Adams at rtol 1e-10 nor with the one-step method the walks now use)"))
def cassie_r4_low_friction():
    """R4 (thesis Figs 3.14/3.15): Cassie walking sideways at 1 m/s on flat ground with mu = 0.55
    (experiments/cassie_scenarios.py says why 0.55), bundled scenario cassie_r4_low_friction: the ALIP-MPC told
    the true mu (3.20) against the MPC told mu = 1.0 (--set), both with the measured margin mu / 1.8
    (``mu_margin``). Claims: told mu = 1.0 it slips and falls (fall time reported), told the true mu it walks.
    Value: the number of the two claims that fail (bar 0); slip events and the friction ratios of both runs
    reported. Measured (session 10, plant method 2 = ARKODE dp5): told 0.55 walks the 20 s (velocity error 0.266
    m/s, 481 slip events), told 1.0 walks the 20 s too (0.048 m/s, 460 slip events): the contrast is not reproduced.
    Length 20 s, also with --full."""
    duration = count(*R_SECONDS)
    true_mu = run_walk("cassie_r4_low_friction", duration)
    told_1 = run_walk("cassie_r4_low_friction", duration, {"components.controller.parameters.mu": 1.0})
    failed = int(not walks(true_mu)) + int(walks(told_1) or told_1["slip_events"] == 0)
    return float(failed), {"told_true_mu": true_mu, "told_mu_1": told_1}


#: R5's cases (thesis Sect. 3.7.1, Figs 3.10-3.13): bundled scenario per walk
R5_CASES = ("cassie_r5_forward_slope6", "cassie_r5_lateral_slope13", "cassie_r5_forward_slope22",
            "cassie_r5_lateral_slope22", "cassie_r5_forward_onto_slope13", "cassie_r5_lateral_onto_slope13")


@check("walking.cassie.r5_steep", tolerance=0.0, unit="-", slow=True, equations=("(3.23)", "Sect. 3.7.1"),
       known_failure=("issue 19: 5 of the 6 walks fall (6 deg forward 1.5 m/s at 5.554 s, 13 deg lateral at 6.086 s, "
                      "22 deg lateral at 1.253 s, forward onto 13 deg at 19.683 s, lateral onto 13 deg at 5.597 s); "
                      "22 deg forward walks the 20 s (error 0.120 m/s; session 10, plant method 2)"))
def cassie_r5_steep():
    """R5 (thesis Sect. 3.7.1, Figs 3.10-3.13): the ALIP-MPC walks Cassie 1.5 m/s forward up a 6 deg incline,
    0.5 m/s sideways up 13 deg, 1.0 m/s forward and 0.3 m/s sideways up 22 deg (the thesis's two 22 deg walks), and
    1.0 m/s forward and 0.5 m/s sideways from flat ground onto a 13 deg incline (terrain patches), each from the
    static equilibrium on its slope (R5_CASES), the MPC with the public controller's step bounds |u_x| <= 0.5 m,
    |x_c| <= 0.25 m (``R5_BOUNDS`` in experiments/cassie_scenarios.py: 0.25 m caps the periodic speed at 0.83 m/s).
    Value: the number of the six walks that fall or stop early (bar 0); each case is listed with its outcome.
    Length 20 s each, also with --full."""
    duration = count(*R_SECONDS)
    cases = {name: run_walk(name, duration) for name in R5_CASES}
    return float(sum(not walks(d) for d in cases.values())), {"cases": cases}


def alip_prediction(r, settle: float = SETTLE_S) -> dict:
    """At every step end of the walk ``r`` (the last logged sample before the plant's stance changes), the 3D-ALIP
    (3.10) prediction (3.13) of L_x, L_y from the sample nearest mid-step (the plant's CoM offset and angular
    momentum about the stance contact, world frame; the MPC's m, z_H from models/data/alip_cassie.toml) against
    the plant's values; and L_c/L, the CoM's own momentum m (p_CoM - p_st) x v_CoM (full-model mass) over the
    total, at the same step ends. Steps ending before ``settle`` s are left out (the standing start)."""
    import plant
    from models.alip import load_alip_params, predict_end_of_step

    p = load_alip_params("cassie")
    mass = plant.Plant("cassie").total_mass
    t = np.asarray(r.time)
    g = {n: np.asarray(r[f"plant.{n}"]) for n in ("stance", "com_rel_x", "com_rel_y", "com_rel_z", "L_x", "L_y",
                                                    "com_vx", "com_vy", "com_vz")}
    switches = np.flatnonzero(np.diff(g["stance"]) != 0) + 1
    err_x, err_y, lc_x, lc_y, rows = [], [], [], [], []
    for i0, i1 in zip(switches[:-1], switches[1:]):
        ie = i1 - 1
        im = int(np.argmin(np.abs(t[i0:i1] - 0.5 * (t[i0] + t[ie])))) + i0
        if t[ie] < settle or ie <= im:
            continue
        x = np.array([g["com_rel_x"][im], g["com_rel_y"][im], g["L_x"][im], g["L_y"][im]])
        pred = predict_end_of_step(p, x, float(t[ie] - t[im]))
        Lx, Ly = g["L_x"][ie], g["L_y"][ie]
        err_x.append(abs(pred[2] - Lx) / abs(Lx))
        err_y.append(abs(pred[3] - Ly) / abs(Ly))
        # L_c = m (p_CoM - p_st) x v_CoM, its x and y components
        lc_x.append(mass * (g["com_rel_y"][ie] * g["com_vz"][ie] - g["com_rel_z"][ie] * g["com_vy"][ie]) / Lx)
        lc_y.append(mass * (g["com_rel_z"][ie] * g["com_vx"][ie] - g["com_rel_x"][ie] * g["com_vz"][ie]) / Ly)
        rows.append([round(float(t[ie]), 3), float(Lx), float(pred[2]), float(Ly), float(pred[3])])

    def dist(a):
        a = np.asarray(a)
        return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(a.max()),
                "min": float(a.min())} if a.size else None
    return {"steps_compared": len(rows), "rel_error_L_x": dist(err_x), "rel_error_L_y": dist(err_y),
            "L_c_over_L_x": dist(lc_x), "L_c_over_L_y": dist(lc_y),
            "per_step_t_Lx_pred_Lx_Ly_pred_Ly": rows}


@check("walking.cassie.alip_prediction", tolerance=0.1, unit="rel", slow=True,
       equations=("(3.10)", "(3.13)"))
def cassie_alip_prediction():
    """The ALIP premise on the full-order plant (thesis Sect. 3.2): Cassie walking 0.5 m/s forward on flat ground
    (cassie_walk_flat, the same run as walking.cassie.flat_forward, shared when both run in one process). At each
    step end after 2.5 s, L_x and L_y predicted by (3.13) with the 3D-ALIP (3.10) from the state at mid-step
    against the plant's full-order values about the stance contact: relative error distribution (median, p90,
    max), and L_c/L, the CoM's own momentum over the total. Value: the larger of the two median relative errors
    (bar 0.1); a fall or a shortened run fails. Length 20 s, also with --full."""
    duration = count(*FLAT_WALK_SECONDS)
    r = _flat_run("cassie_walk_flat", duration)
    d = alip_prediction(r)
    d.update({"fell": bool(r.metrics["fell"]), "fell_time": r.metrics["fell_time"],
              "simulated_s": float(np.asarray(r.time)[-1])})
    if d["fell"] or d["simulated_s"] < duration - 1e-9 or not d["steps_compared"]:
        return float("inf"), d
    return max(d["rel_error_L_x"]["median"], d["rel_error_L_y"]["median"]), d
