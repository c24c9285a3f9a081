"""Standing: the static equilibrium of a legged plant on its feet, and the joint PD controller that holds it.

A robot with springs and closed chains standing under joint PD sags and rocks if the PD law starts from a pose
that is not an equilibrium (zero torques at t = 0, springs at rest): the line feet of Cassie roll toe-heel and the
flat soles of Digit roll onto an edge. The nominal standing pose used here is therefore the static equilibrium
itself, found by :func:`static_equilibrium`: with u = 0 the equations of motion reduce to

.. math::

    B \\tau + S(q) - G(q) + J_c(q)^T \\lambda_c + J_L(q)^T \\lambda_L = 0,

(the thesis's (A.1) with the springs S and the loop multipliers, at rest) together with the holonomic
constraints: every loop closed, every contact point on the terrain at a fixed anchor, unit quaternions, and the
centre of pressure of each foot, along the foot, at the centre of its contact points (the load balanced between
toe and heel). These are hard equations; the actuated joints are kept as close as the equations
allow to the kinematic standing pose (soft, least squares). The unknowns are q, the joint torques tau, the
contact forces lambda_c (world frame, at the contact sphere centres) and the loop multipliers lambda_L.

The guesses it starts from: :func:`standing_state`, the kinematic standing pose of ``standing_pd.STANDING``
(springs at rest, loops closed, soles flat); :func:`standing_guess`, that pose pitched onto a forward slope; and
for Cassie on any plane :func:`cassie_standing_on_plane`, the pose with the pelvis upright and the toe joints
turned onto the plane, solved to equilibrium (the standing start of the walking scenarios and of the Python
walking loop).

:class:`StandingController` is the joint PD law ``tau = tau* + kp (q* - q) - kd qdot`` about that equilibrium
(q*, tau*), clipped to the torque limits, with Cassie's pelvis pitch and roll terms (gains in
``controllers/standing_pd.py``) measured from the equilibrium's orientation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Equilibrium:
    """A static equilibrium of the plant on its feet."""

    q: np.ndarray            # coordinates (nq)
    tau: np.ndarray          # joint torques (n_act, N m, joint side)
    forces: np.ndarray       # contact forces on the robot (n_c x 3, world, N)
    loop_multipliers: np.ndarray
    residual: float          # worst hard-equation residual (force rows in N / 100, position rows in m); the
                             # weak directions (a rod's spin about its own axis, torque ~1e-4 N m) may keep some
    iterations: int
    joint_deviation: float   # max |q_act - q_act,ref| (rad)


def quaternion_blocks(names):
    return [i for i, n in enumerate(names) if n == "qw" or n.endswith(":qw")]


def _spring_force(p, q):
    names, snames = p.core.coordinate_names, p.core.speed_names
    f = np.zeros(p.core.nu)
    for s in p.spec.springs:
        f[snames.index(s.joint)] -= s.stiffness * (q[names.index(s.joint)] - s.rest)
    return f


def loop_closures(p, q):
    """Loop closure errors (stacked p_a - p_b or |p_a - p_b| - L) and their velocity rows."""
    err, rows = [], []
    for lp in p.spec.loops:
        a, b = p.core.body_index(lp.body_a), p.core.body_index(lp.body_b)
        pa = np.asarray(p.core.station_position(q, a, np.array(lp.point_a)))
        pb = np.asarray(p.core.station_position(q, b, np.array(lp.point_b)))
        Jd = np.asarray(p.core.station_jacobian(q, a, np.array(lp.point_a))) - \
            np.asarray(p.core.station_jacobian(q, b, np.array(lp.point_b)))
        if lp.kind == "distance":
            d = pa - pb
            e = d / np.linalg.norm(d)
            err.append([np.linalg.norm(d) - lp.length])
            rows.append(e[None, :] @ Jd)
        else:
            err.append(pa - pb)
            rows.append(Jd)
    if not err:
        return np.zeros(0), np.zeros((0, p.core.nu))
    return np.concatenate(err), np.vstack(rows)


def _feet_groups(p, feet):
    return [[p.contact_names.index(c) for c in foot] for foot in feet]


def static_equilibrium(p, q_guess, feet, centre_cop: bool = True, force_weight: float = 1e-4,
                       max_iterations: int = 40, debug: bool = False) -> Equilibrium:
    """The static equilibrium of plant ``p`` standing on the contact points ``feet`` (a list of contact-name lists,
    one per foot) near the pose ``q_guess``, on the plant's terrain (see the module docstring for the equations).

    The anchors are the ground points below the contact spheres of ``q_guess`` (so ``q_guess`` must have its
    soles parallel to the terrain); the actuated joints stay as close to ``q_guess`` as the equations allow.
    Solved by Gauss-Newton with the hard equations as equality constraints of each least-squares step (null-space
    method, central-difference Jacobian). Directions whose singular value is below 1e-6 of the largest (the spin
    of a two-ball rod about its own axis, stiffness ~1e-7 of the rest) are treated as neutral: the equations are
    solved to 1e-11 in all other directions, and the residual left in those is reported. Raises RuntimeError
    naming the worst equation if it does not converge.
    """
    names, snames = p.core.coordinate_names, p.core.speed_names
    nq, nu = p.core.nq, p.core.nu
    na = len(p.actuated_joints)
    groups = _feet_groups(p, feet)
    used = sorted(i for g in groups for i in g)
    nc = len(used)
    qg = np.asarray(q_guess, float).copy()
    nl = len(loop_closures(p, qg)[0])
    iq_act = np.array([names.index(j) for j in p.actuated_joints])
    iu_act = np.array([snames.index(j) for j in p.actuated_joints])
    quats = quaternion_blocks(names)
    # Anchors: each sphere of the guess moved along the terrain normal until it touches (sphere-centre targets).
    radius = np.array([p.spec.contacts[i].radius for i in used])
    n_world, targets = [], []
    for k, i in enumerate(used):
        n, gap = _terrain_normal_gap(p, p.contact_position(i, qg), radius[k])
        n_world.append(n)
        targets.append(p.contact_position(i, qg) - n * gap)
    n_world, targets = np.array(n_world), np.array(targets)
    # The direction in which each foot's points spread most (heel to toe): the CoP row of that foot.
    cop_rows = []
    for g in groups:
        ks = [used.index(i) for i in g]
        P = targets[ks] - targets[ks].mean(axis=0)
        nrm = n_world[ks[0]]
        P = P - np.outer(P @ nrm, nrm)
        _, sv, Vt = np.linalg.svd(P)
        if centre_cop and sv[0] > 1e-3:  # along the foot only: across it the load follows from the legs' statics
            cop_rows.append((ks, Vt[0]))
    iz_tau, iz_f = nq, nq + na
    iz_l = iz_f + 3 * nc
    nz = iz_l + nl
    z = np.zeros(nz)
    z[:nq] = qg
    z[iz_f:iz_l] = np.tile([0.0, 0.0, 1.0], nc) * p.total_mass * 9.81 / nc

    def hard(zz):
        q = zz[:nq]
        tau, lam = zz[iz_tau:iz_f], zz[iz_f:iz_l].reshape(nc, 3)
        lam_l = zz[iz_l:]
        gen = _spring_force(p, q) - np.asarray(p.core.bias(q, np.zeros(nu)))
        gen[iu_act] += tau
        pos = []
        for k, i in enumerate(used):
            gen += p.contact_jacobian(i, q).T @ lam[k]
            pos.append(p.contact_position(i, q) - targets[k])
        le, lr = loop_closures(p, q)
        if nl:
            gen += lr.T @ lam_l
        cop = [sum(lam[k] @ n_world[k] * (targets[k] - targets[ks].mean(axis=0)) @ d for k in ks) / 100.0
               for ks, d in cop_rows]
        qn = [q[j:j + 4] @ q[j:j + 4] - 1.0 for j in quats]
        return np.concatenate([gen / 100.0, np.concatenate(pos), le, np.array(cop), np.array(qn)])

    # Soft: the actuated joints and (with a small weight, to fix the neutral spin of rods about their own axis)
    # the ball-joint quaternions stay near the guess.
    iq_ball = np.array([j + c for j in quats if names[j] != "qw" for c in range(4)], dtype=int)
    # A small weight on the multipliers' size removes what freedom is left in them.
    ilam = np.arange(iz_f, nz)
    isoft = np.concatenate([iq_act, iq_ball, ilam])
    wsoft = np.concatenate([np.ones(na), 1e-3 * np.ones(len(iq_ball)), force_weight * np.ones(len(ilam))])
    zsoft = np.zeros(nz)
    zsoft[:nq] = qg

    def soft(zz):
        return wsoft * (zz[isoft] - zsoft[isoft])

    S = np.zeros((len(isoft), nz))
    S[np.arange(len(isoft)), isoft] = wsoft
    h = 1e-6
    it = 0
    for it in range(1, max_iterations + 1):
        r = hard(z)
        Jh = np.empty((len(r), nz))
        for j in range(nz):  # central differences: truncation ~h^2, below the rank threshold
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            Jh[:, j] = (hard(zp) - hard(zm)) / (2 * h)
        U, sv, Vt = np.linalg.svd(Jh)
        rank = int(np.sum(sv > 1e-6 * sv[0]))  # below: the spin of a rod about its own axis (near neutral)
        strong = float(np.max(np.abs(U[:, :rank].T @ r)))
        if it > 4 and strong < 1e-11:
            break  # solved in every well-determined direction; the soft part only moves in the noisy weak ones
        dz_p = -Vt[:rank].T @ ((U[:, :rank].T @ r) / sv[:rank])  # minimum-norm step on the hard equations
        N = Vt[rank:].T
        y = np.linalg.lstsq(S @ N, -(soft(z) + S @ dz_p), rcond=1e-9)[0] if N.shape[1] else np.zeros(0)
        dz = dz_p + N @ y
        step = np.max(np.abs(dz[:nq]))
        if step > 0.05:  # trust region on the coordinates (rad, m)
            dz *= 0.05 / step
        z = z + dz
        if debug:
            print(f"  it {it}: |r| {np.max(np.abs(r)):.3e} rank {rank}/{len(r)} |dz| {np.max(np.abs(dz)):.3e}")
        for j in quats:
            z[j:j + 4] /= np.linalg.norm(z[j:j + 4])
    r = hard(z)
    res = float(np.max(np.abs(r)))
    if not (strong < 1e-9 and res < 1e-4):
        raise RuntimeError(f"static_equilibrium: not converged after {max_iterations} iterations (worst hard "
                           f"residual {res:.3g} at equation {int(np.argmax(np.abs(r)))}, {strong:.3g} in the "
                           f"well-determined directions)")
    forces = np.zeros((len(p.contact_names), 3))
    forces[used] = z[iz_f:iz_l].reshape(nc, 3)
    return Equilibrium(q=z[:nq].copy(), tau=z[iz_tau:iz_f].copy(), forces=forces, loop_multipliers=z[iz_l:].copy(),
                       residual=res, iterations=it,
                       joint_deviation=float(np.max(np.abs(z[iq_act] - qg[iq_act]))))


def standing_state(p, robot: str, height: float = 0.0, fixed: dict | None = None):
    """(q, u = 0) of the plant ``p`` in the kinematic standing pose of ``standing_pd.STANDING`` (the MuJoCo side's
    pose), with the lowest contact sphere ``height`` m above the flat ground z = 0; ``fixed`` (joint -> rad)
    overrides held joints of ``STANDING`` (e.g. Digit's walking pose, experiments/digit_standing.py)."""
    from models import mjcf

    from .standing_pd import STANDING
    cfg = STANDING[robot]
    data = mjcf.load_robot_data(robot)
    qj, qb, base, _ = mjcf.standing_pose(data, {**cfg["fixed"], **(fixed or {})}, cfg["solve"], cfg["feet"],
                                         cfg["mirror"], guess=cfg["guess"])
    q = []
    for n in p.core.coordinate_names:
        if n in ("qw", "qx", "qy", "qz"):
            q.append(1.0 if n == "qw" else 0.0)
        elif n in ("x", "y", "z"):
            q.append(base["xyz".index(n)])
        elif ":q" in n:  # ball joint quaternion, MuJoCo's ball qpos = the plant's R_FM
            j, c = n.split(":q")
            q.append(qb[j]["wxyz".index(c)])
        else:
            q.append(qj.get(n, 0.0))
    q = np.array(q)
    iz = p.core.coordinate_names.index("z")
    low = min(p.core.station_position(q, p.core.body_index(c.body), np.array(c.pos))[2] - c.radius
              for c in p.spec.contacts)
    q[iz] += height - low
    return q, np.zeros(p.core.nu)


def standing_guess(p, robot: str, slope_deg: float = 0.0, fixed: dict | None = None):
    """The kinematic standing pose (springs at rest; ``fixed`` as :func:`standing_state`) pitched by the slope so
    that the soles lie on z = k_x x, lowered until the lowest contact sphere touches it: a guess for
    :func:`static_equilibrium` on a forward slope (the whole robot leans with it)."""
    q, _ = standing_state(p, robot, fixed=fixed)
    names = p.core.coordinate_names
    iq, iz = names.index("qw"), names.index("z")
    a = -math.radians(slope_deg)  # rotation about y by -slope: the foot's x axis climbs the slope
    q[iq:iq + 4] = [math.cos(a / 2), 0.0, math.sin(a / 2), 0.0]
    k = math.tan(math.radians(slope_deg))
    low = min((p.contact_position(c, q)[2] - k * p.contact_position(c, q)[0]) * math.cos(math.radians(slope_deg))
              - s.radius for c, s in zip(p.contact_names, p.spec.contacts))
    q[iz] -= low / math.cos(math.radians(slope_deg))
    return q


def cassie_standing_on_plane(k_x: float = 0.0, k_y: float = 0.0, mu: float = 1.0, max_iterations: int = 200):
    """(plant, static equilibrium) of Cassie standing with its pelvis upright on the plane z = k_x x + k_y y
    (the plant's terrain, friction ``mu``; flat when both slopes are 0): the kinematic standing pose
    (:func:`standing_guess`), each foot's toe joint turned so that its toe-heel line lies in the plane (a line
    foot needs nothing else to stand on it), lowered until the lowest contact sphere touches the plane, then
    :func:`static_equilibrium` (friction does not enter it; ``max_iterations``: the 11-22 deg lateral slopes
    need more than 40 Gauss-Newton iterations). The standing start of the bundled walking scenarios
    (experiments/cassie_scenarios.py) and of the Python walking loop (cosim/verification/walking_cassie_sim.py).

    Measured (pelvis tilt of the equilibrium, Gauss-Newton iterations): 5 deg lateral 0.023 rad (35), 11 deg 0.032
    (58), 13 deg 0.041 (70), 22 deg 0.096 (65); 6 deg forward 0.009 (6), 22 deg 0.018 (11); residual < 1e-11."""
    from scipy.optimize import brentq

    import plant

    from .standing_pd import STANDING
    terrain = ({"kind": "flat", "mu": mu} if k_x == k_y == 0.0 else
               {"kind": "slope", "k_x": k_x, "k_y": k_y, "mu": mu})
    p = plant.Plant("cassie", terrain=terrain)
    feet = STANDING["cassie"]["feet"]
    q = standing_guess(p, "cassie")
    if k_x or k_y:
        names = p.core.coordinate_names
        n = np.array([-k_x, -k_y, 1.0]) / math.sqrt(1.0 + k_x * k_x + k_y * k_y)
        for toe, heel in feet:
            it, ih = p.contact_names.index(toe), p.contact_names.index(heel)
            j = names.index(toe.split("-")[0] + "-foot")

            def along_normal(a, j=j, it=it, ih=ih):
                qq = q.copy()
                qq[j] = a
                return float((np.asarray(p.contact_position(it, qq)) - np.asarray(p.contact_position(ih, qq))) @ n)
            q[j] = brentq(along_normal, q[j] - 0.6, q[j] + 0.6, xtol=1e-14)
        low = min(float(np.asarray(p.contact_position(i, q)) @ n) - c.radius
                  for i, c in enumerate(p.spec.contacts))
        q[names.index("z")] -= low / n[2]
    return p, static_equilibrium(p, q, feet, max_iterations=max_iterations)


def terrain_normal(p, point) -> np.ndarray:
    """Unit upward normal of the plant's terrain patch below a world point."""
    t = p.terrain_plane(point)
    n = np.array([-t["k_x"], -t["k_y"], 1.0])
    return n / np.linalg.norm(n)


def _terrain_normal_gap(p, centre, radius):
    """Unit normal and gap (m, sphere bottom) of the plant's terrain below a sphere centre."""
    t = p.terrain_plane(centre)
    n = terrain_normal(p, centre)
    gap = (centre[2] - t["z0"] - t["k_x"] * centre[0] - t["k_y"] * centre[1]) * n[2] - radius
    return n, gap


class StandingController:
    """Joint PD about a static equilibrium: ``tau = s tau* + kp (q*_act - q_act) - kd qdot_act`` (joint side, clipped
    to the actuators' torque limits; s = 1, or with ``load_scaled`` the share of the weight carried by the ground,
    so that a robot in flight is not swung by the feedforward; the targets then move from ``q_unloaded``, the rest
    pose of the robot in free fall (springs at rest), to q* with the same share), plus optional pelvis balance
    terms measured from the equilibrium's pelvis orientation: ``pitch_gain (dpitch + 0.1 omega_y)`` on the actuators in ``pitch_joints`` and ``roll_gain (droll
    + 0.1 omega_x)`` added (+) to ``roll_joints[0]`` and subtracted from ``roll_joints[1]`` (body-frame rates)."""

    def __init__(self, p, eq: Equilibrium, kp, kd, pitch_gain: float = 0.0, pitch_joints=(), roll_gain: float = 0.0,
                 roll_joints=(), load_scaled: bool = False, q_unloaded=None):
        names, snames = p.core.coordinate_names, p.core.speed_names
        self.p = p
        self.iq = np.array([names.index(j) for j in p.actuated_joints])
        self.iu = np.array([snames.index(j) for j in p.actuated_joints])
        self.target = np.asarray(eq.q)[self.iq].copy()
        self.target_unloaded = np.asarray(q_unloaded)[self.iq].copy() if q_unloaded is not None else self.target
        self.tau_ff = np.asarray(eq.tau, float).copy()
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        if self.kp.shape != self.target.shape or self.kd.shape != self.target.shape:
            raise ValueError(f"StandingController: kp and kd need one gain per actuator ({len(self.target)}), got "
                             f"{self.kp.shape} and {self.kd.shape}")
        self.limit = np.array([a.torque_limit if a.torque_limit > 0 else np.inf for a in p.spec.actuators])
        self.load_scaled = bool(load_scaled)
        self.weight = p.total_mass * float(p.spec.gravity)
        self.iquat = names.index("qw") if "qw" in names else None
        self.iw = snames.index("wx") if "wx" in snames else None
        self.pitch_gain, self.roll_gain = float(pitch_gain), float(roll_gain)
        self.pitch_idx = np.array([p.actuated_joints.index(j) for j in pitch_joints], dtype=int)
        self.roll_idx = np.array([p.actuated_joints.index(j) for j in roll_joints], dtype=int)
        if self.roll_gain and len(self.roll_idx) != 2:
            raise ValueError("StandingController: roll_joints must name two actuators (left, right)")
        self.pitch0, self.roll0 = (pitch_roll(np.asarray(eq.q)[self.iquat:self.iquat + 4])
                                   if self.iquat is not None else (0.0, 0.0))

    def load_fraction(self) -> float:
        """|sum of the contact forces| / (m g), clipped to [0, 1]: the share of the weight on the ground."""
        f = np.sum(np.asarray(self.p.core.dynamics()["force"]), axis=0)
        return float(min(1.0, np.linalg.norm(f) / self.weight))

    def torques(self, q, u):
        q, u = np.asarray(q), np.asarray(u)
        s = self.load_fraction() if self.load_scaled else 1.0
        target = self.target_unloaded + s * (self.target - self.target_unloaded)
        tau = s * self.tau_ff + self.kp * (target - q[self.iq]) - self.kd * u[self.iu]
        if (self.pitch_gain or self.roll_gain) and self.iquat is not None:
            quat = q[self.iquat:self.iquat + 4]
            pitch, roll = pitch_roll(quat)
            wb = quat_matrix(quat).T @ u[self.iw:self.iw + 3]  # body-frame angular velocity
            # balance acts through the ground: with the load share s (in the air the PD holds the pose alone)
            if self.pitch_gain:
                tau[self.pitch_idx] += s * self.pitch_gain * (pitch - self.pitch0 + 0.1 * wb[1])
            if self.roll_gain:
                t = s * self.roll_gain * (roll - self.roll0 + 0.1 * wb[0])
                tau[self.roll_idx] += (t, -t)
        return np.clip(tau, -self.limit, self.limit)

    def step(self, dt: float = 1e-3):
        """Recompute the torques at the plant's state and hold them over ``dt`` s; returns the plant's events."""
        p = self.p
        p.set_torques(self.torques(p.q, p.u))
        return p.advance(p.t + dt)


def pitch_roll(quat):
    """(pitch, roll) of a base quaternion (w, x, y, z), rad: the rotation about y, then about x."""
    w, x, y, z = quat
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return pitch, roll


def quat_matrix(qt):
    """The rotation matrix (3 x 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = qt
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
