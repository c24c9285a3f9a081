"""The contact problems of the plant over whole touching sets (issue 18), and the drops under plain joint PD.

* ``plant.contact.lcp_solution_complementary``: random multi-point contact states of RABBIT, Cassie and Digit.
  Impacts: every point of the proximal set satisfies 0 <= P_n _|_ v^+_n >= 0, sticking impulses inside the cone,
  slipping ones on it; on small cases (mu = 10: every impulse sticks) an enumeration of all 2^n contact sets with
  an independent solve (numpy, from the plant's mass matrix and Jacobians) finds the same post-impact velocity.
  Continuous phase (after the plant's mode selection at a random torque): 0 <= lambda_n _|_ a_n >= 0 over the
  closed set, sticking forces inside the cone.
* ``plant.{cassie,digit}.pd_drop_no_cycling``: the 5 cm drop under the standing joint PD law
  (``cosim/verification/plant_pd_drop.py``), 1 s, with the figures of issue 18.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from .plant_pd_drop import pd_drop
from .registry import check, count, full_runs

REL_TOL = 1e-9


def _loop_rows(p, q) -> np.ndarray:
    """The loop rows of the plant's impact map: the three rows of p_a - p_b per loop."""
    rows = []
    for lp in p.spec.loops:
        a, b = p.core.body_index(lp.body_a), p.core.body_index(lp.body_b)
        rows.append(np.asarray(p.core.station_jacobian(q, a, np.array(lp.point_a))) -
                    np.asarray(p.core.station_jacobian(q, b, np.array(lp.point_b))))
    return np.vstack(rows) if rows else np.zeros((0, p.core.nu))


def enumerate_impact(p, q, u, planar: bool):
    """Every contact set S of the points of ``p`` (all touching flat ground at q): the plastic sticking impact with
    the loops and S held, solved independently (minimum-norm impulses of A M^-1 A^T). Returns the post-impact
    velocities of the sets that satisfy P_n >= 0 on S and v^+_n >= 0 off S (each relative to the largest)."""
    M = p.mass_matrix(q)
    Minv = np.linalg.inv(M)
    Js = [p.contact_jacobian(c, q) for c in p.contact_names]
    rows_t = [0] if planar else [0, 1]
    L = _loop_rows(p, q)
    if planar and len(L):
        L = L[[k for k in range(len(L)) if k % 3 != 1]]
    vscale = max(abs(float((J @ u)[2])) for J in Js)
    out = []
    for S in itertools.product((0, 1), repeat=len(Js)):
        A = [L] + [Js[i][[2] + rows_t] for i in range(len(Js)) if S[i]]
        A = np.vstack(A)
        if len(A):
            P = np.linalg.lstsq(A @ Minv @ A.T, -A @ u, rcond=1e-12)[0]
            up = u + Minv @ A.T @ P
        else:
            P, up = np.zeros(0), u.copy()
        k, ok, pscale = len(L), True, max([1e-300] + [abs(float(x)) for x in P])
        for i in range(len(Js)):
            vn = float((Js[i] @ up)[2])
            if S[i]:
                ok = ok and P[k] >= -REL_TOL * pscale
                k += 1 + len(rows_t)
            else:
                ok = ok and vn >= -REL_TOL * vscale
        if ok:
            out.append(up)
    return out


def _impact_conditions(p, q, u, r, mu):
    """(complementarity/non-penetration violation relative, cone violation relative, captured points) of one impact
    map result over the points touching at q."""
    Js = [p.contact_jacobian(c, q) for c in p.contact_names]
    vn = np.array([(J @ r["u_plus"])[2] for J in Js])
    vscale = max(float(np.max(np.abs([(J @ u)[2] for J in Js]))), 1e-300)
    P = np.array(r["impulse"])
    pscale = max(float(np.max(np.abs(P[:, 2]))), 1e-300)
    comp, cone, captured = 0.0, 0.0, 0
    for i, mode in enumerate(r["impact_mode"]):
        Pn, Pt = P[i, 2], float(np.hypot(P[i, 0], P[i, 1]))
        comp = max(comp, -vn[i] / vscale)                                 # non-penetration
        if mode == "free":
            continue
        if i in r["captured"]:
            # a separation below the capture speed, held (impact_map.cpp, "Capture"): P_n of either sign, but never
            # a tangential impulse outside the cone (none at all with a pulling P_n)
            captured += 1
            cone = max(cone, (Pt - mu * max(Pn, 0.0)) / pscale)
            continue
        comp = max(comp, -Pn / pscale, abs(Pn * vn[i]) / (pscale * vscale))  # P_n >= 0, P_n v_n = 0
        if Pn > 0:
            cone = max(cone, (Pt - mu * Pn) / Pn if mode == "stick" else abs(Pt - mu * Pn) / Pn)
    return comp, cone, captured


def _touching_states(p, robot, n, seed):
    """``n`` random states of ``robot`` with every contact point on flat ground: RABBIT heel strikes (both feet
    down, plant.scenarios), Cassie and Digit in the flat-footed free-fall pose with random loop-consistent speeds
    and the base moving down 0.2-1 m/s."""
    if robot == "rabbit":
        from plant.scenarios import rabbit_pre_impact_states
        return rabbit_pre_impact_states(p, n, seed=seed)
    from controllers.standing import standing_guess
    q = standing_guess(p, robot)
    L = _loop_rows(p, q)
    _, sv, Vt = np.linalg.svd(L)
    N = Vt[int(np.sum(sv > 1e-9 * sv[0])):].T
    rng = np.random.default_rng(seed)
    iv = p.core.speed_names.index("vz")
    out = []
    for _ in range(n):
        u = rng.normal(scale=0.3, size=p.core.nu)
        u = N @ (N.T @ u)
        u[iv] -= rng.uniform(0.2, 1.0)
        out.append((q, N @ (N.T @ u)))
    return out


def _torques_case(p, robot, rng):
    """A random resting state: the pose with every point touching, u = 0, random torques (up to 0.3 of the
    limits): the plant chooses the modes (set_state with every point offered in stick)."""
    if robot == "rabbit":
        from plant.scenarios import rabbit_pre_impact_states
        q, _ = rabbit_pre_impact_states(p, 1, seed=int(rng.integers(1 << 30)))[0]
        limit = np.full(len(p.actuated_joints), 30.0)
    else:
        from controllers.standing import standing_guess
        q = standing_guess(p, robot)
        limit = np.array([a.torque_limit for a in p.spec.actuators])
    p.set_torques(rng.uniform(-0.3, 0.3, len(limit)) * limit)
    p.set_state(q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    return q


def lcp_figures(robots=("rabbit", "cassie", "digit"), n_impacts=8, n_rest=8, n_enum=3, seed=181):
    import plant
    det, worst = {}, 0.0
    for robot in robots:
        mu = 1.0
        rng = np.random.default_rng(seed)
        p = plant.Plant(robot, terrain={"kind": "flat", "mu": mu})
        comp = cone = 0.0
        captured = slipping = fallbacks = 0
        for q, u in _touching_states(p, robot, n_impacts, seed):
            modes = {"left_foot": "stick"} if robot == "rabbit" else None
            hit = ["right_foot"] if robot == "rabbit" else p.contact_names
            r = p.impact_map(q, u, hit, modes=modes)
            c1, c2, cap = _impact_conditions(p, q, u, r, mu)
            comp, cone, captured = max(comp, c1), max(cone, c2), captured + cap
            slipping += sum(m == "slip" for m in r["impact_mode"])
            fallbacks += sum(m == "frictionless" for m in r["impact_mode"])
        # enumeration (mu = 10: every impulse sticks, so the sets of normal rows are all there is to choose)
        p10 = plant.Plant(robot, terrain={"kind": "flat", "mu": 10.0})
        enum_err, n_sol, n_done, n_skipped = 0.0, 0, 0, 0
        for q, u in _touching_states(p10, robot, 5 * n_enum, seed + 1):
            if n_done == n_enum:
                break
            modes = {"left_foot": "stick"} if robot == "rabbit" else None
            hit = ["right_foot"] if robot == "rabbit" else p10.contact_names
            r = p10.impact_map(q, u, hit, modes=modes)
            if any(m in ("slip", "frictionless") for m in r["impact_mode"]):
                n_skipped += 1  # sticking would pull: the enumeration of sticking sets does not apply
                continue
            sols = enumerate_impact(p10, q, u, robot == "rabbit")
            if not sols:
                raise AssertionError(f"{robot}: the enumeration found no complementary contact set")
            n_sol += len(sols)
            n_done += 1
            scale = float(np.max(np.abs(u)))
            enum_err = max(enum_err, min(float(np.max(np.abs(s - r["u_plus"]))) for s in sols) / scale)
        if n_done < n_enum:
            raise AssertionError(f"{robot}: only {n_done} sticking cases of {5 * n_enum} to enumerate")
        # continuous phase: the modes the plant chose at random torques, every point touching at rest
        acc_comp = acc_cone = 0.0
        n_free = n_jam = 0
        for _ in range(n_rest):
            p.core.clear_event_log()
            _torques_case(p, robot, rng)
            # a point held in stick outside the cone for want of a consistent slip (Painleve, logged "jam") is the
            # plant's reported fallback, not a solution of the contact problem: counted, not judged
            jammed = {e.contact for e in p.event_log if e.kind == "jam"} - \
                {e.contact for e in p.event_log if e.kind in ("unjam", "liftoff")}
            n_jam += len(jammed)
            d = p.core.dynamics()
            modes = list(p.modes().values())
            lam, an = np.array(d["lambda_n"]), np.array(d["a_n"])
            fscale = max(float(np.max(np.abs(lam))), 1e-300)
            ascale = max(float(np.max(np.abs(an))), float(p.spec.gravity))
            for i, m in enumerate(modes):
                if m == "free":
                    n_free += 1
                    acc_comp = max(acc_comp, -an[i] / ascale)           # a released point separates
                    continue
                f = np.asarray(d["force"][i])
                acc_comp = max(acc_comp, -lam[i] / fscale, abs(lam[i] * an[i]) / (fscale * ascale))
                if m == "stick" and lam[i] > 0 and i not in jammed:
                    acc_cone = max(acc_cone, (float(np.hypot(f[0], f[1])) - mu * lam[i]) / lam[i])
        det[robot] = {"impacts": n_impacts, "impact_complementarity_rel": comp, "impulse_cone_rel": cone,
                      "slipping_impulses": slipping, "frictionless_fallback_impulses": fallbacks,
                      "captured_points": captured,
                      "enumerated_cases": n_done, "enumeration_cases_skipped_slipping": n_skipped, "complementary_sets_found": n_sol,
                      "enumeration_u_plus_difference_rel": enum_err,
                      "resting_states": n_rest, "force_complementarity_rel": acc_comp, "force_cone_rel": acc_cone,
                      "released_points": n_free, "jammed_points_not_judged": n_jam}
        worst = max(worst, comp, cone, enum_err, acc_comp, acc_cone)
    return worst, det


@check("plant.contact.lcp_solution_complementary", tolerance=REL_TOL, unit="rel", equations=("(A.3)",))
def lcp_solution_complementary():
    """Contact problems over whole touching sets (RABBIT heel strikes with the stance foot down, Cassie and Digit
    landing flat-footed with random loop-consistent speeds, 8 impacts each at mu = 1): every point satisfies
    0 <= P_n _|_ v^+_n >= 0 and sticking impulses lie inside the cone, slipping ones on it (a point held by the
    capture below 1e-4 m/s: v^+_n = 0 and |P_t| <= mu max(P_n, 0), P_n of either sign); 3 cases each at
    mu = 10 enumerated over all 2^n contact sets with an independent numpy solve give the same u^+; 8 resting states
    each at random torques: 0 <= lambda_n _|_ a_n >= 0 and sticking forces inside the cone (points the plant reports
    jammed, held in stick for want of a consistent slip, are counted in the details, not judged). An impulse the
    impact map reports as its frictionless fallback is counted in the details and still judged: it is off the cone
    by mu, so a case that needs the fallback fails the check. Value: the largest violation (relative to the largest
    impulse, speed, force or acceleration of its case)."""
    return lcp_figures()


# ------------------------------------------------------------------------------------------- PD drops
PD_DROP_SECONDS = 1.0
#: An impact "increases the energy" when T+ - T- exceeds this share of T-: the impact map's solve leaves a
#: rounding error of about 1e-11 J at kinetic energies of several J (1e-12 relative), which is not a physical gain
ENERGY_ROUNDING_REL = 1e-9


def pd_drop_violations(robot: str, duration: float = PD_DROP_SECONDS, variants: bool = True,
                       law: str = "load_scaled"):
    """The criteria of issue 18 for the drop under plain joint PD (``law``: controllers.standing_pd.DROP_LAWS);
    returns (number violated, figures). Energy "not increasing" at an impact: T+ - T- <= ENERGY_ROUNDING_REL T-.
    Without ``variants`` the reordered and the shifted runs are left out (their criteria count as violated)."""
    base = pd_drop(robot, duration, law=law)
    if variants:
        reordered = pd_drop(robot, duration, order=list(range(len(base["impacts_per_point"])))[::-1], law=law)
        shifted = pd_drop(robot, duration, drop=0.05 + 1e-9, law=law)
    else:
        reordered, shifted = ({**base, "impact_resets": -1, "liftoff_log": []} for _ in range(2))
    for r in (base, reordered, shifted):
        r.pop("liftoff_log")
    same_order = (base["impact_resets"] == reordered["impact_resets"] and
                  base["liftoffs"] == reordered["liftoffs"] and
                  float(np.max(np.abs(np.array(base["final_q"]) - np.array(reordered["final_q"])))) < 1e-6)
    same_height = (base["impact_resets"] == shifted["impact_resets"] and base["liftoffs"] == shifted["liftoffs"] and
                   float(np.max(np.abs(np.array(base["final_q"]) - np.array(shifted["final_q"])))) < 1e-6)
    rest = base["time_to_rest_s"]
    criteria = {
        "at_most_one_impact_per_point": max(base["impacts_per_point"].values()) <= 1,
        "no_zeno": base["zeno_events"] == 0,
        "no_liftoff_after_settling": rest is not None and base["liftoffs_after_rest"] == 0,
        "no_point_deeper_than_1mm": base["deepest_penetration_m"] <= 1e-3,
        "at_rest_before_1s": rest is not None and rest < duration,
        "energy_not_increasing_at_impacts": base["worst_relative_energy_change_at_impact"] <= ENERGY_ROUNDING_REL,
        "same_with_contacts_reordered": same_order,
        "same_with_drop_height_plus_1e-9m": same_height,
    }
    for r in (base, reordered, shifted):
        r.pop("final_q")
    figures = {"criteria_met": criteria, **base,
               "reordered": {k: reordered[k] for k in ("impact_resets", "liftoffs", "zeno_events", "time_to_rest_s")},
               "drop_plus_1e-9m": {k: shifted[k] for k in ("impact_resets", "liftoffs", "zeno_events",
                                                            "time_to_rest_s")}}
    return sum(not v for v in criteria.values()), figures


def _register_pd_drop(robot, what, short):
    def pd_drop_no_cycling():
        if short is None or full_runs():
            return pd_drop_violations(robot)
        duration, r = short, pd_drop_violations(robot, short, variants=False)
        return r[0], {"duration_s": duration, **r[1]}
    pd_drop_no_cycling.__doc__ = (
        f"{what} dropped 5 cm from the free-fall pose onto flat ground (mu = 1) under the standing joint PD law "
        "with q_unloaded = the free-fall pose (controllers/standing_pd.py), 1 ms control steps, 1 s, run three "
        "times (as listed, contact points in reverse order, drop height + 1e-9 m): the number of violated criteria "
        "of issue 18 (at most one impact per point, no Zeno event, no lift-off after the feet settled, no point "
        "deeper than 1 mm, kinetic energy below 1e-3 J before 1 s, no energy increase across an impact beyond "
        "ENERGY_ROUNDING_REL = 1e-9 of the kinetic energy before it, the same "
        "outcome in the other two runs). Details: impacts, Zeno events, lift-offs split by the centre of pressure, "
        "slips, time to rest, wall time." + (
            "" if short is None else
            f" By default (its three 1 s runs take 1-3 min) one run of {short:g} s only, which already violates the "
            "cycling criteria when they fail; all three 1 s runs with --full."))
    check(f"plant.{robot}.pd_drop_no_cycling", tolerance=0, unit="violations", slow=True,
          known_failure="issue 18: under this PD law the feet really roll and rock after the flat landing (the "
                        "post-impact motion and the law's damping pull the toes), and with every point held its "
                        "slowest closed-loop stance pole is -0.27 1/s (Cassie) / -0.09 1/s (Digit), far too slow "
                        "for rest before 1 s (scripts/pd_stance_poles.py; docs/plant.md, 'Drops under plain "
                        "joint PD')"
          )(pd_drop_no_cycling)


_register_pd_drop("cassie", "Cassie", 0.5)
_register_pd_drop("digit", "Digit", 0.3)
