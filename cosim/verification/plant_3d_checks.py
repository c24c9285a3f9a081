"""Verification of the 3D plant (Cassie, Digit) built by Simbody from models/robots/*.toml.

* ``plant.*.dynamics_vs_mujoco``: the open-chain tree (loops and contacts removed, no armature, no dry friction,
  no limits) of this plant against MuJoCo on the MJCF that ``models.mjcf.to_mjcf`` generates from the same file,
  at random states: kinetic energy, gravity generalised forces (mapped through the velocity map between the two
  coordinate sets, so the comparison is coordinate free) and every body's spatial acceleration for random joint
  torques (world frame, at the body origin), all relative. The same states also compare the kinetic energy with
  the reflected rotor inertia on (plant ``reflected_inertia``, MuJoCo ``armature``).
* ``plant.cassie.constrained_acceleration``: closed-chain accelerations against the loop-closure acceleration
  equations.
* ``plant.*.loop_closure_drift``: loop-closure error over 1 s (5 s with --full) of PD-driven motion in the air.
* ``plant.*.total_mass_simbody``: the plant's own total mass against the source sums.
"""
from __future__ import annotations

import numpy as np

from models import mjcf

from .registry import check, count
from .robots_checks import SOURCE_MASS

N_STATES = 100


def _plant():
    import plant
    from plant import _plant as core, robot
    return plant, core, robot


def _open_tree_plant(name: str, reflected: bool):
    """The open tree of ``name``: no loops, no contacts, one gear-1 actuator on every 1-DoF joint (so arbitrary
    joint torques can be applied); ``reflected``: the file's rotor inertias on its own actuated joints."""
    plant, core, robot = _plant()
    spec = robot.load_robot(name, reflected_inertia=reflected, joint_stops=False)  # MJCF: limits=False
    rotor = {a.joint: a for a in spec.actuators}
    acts = []
    for b in spec.bodies[1:]:
        if b.joint_type in ("revolute", "prismatic"):
            a = core.ActuatorSpec()
            a.joint = b.joint
            if b.joint in rotor:  # same reflected inertia I_r N^2, expressed with gear 1
                r = rotor[b.joint]
                a.rotor_inertia = r.rotor_inertia * r.gear_ratio ** 2
            acts.append(a)
    spec.actuators = acts
    spec.loops = []
    spec.contacts = []
    for b in spec.bodies:
        b.frictionloss = 0.0
        b.rod_spin_damping = True  # no loops, no rods: the ball joints damp all three speeds, as the MJCF's
    return plant.Plant(spec), [a.joint for a in acts]


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _random_state(rng, data, p):
    """A random state in both coordinate sets: (q, u) of the plant, (qpos, qvel) of MuJoCo, and the velocity map
    T with u = T qvel (base: MuJoCo (v_world, w_body) -> Simbody (w_world, v_world); ball: MuJoCo's w in the child
    frame -> Simbody's w in the joint's F frame, u = R(q_ball) w)."""
    names = p.core.coordinate_names
    snames = p.core.speed_names
    qb = rng.normal(size=4)
    qb /= np.linalg.norm(qb)
    pos = rng.uniform(-1, 1, 3)
    qpos = list(pos) + list(qb)
    q = list(qb) + list(pos)
    nv_mj = 6
    blocks = []  # (kind, mujoco dof index, plant speed index, rotation)
    ball_rot = {}
    for b in data.joints:
        if b.joint_type == "ball":
            qj = rng.normal(size=4)
            qj /= np.linalg.norm(qj)
            qpos += list(qj)
            q += list(qj)
            ball_rot[b.joint] = (nv_mj, mjcf.quat_to_matrix(qj))
            nv_mj += 3
        else:
            a = rng.uniform(-1.0, 1.0)
            qpos.append(a)
            q.append(a)
            blocks.append((b.joint, nv_mj))
            nv_mj += 1
    assert len(q) == len(names)
    nu = len(snames)
    T = np.zeros((nu, nv_mj))
    R = mjcf.quat_to_matrix(qb)
    T[0:3, 3:6] = R  # w_world = R w_body
    T[3:6, 0:3] = np.eye(3)
    for j, k in blocks:
        T[snames.index(j), k] = 1.0
    for j, (k, Rj) in ball_rot.items():
        i = snames.index(f"{j}:wx")
        T[i:i + 3, k:k + 3] = Rj
    qvel = rng.normal(size=nv_mj)
    u = T @ qvel
    return np.array(q), u, np.array(qpos), qvel, T


def _kinetic_energy_vs_mujoco(m, d, M, p, q, u, qpos, qvel):
    """(plant kinetic energy, |T - T_mj| / T_mj) at the state (q, u) of plant ``p`` and (qpos, qvel) of the MuJoCo
    model ``m`` (its data ``d`` is set to that state and forwarded; ``M`` (nv x nv) receives its mass matrix)."""
    import mujoco
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    mujoco.mj_fullM(m, d, M)
    ke_mj = 0.5 * qvel @ M @ qvel
    ke = p.core.kinematics(q, u)["kinetic_energy"]
    return ke, abs(ke - ke_mj) / ke_mj


def _dynamics_vs_mujoco(name: str):
    import mujoco
    data = mjcf.load_robot_data(name)
    p, joints = _open_tree_plant(name, reflected=False)
    pa, _ = _open_tree_plant(name, reflected=True)
    opts = dict(loops=False, frictionloss=False, limits=False, contacts=False)
    m = mujoco.MjModel.from_xml_string(mjcf.to_mjcf(data, armature=False, **opts))
    ma = mujoco.MjModel.from_xml_string(mjcf.to_mjcf(data, armature=True, **opts))
    d, da = mujoco.MjData(m), mujoco.MjData(ma)
    jdof = {m.joint(j).name: int(m.jnt_dofadr[j]) for j in range(m.njnt)}
    bids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in p.body_names]
    rng = np.random.default_rng(20261213)
    err = {"kinetic_energy": 0.0, "kinetic_energy_armature": 0.0, "gravity": 0.0, "body_velocity": 0.0,
           "body_acceleration": 0.0}
    M = np.zeros((m.nv, m.nv))
    arm = 0.0
    g = np.array([0, 0, -data.gravity])
    for _ in range(N_STATES):
        q, u, qpos, qvel, T = _random_state(rng, data, p)
        # kinetic energy, without and with the rotors' armature
        ke, e_ke = _kinetic_energy_vs_mujoco(m, d, M, p, q, u, qpos, qvel)
        kea, e_kea = _kinetic_energy_vs_mujoco(ma, da, M, pa, q, u, qpos, qvel)
        err["kinetic_energy"] = max(err["kinetic_energy"], e_ke)
        err["kinetic_energy_armature"] = max(err["kinetic_energy_armature"], e_kea)
        arm = max(arm, (kea - ke) / ke)  # the armature's share: it must enter, and be what MuJoCo adds
        # body velocities (checks the velocity map itself)
        frames = p.core.body_frames(q, u)
        vel_mj = np.zeros(6)
        ev, sv = 0.0, 0.0
        for (Rb, ob, w, v), bid in zip(frames, bids):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, bid, vel_mj, 0)
            ev = max(ev, np.abs(np.r_[w, v] - vel_mj).max())
            sv = max(sv, np.abs(vel_mj).max())
        err["body_velocity"] = max(err["body_velocity"], ev / sv)
        # gravity generalised forces: G_mj = T^T G_plant (equal power for every velocity)
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        G_mj = d.qfrc_bias.copy()
        G = T.T @ p.core.bias(q, np.zeros_like(u))
        err["gravity"] = max(err["gravity"], np.abs(G - G_mj).max() / np.abs(G_mj).max())
        # spatial accelerations for random joint torques
        tau = rng.normal(scale=20.0, size=len(joints))
        d.qvel[:] = qvel
        d.qfrc_applied[:] = 0
        for j, t in zip(joints, tau):
            d.qfrc_applied[jdof[j]] = t
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        p.core.set_state(0.0, q, u)
        p.core.set_torques(tau)
        udot = np.asarray(p.core.dynamics()["udot"])
        A = p.core.body_accelerations(q, u, udot)
        acc = np.zeros(6)
        ea, sa = 0.0, 0.0
        for k, bid in enumerate(bids):
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_XBODY, bid, acc, 0)
            acc[3:] += g  # MuJoCo's cacc carries the gravity offset (the world accelerates at -g)
            ea = max(ea, np.abs(A[k] - acc).max())
            sa = max(sa, np.abs(acc).max())
        err["body_acceleration"] = max(err["body_acceleration"], ea / sa)
    details = {f"{k}_rel": v for k, v in err.items()}
    details.update(states=N_STATES, nq=p.nq, nu=p.core.nu, mujoco_nv=int(m.nv), armature_ke_share_max=arm)
    if not arm > 1e-3:  # the reflected inertia did not enter: the armature comparison would be vacuous
        return float("inf"), details
    return max(err.values()), details


@check("plant.cassie.dynamics_vs_mujoco", tolerance=1e-9, unit="rel")
def cassie_dynamics_vs_mujoco():
    """Cassie's open tree (no loops, no armature) in this plant and in MuJoCo (generated MJCF) at 100 random
    states: kinetic energy, gravity forces (mapped to MuJoCo's velocity coordinates), body velocities and every
    body's spatial acceleration for random joint torques; also the kinetic energy with the reflected rotor
    inertia (plant reflected_inertia vs MuJoCo armature). The largest relative error."""
    return _dynamics_vs_mujoco("cassie")


@check("plant.digit.dynamics_vs_mujoco", tolerance=1e-9, unit="rel")
def digit_dynamics_vs_mujoco():
    """As plant.cassie.dynamics_vs_mujoco for digit.toml and digit_no_rods.toml (the larger error)."""
    e1, d1 = _dynamics_vs_mujoco("digit")
    e2, d2 = _dynamics_vs_mujoco("digit_no_rods")
    return max(e1, e2), {**{f"digit_{k}": v for k, v in d1.items()},
                         **{f"no_rods_{k}": v for k, v in d2.items()}}


def reference_state(p, name: str):
    """(q, u = 0) of the file's [reference_pose] in plant coordinates."""
    _, _, robot = _plant()
    return np.array(robot.reference_configuration(name, p.core.coordinate_names)), np.zeros(p.core.nu)


def _air_plant(name: str, **options):
    """The closed-chain robot without contacts (in the air)."""
    plant, _, robot = _plant()
    spec = robot.load_robot(name)
    spec.contacts = []
    return plant.Plant(spec, **options)


def _pd_motion(p, q0, t_end: float, dt: float, amp: float = 0.2, kp: float = 200.0, kd: float = 5.0,
               record=None):
    """Joint PD about q0 on the actuated joints with sinusoidal targets (amp rad, 1-3 Hz), held over dt."""
    names = p.core.coordinate_names
    snames = p.core.speed_names
    iq = [names.index(j) for j in p.actuated_joints]
    iu = [snames.index(j) for j in p.actuated_joints]
    freq = 1.0 + 2.0 * np.arange(len(iq)) / max(len(iq) - 1, 1)
    t = 0.0
    while t < t_end - 1e-12:
        q, u = np.asarray(p.core.q), np.asarray(p.core.u)
        target = q0[iq] + amp * np.sin(2 * np.pi * freq * t)
        p.set_torques(kp * (target - q[iq]) - kd * u[iu])
        t = min(t + dt, t_end)
        p.advance(p.t + dt)
        if record is not None:
            record(p)


def _loop_errors(p, q, u=None, udot=None):
    """Per loop: position error (m), and with udot the acceleration residual of the closure equations."""
    u = np.zeros(p.core.nu) if u is None else u
    out = []
    for lp in p.spec.loops:
        a, b = p.core.body_index(lp.body_a), p.core.body_index(lp.body_b)
        pa = p.core.station_position(q, a, np.array(lp.point_a))
        pb = p.core.station_position(q, b, np.array(lp.point_b))
        d = pa - pb
        pos_err = abs(np.linalg.norm(d) - lp.length) if lp.kind == "distance" else np.linalg.norm(d)
        if udot is None:
            out.append(pos_err)
            continue
        Ja = p.core.station_jacobian(q, a, np.array(lp.point_a))
        Jb = p.core.station_jacobian(q, b, np.array(lp.point_b))
        acc = (Ja - Jb) @ udot + p.core.station_bias(q, u, a, np.array(lp.point_a)) - \
            p.core.station_bias(q, u, b, np.array(lp.point_b))
        if lp.kind == "distance":
            v = (Ja - Jb) @ u
            e = d / np.linalg.norm(d)
            res = e @ acc + (v @ v - (e @ v) ** 2) / np.linalg.norm(d)
            scale = np.abs(e @ ((Ja - Jb) @ udot)) + 1.0
        else:
            # A rank-deficient loop (Cassie's planar plantar linkage: the rows along the common hinge axis vanish)
            # has its equations only in the range of its rows; the component along the null direction is
            # n . Jdot u = -2 (omega x n) . v_rel, set by the state's velocity error, not by udot.
            Us, sv, _ = np.linalg.svd(Ja - Jb)
            rank = int(np.sum(sv > 1e-9 * sv[0]))
            P = Us[:, :rank]
            res = np.linalg.norm(P.T @ acc)
            null_res = np.linalg.norm(acc - P @ (P.T @ acc))
            scale = np.linalg.norm((Ja - Jb) @ udot) + 1.0
            out.append((pos_err, abs(res), scale, rank, null_res))
            continue
        out.append((pos_err, abs(res), scale, 1, 0.0))
    return out


def _settled(name: str, **options):
    """The air plant at its reference pose, after 1 s of PD hold (Baumgarte closes the published-digit gap)."""
    p = _air_plant(name, **options)
    q0, u0 = reference_state(p, name)
    gap0 = max(_loop_errors(p, q0))
    p.set_state(q0, u0)
    _pd_motion(p, q0, 1.0, 0.01, amp=0.0)
    return p, q0, gap0


@check("plant.cassie.constrained_acceleration", tolerance=1e-10, unit="m/s^2 rel")
def cassie_constrained_acceleration():
    """Cassie's closed chain (4 loops, the plantar loops' redundant rows included), PD-driven in the air without
    constraint stabilisation in the residual: at 50 states of the motion, the loop-closure acceleration equations
    A udot + Adot u = 0 (point loops: relative acceleration of the two points; rod: the second derivative of
    the length) evaluated with the plant's udot, relative to |A udot| + 1 m/s^2. The largest residual."""
    p, q0, _ = _settled("cassie", rtol=1e-10, atol=1e-11, baumgarte_omega=0.0)
    worst = [0.0, 0.0]
    ranks = []

    def rec(pl):
        q, u = np.asarray(pl.core.q), np.asarray(pl.core.u)
        udot = np.asarray(pl.core.dynamics()["udot"])
        errs = _loop_errors(pl, q, u, udot)
        ranks[:] = [e[3] for e in errs]
        for _, res, scale, _, null_res in errs:
            worst[0] = max(worst[0], res / scale)
            worst[1] = max(worst[1], null_res)

    _pd_motion(p, q0, 0.5, 0.01, record=rec)
    return worst[0], {"states": 50, "loops": len(p.spec.loops), "equations_per_loop": ranks,
                      "redundant_direction_residual_max_m_s2": worst[1]}


DRIFT_SECONDS = (1.0, 5.0)  # (default, --full) of PD-driven motion in the air


def loop_drift(name: str, **options):
    """The largest loop-closure error (m) of ``name`` in the air over the drift check's motion (1 s, 5 s with
    --full), with details; ``options`` override the plant's (e.g. ``baumgarte_omega=0`` to see the check fail)."""
    duration = count(*DRIFT_SECONDS)
    p, q0, gap0 = _settled(name, **({"rtol": 1e-10, "atol": 1e-12} | options))
    p.reset_constraint_drift()
    worst = [0.0]

    def rec(pl):
        worst[0] = max(worst[0], max(_loop_errors(pl, np.asarray(pl.core.q))))  # full 3D distance

    _pd_motion(p, q0, duration, 0.01, record=rec)
    return max(worst[0], p.max_constraint_drift), {
        "gap_at_reference_pose_m": gap0, "max_over_steps_m": p.max_constraint_drift,
        "max_at_samples_m": worst[0], "duration_s": duration}


@check("plant.cassie.loop_closure_drift", tolerance=1e-9, unit="m")
def cassie_loop_closure_drift():
    """Cassie in the air, loops closed by the plant (Baumgarte 20 rad/s, rtol 1e-10): after 1 s at the reference
    pose (which closes the 4.6e-7 m gap of the published digits), 1 s (5 s with --full) of joint PD motion with
    1-3 Hz sinusoidal targets of 0.2 rad; the largest loop-closure error over every integrator step."""
    return loop_drift("cassie")


@check("plant.digit.loop_closure_drift", tolerance=1e-9, unit="m")
def digit_loop_closure_drift():
    """As plant.cassie.loop_closure_drift for Digit (6 point loops) and Digit without rods (2 distance loops)."""
    e1, d1 = loop_drift("digit")
    e2, d2 = loop_drift("digit_no_rods")
    return max(e1, e2), {**{f"digit_{k}": v for k, v in d1.items()}, **{f"no_rods_{k}": v for k, v in d2.items()}}


@check("plant.cassie.total_mass_simbody", tolerance=1e-6, unit="kg")
def cassie_total_mass_simbody():
    """The plant's (Simbody model's) total mass of Cassie against the source sum 33.312 kg."""
    plant, _, _ = _plant()
    m = plant.Plant("cassie").total_mass
    return abs(m - SOURCE_MASS["cassie"]), {"plant_kg": m}


@check("plant.digit.total_mass_simbody", tolerance=1e-6, unit="kg")
def digit_total_mass_simbody():
    """The plant's total mass of digit.toml (47.925414 kg) and digit_no_rods.toml (46.209874 kg)."""
    plant, _, _ = _plant()
    m1, m2 = plant.Plant("digit").total_mass, plant.Plant("digit_no_rods").total_mass
    return max(abs(m1 - SOURCE_MASS["digit"]), abs(m2 - SOURCE_MASS["digit_no_rods"])), {
        "digit_plant_kg": m1, "no_rods_plant_kg": m2}
