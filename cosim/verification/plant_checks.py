"""Verification checks of the hybrid plant (plant/): model cross-checks against the independent symbolic
RABBIT model, impact-map invariants, event location, energy and constraint drift, and analytic benchmarks
built with the same core (rimless wheel, compass gait, block on an incline, stick-slip onset, bouncing ball).
"""
from __future__ import annotations

import math

import numpy as np

from cosim.verification.registry import check

N_RANDOM = 100  # random states for the model cross-checks


def _plant(*args, **kw):
    import plant
    return plant.Plant(*args, **kw)


def _symbolic():
    from models.rabbit_symbolic import RabbitModel
    return RabbitModel.from_toml()


# ------------------------------------------------------------------------------------------- model vs symbolic

@check("plant.rabbit.mass_matrix_vs_symbolic", tolerance=1e-10, unit="rel", equations=("(A.1)",))
def mass_matrix_vs_symbolic():
    """max |D_plant(q) - D_sym(q)| / max |D_sym(q)| over 100 random states (Simbody vs CasADi Lagrangian)."""
    from plant.scenarios import rabbit_random_states
    p, sym = _plant("rabbit"), _symbolic()
    err = 0.0
    for q, _ in rabbit_random_states(N_RANDOM, seed=11):
        Ds = np.asarray(sym.mass_matrix(q))
        err = max(err, np.abs(p.mass_matrix(q) - Ds).max() / np.abs(Ds).max())
    return err, {"states": N_RANDOM}


@check("plant.rabbit.bias_vs_symbolic", tolerance=1e-10, unit="rel")
def bias_vs_symbolic():
    """max |h_plant - (C dq + G)_sym| / max |(C dq + G)_sym| over 100 random states (A.1)."""
    from plant.scenarios import rabbit_random_states
    p, sym = _plant("rabbit"), _symbolic()
    err = 0.0
    for q, dq in rabbit_random_states(N_RANDOM, seed=12):
        hs = np.asarray(sym.coriolis_vector(q, dq)).ravel() + np.asarray(sym.gravity_vector(q)).ravel()
        err = max(err, np.abs(p.bias(q, dq) - hs).max() / np.abs(hs).max())
    return err, {"states": N_RANDOM}


# ------------------------------------------------------------------------------------------- impact map

def _rabbit_impacts(n=50, seed=3, terrain=None):
    """Impact map at random RABBIT heel strikes; default terrain: high friction (mu = 10), the thesis's
    no-slip assumption (iii) below (A.3)."""
    from plant.scenarios import rabbit_pre_impact_states
    p = _plant("rabbit", terrain=terrain if terrain is not None else {"kind": "flat", "mu": 10.0})
    out = []
    for q, dq in rabbit_pre_impact_states(p, n, seed=seed):
        r = p.impact_map(q, dq, ["right_foot"], modes={"left_foot": "stick"})
        out.append((q, dq, r))
    return p, out


@check("plant.impact.new_stance_velocity_zero", tolerance=1e-12, unit="m/s")
def impact_new_stance_velocity_zero():
    """max |v_new_stance^+| after the generalised impact (A.3) at 50 random RABBIT heel strikes."""
    p, res = _rabbit_impacts()
    v = max(np.linalg.norm(p.contact_jacobian("right_foot", q) @ r["u_plus"]) for q, _, r in res)
    return v, {"impacts": len(res)}


@check("plant.impact.angular_momentum_about_impact_point", tolerance=1e-10, unit="rel", equations=("(A.3)",))
def impact_angular_momentum():
    """max |L^+ - L^-| / |L^-| about the impact point (the only impulse acts there) at 50 heel strikes."""
    p, res = _rabbit_impacts()
    err = 0.0
    for q, dq, r in res:
        c = p.contact_position("right_foot", q)
        Lm = p.angular_momentum(c, q, dq)[1]
        Lp = p.angular_momentum(c, q, r["u_plus"])[1]
        err = max(err, abs(Lp - Lm) / abs(Lm))
    return err, {"impacts": len(res)}


@check("plant.impact.energy_not_increasing", tolerance=0.0, unit="rel", equations=("(A.3)",))
def impact_energy_not_increasing():
    """max (T^+ - T^-) / T^- over 50 heel strikes and 40 friction-limited ones: must be <= 0."""
    worst = -math.inf
    for terrain in (None, {"kind": "flat", "mu": 0.15}):
        p, res = _rabbit_impacts(n=50 if terrain is None else 40, terrain=terrain)
        for q, dq, r in res:
            Tm, Tp = p.kinetic_energy(q, dq), p.kinetic_energy(q, r["u_plus"])
            worst = max(worst, (Tp - Tm) / Tm)
    return worst, {"max_relative_change": worst}


def impulse_cone_violation(result: dict, mu: float) -> tuple[float, int, int]:
    """Of one impact map result on flat ground: (largest cone violation relative to P_n, impulses, slipping
    impulses); a sticking impulse must satisfy |P_t| <= mu P_n, a slipping one |P_t| = mu P_n, and P_n >= 0."""
    viol, n_all, n_slip = 0.0, 0, 0
    for P, mode in zip(result["impulse"], result["impact_mode"]):
        if mode == "free":
            continue
        n_all += 1
        Pn, Pt = P[2], float(np.hypot(P[0], P[1]))
        if Pn < 0:
            viol = max(viol, 1.0)
        elif mode == "stick":
            viol = max(viol, (Pt - mu * Pn) / Pn)
        else:
            n_slip += 1
            viol = max(viol, abs(Pt - mu * Pn) / Pn)
    return viol, n_all, n_slip


@check("plant.impact.impulse_in_cone_or_slipping", tolerance=1e-12, unit="rel", equations=("(A.3)",))
def impact_impulse_in_cone():
    """Cone violation of the impact impulses at heel strikes on mu in {0.1, 0.2, 0.4, 1.0}: a sticking impulse
    must satisfy |P_t| <= mu P_n, a slipping one lie on the cone |P_t| = mu P_n; P_n >= 0. Value: the largest
    violation relative to P_n; details count the slipping impacts (there must be some)."""
    viol, n_slip, n_all = 0.0, 0, 0
    for mu in (0.1, 0.2, 0.4, 1.0):
        p, res = _rabbit_impacts(n=25, seed=5, terrain={"kind": "flat", "mu": mu})
        for q, dq, r in res:
            v, a, s = impulse_cone_violation(r, mu)
            viol, n_all, n_slip = max(viol, v), n_all + a, n_slip + s
    if n_slip == 0:
        raise AssertionError("no slipping impact in the sample: the check would not test the cone")
    return viol, {"impacts": n_all, "slipping": n_slip}


@check("plant.impact.old_stance_lifts_off", tolerance=0.0, unit="m/s", compare=">=", equations=("(A.3)",))
def impact_old_stance_lifts_off():
    """min normal velocity of the old stance foot after the heel strike (it is released: no pulling impulse),
    over 50 random RABBIT heel strikes; must be >= 0 (it leaves the ground)."""
    p, res = _rabbit_impacts()
    vmin, released = math.inf, 0
    for q, _, r in res:
        released += 1 in r["released"] or r["impact_mode"][1] == "free"
        if np.linalg.norm(r["impulse"][1]) != 0.0:
            return -math.inf, {"reason": "old stance foot received an impulse"}
        vmin = min(vmin, (p.contact_jacobian("left_foot", q) @ r["u_plus"])[2])
    return vmin, {"impacts": len(res), "released": released}


@check("plant.impact.matches_symbolic", tolerance=1e-9, unit="rad/s")
def impact_matches_symbolic():
    """max |x^+_plant - x^+_sym| of the impact (A.3) followed by the relabelling (A.4), 50 heel strikes."""
    p, res = _rabbit_impacts()
    sym = _symbolic()
    err = 0.0
    for q, dq, r in res:
        dqp_sym, _ = sym.impact(q, dq, "right")
        qs, dqs = sym.reset(q, np.asarray(dqp_sym).ravel())
        qp, dqp = sym.reset(q, r["u_plus"])  # the same relabelling of the plant's post-impact state
        err = max(err, np.abs(np.asarray(dqp) - np.asarray(dqs)).max(), np.abs(np.asarray(qp) - np.asarray(qs)).max())
    return err, {"impacts": len(res)}


# ------------------------------------------------------------------------------------------- events, drift

def _rabbit_flight_state():
    q = np.array([0.0, 1.1, 0.1, np.pi - 0.3, 0.4, np.pi + 0.2, 0.1])
    dq = np.array([0.4, -0.3, 0.5, -1.0, 0.8, 0.6, -0.5])
    return q, dq


@check("plant.events.touchdown_time_vs_bisection", tolerance=1e-9, unit="s")
def touchdown_time_vs_bisection():
    """|t_touchdown (CVODE root) - t_bisection|: RABBIT falls passively; the reference re-integrates from the
    initial state with contacts disabled at rtol 1e-12 and bisects on the sign of the first foot's height."""
    q0, dq0 = _rabbit_flight_state()
    p = _plant("rabbit", rtol=1e-12, atol=1e-12)
    p.set_state(q0, dq0)
    ev = p.advance(2.0, stop_on=["touchdown"])
    td = [e for e in ev if e.kind == "touchdown"]
    if not td:
        raise AssertionError("no touchdown within 2 s")
    t_td, foot = td[0].t, p.contact_names[td[0].contact]
    ref = _plant("rabbit", rtol=1e-12, atol=1e-12)
    for c in ref.contact_names:
        ref.set_contact_enabled(c, False)

    def height(t):
        ref.set_state(q0, dq0)
        ref.advance(t)
        return ref.contact_position(foot)[2]

    lo, hi = 0.0, 2.0
    while height(hi) > 0:
        hi *= 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if height(mid) > 0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-13:
            break
    return abs(t_td - 0.5 * (lo + hi)), {"t_touchdown": t_td, "t_bisection": 0.5 * (lo + hi), "foot": foot}


def _pinned_rabbit(**options):
    """RABBIT pinned at its left foot (bilateral stance contact), right foot disabled: passive, sticking
    stance that never lifts off."""
    import plant
    spec = plant.load_robot("rabbit")
    cs = list(spec.contacts)
    cs[0].enabled = False
    cs[1].bilateral = True
    spec.contacts = cs
    p = plant.Plant(spec, **options)
    q = np.array([0.0, 0.0, 0.15, np.pi - 0.3, 0.3, np.pi + 0.2, 0.1])
    q[:2] -= p.contact_position("left_foot", q)[[0, 2]]
    dq = np.array([0.0, 0.0, 0.3, -0.8, 0.5, 0.2, -0.2])
    J = p.contact_jacobian("left_foot", q)[[0, 2]]
    dq[:2] = np.linalg.solve(J[:, :2], -J[:, 2:] @ dq[2:])
    p.set_state(q, dq)
    return p


@check("plant.energy.passive_drift", tolerance=1e-8, unit="rel", equations=("(A.1)", "(A.2)"))
def energy_passive_drift():
    """max |E(t) - E(0)| / E(0) over 5 s of passive motion, in flight (contacts disabled, rtol 1e-12) and in a
    sticking stance (pinned foot, rtol 1e-13), no friction loss, no torques."""
    worst, details = 0.0, {}
    q0, dq0 = _rabbit_flight_state()
    p = _plant("rabbit", rtol=1e-12, atol=1e-12)
    for c in p.contact_names:
        p.set_contact_enabled(c, False)
    q0 = q0.copy()
    q0[1] += 200.0  # high enough for 5 s of free fall with E > 0 throughout
    p.set_state(q0, dq0)
    # The chaotic pinned stance needs rtol 1e-13 for margin under the bar (1e-12 gives 5.5e-9).
    for name, pl in (("flight", p), ("stance", _pinned_rabbit(rtol=1e-13, atol=1e-13, baumgarte_omega=0.0))):
        E0 = pl.energy()
        d = 0.0
        for k in range(1, 101):
            pl.advance(0.05 * k)
            d = max(d, abs(pl.energy() - E0) / abs(E0))
        details[name] = d
        worst = max(worst, d)
    return worst, details


@check("plant.constraint.drift", tolerance=1e-9, unit="m", equations=("(A.2)",))
def constraint_drift():
    """Max distance of the stance point from its anchor over 5 s of passive pinned stance at rtol = atol =
    1e-11 with Baumgarte stabilisation (omega = 20 rad/s), sampled at every CVODE step. Details: the same at
    rtol 1e-10, at the default tolerances (1e-8 / 1e-9), and without stabilisation."""
    out = {}
    for name, opts in (("rtol1e-11", dict(rtol=1e-11, atol=1e-11)), ("rtol1e-10", dict(rtol=1e-10, atol=1e-10)),
                       ("default_tolerances", {}),
                       ("rtol1e-10_no_baumgarte", dict(rtol=1e-10, atol=1e-10, baumgarte_omega=0.0))):
        p = _pinned_rabbit(**opts)
        p.reset_constraint_drift()
        p.advance(5.0)
        out[name] = p.max_constraint_drift
    return out["rtol1e-11"], out


# ------------------------------------------------------------------------------------------- analytic benchmarks

@check("plant.benchmark.rimless_wheel", tolerance=1.0, unit="bar")
def rimless_wheel():
    """Rimless wheel (8 massless spokes, l = 1 m, hub 1 kg with inertia 1e-4 kg m^2, slope 0.08 rad): value =
    max(rate error / 1e-6 relative, step length error / 1e-9 m), i.e. the fraction of the bar used."""
    from plant.scenarios import rimless_wheel_fixed_point, rimless_wheel_run
    rates, feet, _ = rimless_wheel_run(steps=45, rtol=1e-12, atol=1e-12)
    w_ref = rimless_wheel_fixed_point(1e-4)
    rate_err = abs(rates[-1] - w_ref) / w_ref
    steps = np.linalg.norm(np.diff(feet, axis=0), axis=1)[-10:]
    step_err = np.abs(steps - 2 * math.sin(math.pi / 8)).max()
    return max(rate_err / 1e-6, step_err / 1e-9), {
        "rate": rates[-1], "rate_analytic": w_ref, "rate_rel_error": rate_err,
        "rate_analytic_zero_inertia": rimless_wheel_fixed_point(0.0), "step_length_error_m": step_err}


@check("plant.benchmark.compass_gait", tolerance=1e-4, unit="s")
def compass_gait():
    """|T - 0.73446 s| for the passive compass gait limit cycle (m = 5 kg at 0.5 m, M = 10 kg, l = 1 m,
    slope 0.0525 rad); fixed point by Newton (fsolve) on the Poincare map, eigenvalues by finite differences."""
    from scipy.optimize import fsolve
    from plant.scenarios import compass_gait_plant, compass_gait_step
    p = compass_gait_plant(rtol=1e-11, atol=1e-11, max_num_steps=20000)

    def f(s):
        try:
            return compass_gait_step(p, s)[0] - s
        except RuntimeError:  # no heel strike from this trial point (it fell): push Newton back
            return np.full(3, 1e3)

    # Newton needs a start in the narrow basin of the long-period cycle (plain map iteration from generic
    # states falls); the period and fixed point below come from the simulation.
    s = fsolve(f, [0.27, 1.09, 0.38], xtol=1e-12)
    s1, T = compass_gait_step(p, s)
    h = 1e-6
    Jac = np.column_stack([(compass_gait_step(p, s + h * e)[0] - compass_gait_step(p, s - h * e)[0]) / (2 * h)
                           for e in np.eye(3)])
    eig = np.linalg.eigvals(Jac)
    return abs(T - 0.73446), {"period": T, "fixed_point(alpha, w_stance, w_swing)": s.tolist(),
                              "residual": float(np.abs(s1 - s).max()),
                              "poincare_eigenvalues": [complex(e).__repr__() for e in eig]}


@check("plant.friction.block_on_incline", tolerance=1e-9, unit="m/s^2")
def block_on_incline():
    """Block on a 0.3 rad incline: mu = 0.2 < tan a slides with a = g (sin a - mu cos a); mu = 0.5 > tan a
    sticks. Value: max(|a_measured - a_analytic|, apparent acceleration 2 s / t^2 of the sticking block)."""
    a, g, T = 0.3, 9.81, 1.0
    out = {}
    for mu in (0.2, 0.5):
        p = _plant("block", terrain={"kind": "slope", "k_x": math.tan(a), "mu": mu}, rtol=1e-12, atol=1e-12)
        p.set_state([0, 0, 0], [0, 0, 0])
        x0 = p.contact_position("bottom")
        p.advance(T)
        s = np.linalg.norm(p.contact_position("bottom") - x0)
        out[mu] = (2 * s / T ** 2, p.modes()["bottom"])
    a_ref = g * (math.sin(a) - 0.2 * math.cos(a))
    err_slide = abs(out[0.2][0] - a_ref)
    if out[0.2][1] != "slip" or out[0.5][1] != "stick":
        raise AssertionError(f"modes: mu 0.2 -> {out[0.2][1]} (want slip), mu 0.5 -> {out[0.5][1]} (want stick)")
    return max(err_slide, out[0.5][0]), {"a_measured": out[0.2][0], "a_analytic": a_ref,
                                         "sticking_apparent_accel": out[0.5][0]}


@check("plant.friction.stick_slip_onset", tolerance=1e-9, unit="s")
def stick_slip_onset():
    """Block (1 kg) on flat ground, mu = 0.5, pulled horizontally by F = k t, k = 2 N/s: slip must start when
    |lambda_t| = mu lambda_n, i.e. at t* = mu m g / k. Value |t_slip - t*|."""
    mu, k, m, g = 0.5, 2.0, 1.0, 9.81
    p = _plant("block", terrain={"kind": "flat", "mu": mu}, rtol=1e-12, atol=1e-12)
    p.set_state([0, 0, 0], [0, 0, 0])
    p.push("block", force=[0, 0, 0], rate=[k, 0, 0])
    ev = p.advance(4.0, stop_on=["stick_to_slip"])
    sl = [e for e in ev if e.kind == "stick_to_slip"]
    if not sl:
        raise AssertionError(f"no stick-to-slip event; modes {p.modes()}")
    t_ref = mu * m * g / k
    return abs(sl[0].t - t_ref), {"t_slip": sl[0].t, "t_analytic": t_ref}


@check("plant.zeno.bouncing_ball", tolerance=1e-6, unit="s")
def bouncing_ball():
    """Ball dropped from 1 m, restitution 0.5: |t_rest - t_inf|, t_inf = t1 (1 + 2e/(1-e)), t1 = sqrt(2h/g);
    the ball must then stay in contact (checked at t = 3 s)."""
    g, e, h = 9.81, 0.5, 1.0
    # The height is near 0 m at every bounce, so the absolute tolerance sets the position accuracy that the
    # ever shorter flights are resolved with (1e-12 m would shift each touchdown by 1e-12 / v).
    p = _plant("bouncing_ball", rtol=1e-12, atol=1e-14)
    p.set_state([0, h, 0], [0, 0, 0])
    ev = p.advance(3.0)
    zeno = [x for x in ev if x.kind == "zeno"]
    if not zeno:
        raise AssertionError("no Zeno detection")
    if p.modes()["bottom"] != "stick" or abs(p.q[1]) > 1e-9:
        raise AssertionError(f"the ball did not stay in contact: mode {p.modes()}, z = {p.q[1]}")
    t1 = math.sqrt(2 * h / g)
    t_inf = t1 * (1 + 2 * e / (1 - e))
    n_imp = sum(x.kind == "impact" for x in ev)
    return abs(zeno[0].t - t_inf), {"t_rest": zeno[0].t, "t_zeno_analytic": t_inf, "impacts": n_imp}
