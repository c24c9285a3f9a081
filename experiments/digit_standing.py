"""Digit's standing start for walking: ``python -m experiments.digit_standing [--measure]``.

Writes ``models/data/walking_digit_standing.toml``: the static equilibria (``controllers/standing.py``) of Digit in
its walking pose on flat ground and on the slopes of ``walking_digit.toml [standing]``, with their residuals and
joint torques. The walking pose is ``controllers/standing_pd.py`` ``STANDING["digit"]`` (hip roll +-0.3752 rad,
flat soles, arms at 0) with the knees bent until the kinematic CoM stands z_H (Table 4.1, 0.95 m) above the
soles (secant on the knee angle; left knee +k, right -k, mirrored axes). Regenerate whenever the robot file, the
standing pose or the equilibrium solver changes.

``--measure`` runs the plant standing under the joint PD law of ``standing_pd.standing_controller`` for 1 s from
each equilibrium (three rounds, Cassie's 1 s standing as the baseline in each) and prints what a Digit run
costs: wall time (median, largest), real-time factor, CVODE steps per simulated ms, impacts, Zeno and other
contact events (docs/walking.md, "Digit: pieces").
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "models" / "data" / "walking_digit_standing.toml"


def knee_fixed(k: float) -> dict:
    return {"left-knee": k, "right-knee": -k}


def walking_pose_knee(z_H: float, guess: float, tol: float = 1e-7) -> tuple[float, float]:
    """(left knee angle, CoM height) of the kinematic walking pose: secant on the knee so that the CoM is ``z_H``
    above the soles (m); raises RuntimeError if it does not converge in 20 steps."""
    import plant
    from controllers.standing import standing_state

    p = plant.Plant("digit")

    def height(k):
        q, _ = standing_state(p, "digit", fixed=knee_fixed(k))
        return float(p.com(q)[2])

    k0, k1 = guess, guess + 0.05
    h0, h1 = height(k0), height(k1)
    for _ in range(20):
        if abs(h1 - z_H) < tol:
            return k1, h1
        k0, k1 = k1, k1 - (h1 - z_H) * (k1 - k0) / (h1 - h0)
        h0, h1 = h1, height(k1)
    raise RuntimeError(f"walking_pose_knee: CoM height {h1:.6f} m after 20 secant steps, target {z_H} m")


def slope_name(slope_deg: float) -> str:
    return "flat" if slope_deg == 0 else f"slope{slope_deg:g}".replace(".", "_")


def equilibria(d) -> tuple[float, float, dict]:
    """(knee, kinematic CoM height, {slope name: (plant, Equilibrium, solve wall s)}) of the walking pose."""
    from cosim.verification.plant_3d_contact_checks import equilibrium

    knee, h = walking_pose_knee(d.alip.z_H, d.standing_knee_guess)
    out = {}
    for s in d.standing_slopes_deg:
        t0 = time.perf_counter()
        p, eq = equilibrium("digit", s, d.standing_mu, knee_fixed(knee))
        out[slope_name(s)] = (p, eq, time.perf_counter() - t0, s)
    return knee, h, out


def standing_text(d) -> str:
    """TOML text of ``models/data/walking_digit_standing.toml``."""
    knee, h, eqs = equilibria(d)
    lines = ["# Digit's static standing equilibria in the walking pose (experiments/digit_standing.py; do not edit by",
             "# hand): controllers/standing.py static_equilibrium, every sole corner sticking, toe and heel loads",
             "# balanced; residual = worst hard-equation residual (force rows N/100, position rows m).",
             "[pose]", f"left_knee = {knee!r}               # rad (right: minus it)",
             f"kinematic_com_height = {h!r}    # m above the soles, springs at rest (target z_H)"]
    for name, (p, eq, wall, s) in eqs.items():
        names = p.core.coordinate_names
        com = p.com(eq.q)
        lines += ["", f"[{name}]", f"slope_deg = {s!r}", f"mu = {d.standing_mu!r}", f"residual = {eq.residual!r}",
                  f"iterations = {eq.iterations}", f"joint_deviation = {eq.joint_deviation!r}   # rad from the pose",
                  f"com = [{', '.join(repr(float(c)) for c in com)}]   # m, world", "", f"[{name}.q]"]
        lines += [f'"{n}" = {float(v)!r}' for n, v in zip(names, eq.q)]
        lines += ["", f"[{name}.tau]   # N m, joint side: the equilibrium's actuator torques (feedforward)"]
        lines += [f'"{n}" = {float(v)!r}' for n, v in zip(p.actuated_joints, eq.tau)]
    return "\n".join(lines) + "\n"


def measure(d, duration: float = 1.0, repeats: int = 3) -> dict:
    """The plant standing under joint PD for ``duration`` s from each walking-pose equilibrium, ``repeats`` rounds,
    with Cassie standing on flat ground (its own equilibrium, the plant checks' run) as the baseline in every
    round; per case the last round's counts and the median and largest wall time."""
    import statistics
    from cosim.verification.plant_3d_contact_checks import contact_run

    knee, _ = walking_pose_knee(d.alip.z_H, d.standing_knee_guess)
    cases = [("digit", s, knee_fixed(knee), slope_name(s)) for s in d.standing_slopes_deg] + \
        [("cassie", 0.0, None, "cassie_flat_baseline")]
    walls, out = {}, {}
    keep = ("simulated_s", "impacts", "events", "event_kinds", "zeno_events", "slip_events", "liftoff_events",
            "worst_friction_ratio_over_mu", "pelvis_drop_m", "fell", "final_kinetic_energy_J")
    for _ in range(repeats):
        for robot, s, fixed, name in cases:
            r = contact_run(robot, duration, slope_deg=s, mu=d.standing_mu, fixed=fixed)
            walls.setdefault(name, []).append(r["wall_s"])
            row = {k: r[k] for k in keep}
            row["cvode_steps_per_ms"] = r["integrator"]["steps"] / (1e3 * r["simulated_s"])
            row["rhs_evals_per_ms"] = r["integrator"]["rhs_evals"] / (1e3 * r["simulated_s"])
            row["integrator"] = r["integrator"]
            out[name] = row
    for name, w in walls.items():
        med = statistics.median(w)
        out[name].update(wall_s=w, wall_s_median=med, wall_s_max=max(w),
                         realtime_factor_median=out[name]["simulated_s"] / med)
    return out


def main(argv=None) -> int:
    from controllers.walking import load_walking_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--measure", action="store_true", help="run 1 s of standing from each equilibrium")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    d = load_walking_config("digit")
    if a.measure:
        print(json.dumps(measure(d, a.duration, a.repeats), indent=1, default=str))
        return 0
    t0 = time.perf_counter()
    DATA.write_text(standing_text(d))
    print(f"wrote {DATA} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
