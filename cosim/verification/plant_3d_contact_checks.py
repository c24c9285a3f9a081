"""Contact of the 3D plant (Cassie, Digit) with the ground: standing, drop landings, and the impact-map
invariants of ``plant_checks.py`` at single-point and flat-footed touchdowns of the 3D robots.

Standing starts at the robot's static equilibrium on its terrain (:func:`equilibrium`, from
``controllers/standing.py``) and holds it with the joint PD gains of ``controllers/standing_pd.py`` (the MuJoCo
benchmark's) about that equilibrium plus its torques as feedforward (``standing_pd.standing_controller``; balance
terms: ``standing_pd.PLANT_BALANCE``), torques recomputed every control step (1 ms, held in between: CVODE
restarts at every step). The impact checks use the kinematic standing pose of ``standing_pd.STANDING``
(``controllers.standing.standing_state``: loops closed, soles flat, CoM over the feet).

* ``plant.cassie.standing_equilibrium``: the plant's accelerations at the equilibrium (flat and 5 degrees).
* ``plant.{cassie,digit}.stands_{flat,slope5}``: 2 s (10 s with --full) on flat ground or a 5 degree slope, mu = 0.8; value = the number
  of violated conditions (no fall, no slip, friction ratio below mu, no contact event after the start).
* ``plant.{cassie,digit}.drop_landing``: dropped from 5 cm, mu = 1, under the landing controller of
  ``controllers/landing.py`` (``landing.landing_controller``); value = the number of violated conditions (both feet
  land on all their points, no slip, mechanical energy never increases across an impact, at rest by the end).
* ``plant.{cassie,digit}.impact.*``: one contact point of the standing robot strikes the ground while the
  others are in the air (single-point touchdown, sticking impact at mu = 10): new contact velocity zero,
  angular momentum about the impact point conserved, kinetic energy not increasing, impulse in the cone (mu in
  {0.1, 0.3, 1}: slipping impacts must occur); and every point struck at once (flat-footed landing).
"""
from __future__ import annotations

import math

import numpy as np

from controllers.landing import landing_controller
from controllers.standing import standing_guess, standing_state
from controllers.standing_pd import CONTROL_DT, STANDING, standing_controller

from .plant_checks import impulse_cone_violation
from .registry import check, count


# ------------------------------------------------------------------------------------------- single-point impacts

def _tilted_touchdowns(robot: str, n: int, seed: int, terrain=None, reflected_inertia=None):
    """``n`` single-point touchdowns of ``robot``: the standing pose tilted by a random small roll and pitch
    (2-6 degrees) so that one contact point is lowest, lowered until that point touches (gap 0, the others
    above), with random loop-consistent speeds (joints 0.5 rad/s, base 0.3 m/s, 0.5 rad/s) and the base
    moving down so the point approaches at 0.2-1 m/s. Returns the plant and (q, u, contact name)."""
    import plant
    from controllers.standing import loop_closures
    p = plant.Plant(robot, terrain=terrain if terrain is not None else {"kind": "flat", "mu": 10.0},
                    reflected_inertia=reflected_inertia)
    q0, _ = standing_state(p, robot)
    names = p.core.coordinate_names
    iq, iz = names.index("qw"), names.index("z")
    iw, iv = p.core.speed_names.index("wx"), p.core.speed_names.index("vx")
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        roll, pitch = rng.choice([-1, 1], 2) * rng.uniform(0.035, 0.105, 2)
        cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
        q = q0.copy()
        q[iq:iq + 4] = [cr * cp, sr * cp, cr * sp, -sr * sp]  # R = Ry(pitch) Rx(roll)
        z = [p.contact_position(c, q)[2] - s.radius for c, s in zip(p.contact_names, p.spec.contacts)]
        k = int(np.argmin(z))
        if sorted(z)[1] - z[k] < 1e-3:  # a second point within 1 mm: not a single-point touchdown
            continue
        q[iz] -= z[k]
        u = np.zeros(p.core.nu)
        u[[p.core.speed_names.index(j) for j in p.actuated_joints]] = rng.normal(scale=0.5, size=len(p.actuated_joints))
        u[iw:iw + 3] = rng.normal(scale=0.5, size=3)
        u[iv:iv + 3] = rng.normal(scale=0.3, size=3)
        A = loop_closures(p, q)[1]
        if len(A):  # project onto the loop-consistent speeds
            _, sv, Vt = np.linalg.svd(A)
            N = Vt[int(np.sum(sv > 1e-9 * sv[0])):].T
            u = N @ (N.T @ u)
        c = p.contact_names[k]
        vn = (p.contact_jacobian(c, q) @ u)[2]
        u[iv + 2] -= rng.uniform(0.2, 1.0) + vn  # base moving down: the point approaches
        if len(A):
            u = N @ (N.T @ u)
        if (p.contact_jacobian(c, q) @ u)[2] > -0.05:
            continue
        out.append((q, u, c))
    return p, out


def _impact_results(robot, **kw):
    p, cases = _tilted_touchdowns(robot, **kw)
    return p, [(q, u, c, p.impact_map(q, u, [c])) for q, u, c in cases]


def _new_contact_velocity(robot):
    """Sticking impacts: |v^+| of the point; slipping ones (the sticking impulse would pull or leave the cone):
    its normal velocity v_n^+. Most impacts must stick (else the check would not test (A.3))."""
    p, res = _impact_results(robot, n=30, seed=31)
    v, n_stick = 0.0, 0
    for q, _, c, r in res:
        vp = p.contact_jacobian(c, q) @ r["u_plus"]
        if r["impact_mode"][p.contact_names.index(c)] == "stick":
            n_stick += 1
            v = max(v, float(np.linalg.norm(vp)))
        else:
            v = max(v, abs(vp[2]))
    if n_stick < 20:
        raise AssertionError(f"only {n_stick} of {len(res)} impacts stick at mu = 10")
    return v, {"impacts": len(res), "sticking": n_stick}


def _angular_momentum(robot):
    # The rotor inertia of the file (armature: I_r N^2 on D's diagonal, the rotors' own angular momentum about
    # other axes neglected, as MuJoCo's armature) is not a body's angular momentum: the property is that of the
    # rigid-body model, checked without it.
    p, res = _impact_results(robot, n=30, seed=32, reflected_inertia=False)
    err = 0.0
    for q, u, c, r in res:
        x = p.contact_position(c, q)
        Lm, Lp = p.angular_momentum(x, q, u), p.angular_momentum(x, q, r["u_plus"])
        err = max(err, np.linalg.norm(Lp - Lm) / np.linalg.norm(Lm))
    return err, {"impacts": len(res)}


def _energy(robot):
    worst = -math.inf
    for mu, seed in ((10.0, 33), (0.2, 34)):
        p, res = _impact_results(robot, n=20, seed=seed, terrain={"kind": "flat", "mu": mu})
        for q, u, c, r in res:
            Tm, Tp = p.kinetic_energy(q, u), p.kinetic_energy(q, r["u_plus"])
            worst = max(worst, (Tp - Tm) / Tm)
    return worst, {"max_relative_change": worst, "impacts": 40}


def _cone(robot):
    viol, n_slip, n_all = 0.0, 0, 0
    for mu in (0.1, 0.3, 1.0):
        p, res = _impact_results(robot, n=15, seed=35, terrain={"kind": "flat", "mu": mu})
        for q, u, c, r in res:
            v, a, s = impulse_cone_violation(r, mu)
            viol, n_all, n_slip = max(viol, v), n_all + a, n_slip + s
    if n_slip == 0:
        raise AssertionError("no slipping impact in the sample: the check would not test the cone")
    return viol, {"impacts": n_all, "slipping": n_slip}


def _flat_strikes(robot: str, n: int = 20, seed: int = 36):
    """Flat-footed landings: the free-fall standing pose with every contact sphere touching the ground, the whole
    robot moving rigidly (base velocity down 0.5-1.5 m/s, horizontal +-0.2 m/s, angular velocity +-0.2 rad/s about
    the CoM's vertical only, so that every point approaches), all points struck at once, mu = 1. Returns the
    worst post-impact point velocity (sticking points: |v|, slipping: |v_n|), the most negative normal impulse
    relative to the largest, the worst relative energy change and the number of sticking impacts."""
    import plant
    p = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0})
    q = standing_guess(p, robot)
    sn = p.core.speed_names
    iw, iv = sn.index("wx"), sn.index("vx")
    rng = np.random.default_rng(seed)
    com = p.com(q, np.zeros(p.core.nu))
    worst_v, worst_pn, worst_de, n_stick, n_pts = 0.0, 0.0, -math.inf, 0, 0
    for _ in range(n):
        u = np.zeros(p.core.nu)
        wz = rng.uniform(-0.2, 0.2)
        v = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), -rng.uniform(0.5, 1.5)])
        u[iw:iw + 3] = [0.0, 0.0, wz]
        # Simbody Free: world-frame angular velocity and origin velocity; rigid motion about the CoM
        origin = np.asarray(q[p.core.coordinate_names.index("x"):p.core.coordinate_names.index("x") + 3])
        u[iv:iv + 3] = v + np.cross([0.0, 0.0, wz], origin - com)
        r = p.impact_map(q, u, p.contact_names)
        Pn = np.array([imp[2] for imp in r["impulse"]])
        worst_pn = min(worst_pn, float(Pn.min() / Pn.max()))
        for c, mode in zip(p.contact_names, r["impact_mode"]):
            vp = p.contact_jacobian(c, q) @ r["u_plus"]
            n_pts += 1
            if mode == "stick":
                n_stick += 1
                worst_v = max(worst_v, float(np.linalg.norm(vp)))
            else:
                worst_v = max(worst_v, abs(float(vp[2])))
        Tm, Tp = p.kinetic_energy(q, u), p.kinetic_energy(q, r["u_plus"])
        worst_de = max(worst_de, (Tp - Tm) / Tm)
    return worst_v, {"landings": n, "points_struck": n_pts, "sticking": n_stick,
                     "most_negative_normal_impulse_rel": worst_pn, "max_relative_energy_change": worst_de}


for _robot in ("cassie", "digit"):
    def _register_flat(robot):
        @check(f"plant.{robot}.impact.flat_landing_all_points", tolerance=1e-10, unit="m/s", equations=("(A.3)",))
        def flat_landing_all_points():
            """20 flat-footed landings (every contact point struck at once, rigid approach 0.5-1.5 m/s, mu = 1):
            the largest post-impact velocity of a struck point (sticking: |v^+|, slipping: |v_n^+|); every normal
            impulse must be >= 0 and the kinetic energy must not increase (else the check raises)."""
            v, det = _flat_strikes(robot)
            if det["most_negative_normal_impulse_rel"] < -1e-12:
                raise AssertionError(f"a pulling normal impulse: {det}")
            if det["max_relative_energy_change"] > 0:
                raise AssertionError(f"kinetic energy increased: {det}")
            return v, det

    _register_flat(_robot)


for _robot in ("cassie", "digit"):
    def _register(robot):
        @check(f"plant.{robot}.impact.new_contact_velocity_zero", tolerance=1e-10, unit="m/s")
        def new_contact_velocity_zero():
            """Velocity of the touching point after the impact map (A.3) generalised, 30 single-point touchdowns
            of the tilted standing robot (loops closed through the impact), mu = 10: a sticking impact stops the
            point (|v^+|), a slipping one its normal motion (|v_n^+|). The largest."""
            return _new_contact_velocity(robot)

        @check(f"plant.{robot}.impact.angular_momentum_about_impact_point", tolerance=1e-10, unit="rel",
               equations=("(A.3)",))
        def angular_momentum_about_impact_point():
            """max |L^+ - L^-| / |L^-| about the touching point (the only external impulse acts there; loop
            impulses are internal) over 30 single-point touchdowns, rigid-body model (no rotor inertia)."""
            return _angular_momentum(robot)

        @check(f"plant.{robot}.impact.energy_not_increasing", tolerance=0.0, unit="rel", equations=("(A.3)",))
        def energy_not_increasing():
            """max (T^+ - T^-) / T^- over 20 sticking (mu = 10) and 20 friction-limited (mu = 0.2) single-point
            touchdowns, rotor inertia on: must be <= 0."""
            return _energy(robot)

        @check(f"plant.{robot}.impact.impulse_in_cone_or_slipping", tolerance=1e-12, unit="rel", equations=("(A.3)",))
        def impulse_in_cone_or_slipping():
            """Cone violation of the impulses of 45 single-point touchdowns at mu in {0.1, 0.3, 1}: sticking
            |P_t| <= mu P_n, slipping |P_t| = mu P_n, P_n >= 0 (relative to P_n); slipping impacts must occur."""
            return _cone(robot)

    _register(_robot)


# ------------------------------------------------------------------------------------------- landing and standing
# Standing starts at the static equilibrium of the robot on its terrain (controllers/standing.py: loops closed,
# soles on the terrain, springs deflected by the load, the load centred between toe and heel) and holds it with
# the joint PD law of controllers/standing_pd.py about that equilibrium plus its torques as feedforward. The
# pelvis-pitch term that the MuJoCo benchmark gives its Cassie (-1500 N m/rad on the foot motors) is left out
# on this plant: with rigid contacts it makes the closed loop unstable (measured: kinetic energy growing from
# 1e-23 J to 1 J within 1.2 s of standing on the 5 degree slope; MuJoCo's compliant, damped contact hides it);
# the pelvis-roll term is kept.
REST_KE = 1e-3  # J: "at rest" below this kinetic energy


def _terrain(slope_deg: float, mu: float) -> dict:
    if slope_deg:
        return {"kind": "slope", "k_x": math.tan(math.radians(slope_deg)), "mu": mu}
    return {"kind": "flat", "mu": mu}


def equilibrium(robot: str, slope_deg: float = 0.0, mu: float = 0.8, fixed: dict | None = None):
    """(plant, static equilibrium) of ``robot`` standing on flat ground or a slope (``fixed``: held joints that
    override ``STANDING``'s, as ``controllers.standing.standing_state``)."""
    import plant
    from controllers.standing import static_equilibrium
    p = plant.Plant(robot, terrain=_terrain(slope_deg, mu))
    return p, static_equilibrium(p, standing_guess(p, robot, slope_deg, fixed), STANDING[robot]["feet"])


def contact_run(robot: str, duration: float, drop: float = 0.0, slope_deg: float = 0.0, mu: float = 1.0,
                wall_limit: float = math.inf, fixed: dict | None = None):
    """Run ``robot`` for ``duration`` s (or ``wall_limit`` s of wall time): from the static equilibrium under the
    standing controller (drop = 0), or from the free-fall pose (springs at rest, u = 0) ``drop`` m above the
    ground under the landing controller; returns the measured quantities (``fixed``: as :func:`equilibrium`)."""
    import time
    from controllers.standing import terrain_normal
    p, eq = equilibrium(robot, slope_deg, mu, fixed)
    if drop > 0:
        q0 = standing_guess(p, robot, slope_deg, fixed)
        q0[p.core.coordinate_names.index("z")] += drop
        ctl = landing_controller(p, robot, eq, q0)
    else:
        q0 = eq.q.copy()
        ctl = standing_controller(p, robot, eq)
    # at the equilibrium every point sticks (set together: a sole's corners share the load)
    p.set_torques(ctl.torques(q0, np.zeros(p.core.nu)) if drop == 0 else ctl.flight.torques(q0, np.zeros(p.core.nu)))
    p.set_state(q0, np.zeros(p.core.nu), modes=None if drop > 0 else {c: "stick" for c in p.contact_names})
    p.core.clear_event_log()
    feet = STANDING[robot]["feet"]
    iz = p.core.coordinate_names.index("z")
    z0, zmin, ratio, t_rest, all_down = q0[iz], q0[iz], 0.0, None, None
    t0 = time.perf_counter()
    while p.t < duration - 1e-9 and time.perf_counter() - t0 < wall_limit:
        ctl.step(CONTROL_DT)
        z = p.q[iz]
        zmin = min(zmin, z)
        modes = p.modes()
        d = p.core.dynamics()
        for i, name in enumerate(p.contact_names):
            if modes[name] == "stick" and d["lambda_n"][i] > 0:
                f = np.asarray(d["force"][i])
                n = terrain_normal(p, p.contact_position(name))
                fn = float(f @ n)
                ratio = max(ratio, float(np.linalg.norm(f - fn * n)) / fn / mu)
        down = all(modes[c] != "free" for foot in feet for c in foot)
        if down and all_down is None:
            all_down = p.t
        ke = p.kinetic_energy()
        if ke < REST_KE and down:
            t_rest = p.t if t_rest is None else t_rest
        else:
            t_rest = None
        if z < 0.5 * z0:
            break
    dE = [tp - tm for _, tm, tp in p.core.impact_energies]
    kinds = [e.kind for e in p.event_log]
    changes = [e.kind for e in p.event_log if e.t > 0.0 and e.kind != "warning"]
    out = {"simulated_s": p.t, "wall_s": time.perf_counter() - t0, "impacts": p.impact_count,
           "events": len(changes), "event_kinds": sorted(set(changes)), "zeno_events": kinds.count("zeno"),
           "slip_events": kinds.count("stick_to_slip"), "liftoff_events": kinds.count("liftoff"),
           "worst_energy_increase_J": max(dE) if dE else 0.0, "impact_energy_changes_J": dE,
           "all_points_down_at_s": all_down, "time_to_rest_s": t_rest, "worst_friction_ratio_over_mu": ratio,
           "pelvis_drop_m": z0 - zmin, "fell": bool(p.q[iz] < 0.5 * z0), "final_kinetic_energy_J": p.kinetic_energy(),
           "equilibrium_joint_deviation_rad": eq.joint_deviation, "integrator": p.core.integrator_stats()}
    if drop > 0:
        s = ctl.lqr.stance
        out.update({"stance_dof": s.m, "stance_dof_dropped": s.dropped,
                    "lqr_slowest_pole_re": float(np.max(np.real(ctl.lqr.poles))),
                    "filter_solves": ctl.safety.solves, "filter_active": ctl.safety.active,
                    "filter_fallbacks": dict(ctl.safety.fallbacks)})
    return out


def drop_landing(robot: str, duration: float = 1.5, wall_limit: float = math.inf):
    """plant.<robot>.drop_landing: dropped from 5 cm at mu = 1 under the landing controller. Value: the number of
    violated conditions (all points down, no slip, no energy increase across an impact, at rest at the end, no
    fall)."""
    r = contact_run(robot, duration, drop=0.05, mu=1.0, wall_limit=wall_limit)
    bad = [r["all_points_down_at_s"] is None, r["slip_events"] > 0, r["worst_energy_increase_J"] > 0,
           r["time_to_rest_s"] is None, r["fell"], r["simulated_s"] < duration - 1e-9]
    return sum(bad), r


def stands(robot: str, duration: float = 10.0, slope_deg: float = 0.0, wall_limit: float = math.inf):
    """plant.<robot>.stands_{flat,slope5} on flat ground or a slope (k_x = tan(slope)), mu = 0.8. Value: the number of
    violated conditions (no fall, no slip, friction ratio below mu, no contact event, the whole duration)."""
    r = contact_run(robot, duration, slope_deg=slope_deg, mu=0.8, wall_limit=wall_limit)
    bad = [r["fell"], r["slip_events"] > 0, r["worst_friction_ratio_over_mu"] > 1.0, r["events"] > 0,
           r["simulated_s"] < duration - 1e-9]
    return sum(bad), r


@check("plant.cassie.standing_equilibrium", tolerance=1e-7, unit="1/s^2")
def cassie_standing_equilibrium():
    """The static equilibrium of controllers/standing.py (flat ground and a 5 degree slope) handed to the plant:
    set_state(q*, 0) and set_torques(tau*) must give zero accelerations (the largest |udot|, every point in stick)
    and the same contact forces (details: the largest difference, N)."""
    worst, det = 0.0, {}
    for slope in (0.0, 5.0):
        p, eq = equilibrium("cassie", slope)
        p.set_torques(eq.tau)
        p.set_state(eq.q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
        d = p.core.dynamics()
        modes = p.modes()
        if any(m != "stick" for m in modes.values()):
            raise AssertionError(f"slope {slope} deg: not every point sticks at the equilibrium: {modes}")
        ud = float(np.max(np.abs(d["udot"])))
        df = float(np.max(np.abs(np.asarray(d["force"]) - eq.forces)))
        worst = max(worst, ud)
        det[f"slope_{slope:g}deg"] = {"max_udot": ud, "max_force_difference_N": df,
                                      "joint_deviation_rad": eq.joint_deviation, "iterations": eq.iterations,
                                      "normal_forces_N": [round(float(v), 3) for v in d["lambda_n"]]}
        if df > 1e-3:  # the internal force along each toe-heel line is left to a small weight (~1e-5 N)
            raise AssertionError(f"slope {slope} deg: contact forces differ from the plant's by {df:.3g} N")
    return worst, det


STAND_SECONDS = (2.0, 10.0)  # (default, --full): an unstable stance law shows within 2 s (the dropped pitch term
#                              raised the kinetic energy from 1e-23 J to 1 J within 1.2 s on the slope)


def _register_stands(robot, what):
    for slope, label in ((0.0, "flat"), (5.0, "slope5")):
        def stands_check(slope=slope):
            duration = count(*STAND_SECONDS)
            bad, r = stands(robot, duration, slope)
            return bad, {"duration_s": duration, **r}
        stands_check.__doc__ = (
            f"{what} under joint PD at its static standing equilibrium on "
            f"{'flat ground' if slope == 0 else 'a 5 degree slope'} at mu = 0.8 (1 ms control steps), "
            f"{STAND_SECONDS[0]:g} s ({STAND_SECONDS[1]:g} s with --full): the number of violated conditions (no "
            "fall, no slip, sticking forces inside the cone, no contact event after the start, the whole duration "
            "simulated).")
        check(f"plant.{robot}.stands_{label}", tolerance=0, unit="violations", slow=True)(stands_check)


def _register_drop(robot, what):
    def drop_landing_check():
        return drop_landing(robot)
    drop_landing_check.__doc__ = (f"{what} dropped from 5 cm above flat ground (free-fall pose, springs at rest, u = 0) "
                                  "at mu = 1 under the landing controller (flight: joint PD holding the pose; contact: "
                                  "stance LQR through the contact safety filter), 1.5 s: the number of violated "
                                  "conditions (every point down, no slip, mechanical energy not increasing across any "
                                  "impact, at rest (kinetic energy below 1e-3 J) from some time to the end, no fall, "
                                  "the whole 1.5 s simulated). Details: impact count and time to rest.")
    check(f"plant.{robot}.drop_landing", tolerance=0, unit="violations", slow=True)(drop_landing_check)


_register_drop("cassie", "Cassie")
_register_drop("digit", "Digit")
_register_stands("cassie", "Cassie (line feet: toe and heel)")
_register_stands("digit", "Digit (four sole corners per foot)")

