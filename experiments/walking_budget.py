"""Step budget of a Cassie walk: why the step-end angular momentum misses the MPC's aim (docs/walking.md, "The
forward drift at zero forward command").

The ALIP-MPC on flat ground without active constraints places the foot so that (3.10)/(3.11) bring L_y at the end
of the next step to L^{y,des} of (3.21) (it equals the one-step placement to 2e-5 m, docs/walking.md). Per step,
heading frame (pelvis yaw), sagittal, the measured step-end L_y (about the law's stance point) splits into

    L_end - L_des = [aim - L_des]                              the plan: (3.10) over T_s from the measured
                                                               pre-impact state moved by the planned u
                  + cosh(l T_s) (L^+ - L^-)                    the jump of L_y as the pivot switches (3.11: 0)
                  + m z_H l sinh(l T_s) (x_c^+ - x_c^+planned)  the placement: the foot lands off the plan
                  + (L_end - (3.10) from the measured x^+ over the real step duration)
                                                               the model over the step; of it the stance foot's
                                                               centre of pressure off the pivot and the old foot's
                                                               load during the double support (their ground moments)
                  + ((3.10) over the real duration - over T_s)  the timing

with l = sqrt(g/z_H) and the MPC's m, z_H (models/data/alip_cassie.toml). The terms add up to L_end - L_des by
construction; a periodic orbit with step-end L_y walks at v = L_y / (m z_H l T_s / (2 tanh(l T_s / 2))).

Run: ``python -m experiments.walking_budget [--duration 4] [--v-x 0] [--v-y 0] [--settle 1.5] [--foot-point 0.5]``
(the Python loop of cosim/verification/walking_cassie_sim.py, flat ground, mu = 1).
"""
from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.linalg import expm


def alip_matrix(m: float, z_H: float, g: float) -> np.ndarray:
    """A of (3.10), state (x_c, y_c, L_x, L_y)."""
    return np.array([[0, 0, 0, 1 / (m * z_H)], [0, 0, -1 / (m * z_H), 0], [0, -m * g, 0, 0], [m * g, 0, 0, 0]])


def step_budget(rec: dict, ctl, v_x_des: float, settle: float, control_dt: float = 1e-3) -> tuple[list, dict]:
    """(per-step rows, means over the steps that start after ``settle`` s) of the budget above, from a
    ``walk(..., record=True)`` record on flat ground walked by the law ``ctl``."""
    from controllers.walking import rot_z

    a = ctl.cfg.alip
    m, z, g, T_s = a.m, a.z_H, a.g, a.T_s
    ell = math.sqrt(g / z)
    L_des = m * z * ell * T_s / (2 * math.tanh(ell * T_s / 2)) * v_x_des  # (3.21)
    A = alip_matrix(m, z, g)
    E = expm(A * T_s)
    t, st = rec["t"], rec["stance"]
    q, u, F, P = rec["q"], rec["u"], rec["contact_forces"], rec["contact_positions"]
    names = rec["contact_names"]
    r = ctl.cfg.contact_radius
    starts = np.flatnonzero(rec["step_ended"])
    rows = []
    for k in range(1, len(starts) - 1):
        a0, b0 = starts[k], starts[k + 1]  # samples of this step: a0 .. b0 - 1
        if t[a0] < settle:
            continue
        s, s_old = int(st[a0]), int(st[a0 - 1])
        x_minus = ctl.alip_state(q[a0 - 1], u[a0 - 1], s_old, 0.0, 0.0)
        x_plus = ctl.alip_state(q[a0], u[a0], s, 0.0, 0.0)
        plan = rec["u_fp"][a0 - 1]
        x_planned = x_minus.copy()
        x_planned[0:2] -= plan  # (3.11)
        Rh = rot_z(ctl.heading(q[a0])).T
        real = Rh @ (ctl.stance_point(q[a0], s, 0.0, 0.0) - ctl.stance_point(q[a0], s_old, 0.0, 0.0))
        x_end = ctl.alip_state(q[b0 - 1], u[b0 - 1], s, 0.0, 0.0)
        T = t[b0 - 1] - t[a0]
        pred = expm(A * T) @ x_plus
        moments = {"stance": 0.0, "old": 0.0}  # ground moments about the pivot, y (heading frame), integrated
        for j in range(a0, b0 - 1):
            piv = ctl.stance_point(q[j], s, 0.0, 0.0)
            Rj = rot_z(ctl.heading(q[j])).T
            for key, sigma in (("stance", s), ("old", s_old)):
                for c in ctl.contact_names(sigma):
                    i = names.index(c)
                    arm = Rj @ (P[j][i] - np.array([0.0, 0.0, r]) - piv)  # the sphere's ground point
                    f = Rj @ F[j][i]
                    moments[key] += (arm[2] * f[0] - arm[0] * f[2]) * control_dt
        e = x_end[3] - pred[3]
        rows.append({"t": float(t[a0]), "duration": T + control_dt, "plan": float(plan[0]), "real": float(real[0]),
                     "aim": (E @ x_planned)[3] - L_des, "impact": math.cosh(ell * T_s) * (x_plus[3] - x_minus[3]),
                     "placement": m * z * ell * math.sinh(ell * T_s) * (x_plus[0] - x_planned[0]),
                     "model": e, "stance_cop": moments["stance"], "old_foot": moments["old"],
                     "timing": pred[3] - (E @ x_plus)[3], "L_end": x_end[3]})
    means = {k: float(np.mean([row[k] for row in rows])) for k in rows[0]} if rows else {}
    if rows:
        means["L_des"] = L_des
        means["v_steps"] = means["real"] / means["duration"]
    return rows, means


def main(argv=None) -> None:
    from dataclasses import replace

    from controllers.walking import walking_controller
    from cosim.verification.walking_cassie_sim import walk

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--v-x", type=float, default=0.0)
    ap.add_argument("--v-y", type=float, default=0.0, help="lateral command (the budget stays sagittal)")
    ap.add_argument("--settle", type=float, default=1.5, help="leave out the steps starting before (s)")
    ap.add_argument("--foot-point", type=float, default=None,
                    help="foot point fraction of heel->toe (default: the data file's; 0.5 = the midpoint)")
    args = ap.parse_args(argv)
    ctl = walking_controller("cassie")
    if args.foot_point is not None:
        ctl.cfg = replace(ctl.cfg, foot_point_fraction=args.foot_point)
    res = walk(args.duration, v_x_des=args.v_x, v_y_des=args.v_y, ramp_s=1.5, record=True, settle_s=args.settle, controller=ctl)
    rows, means = step_budget(res["record"], ctl, args.v_x, args.settle)  # (its geometry; stateless calls)
    print(f"walk: fell at {res['fell_at_s']}, steps {res['steps']}, mean v after {args.settle} s "
          f"{res['mean_velocity_after_settle']}, wall {res['wall_s']:.0f} s")
    for row in rows:
        print("  " + " ".join(f"{k} {v:+.4f}" for k, v in row.items()))
    print("means over", len(rows), "steps:")
    for k, v in means.items():
        print(f"  {k:12s} {v:+.4f}")


if __name__ == "__main__":
    main()
