"""Verification of the Cassie and Digit robot files and of the MJCF the project generates from them.

Every quantity is computed twice, independently: from the robot file in numpy (``models.mjcf`` kinematics and
sums) and by MuJoCo from the generated MJCF. The reference masses are those of the source models
(``docs/robots.md``: sums of the source MJCF bodies, equal to MuJoCo's ``mj_getTotalmass`` of the sources).
The plant side (Simbody) joins these checks when the 3D robots are built by the plant.
"""
from __future__ import annotations

import math

import numpy as np

from models import mjcf

from .registry import check

#: Source-model total masses (kg): Cassie MJCF (25 bodies), Digit v3 MJCF (37 bodies), Digit without the 12
#: loop-chain bodies (= DigitRobot.jl URDF without its duplicated caps).
SOURCE_MASS = {"cassie": 33.312, "digit": 47.925414, "digit_no_rods": 46.209874}
#: Masses quoted elsewhere, reported next to the measurement (kg).
QUOTED_MASS = {"digit_thesis_table_4_1": 46.2104, "digit_issue_full": 47.925, "digit_issue_no_rods": 46.2099}


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - mujoco is a test dependency
        raise ImportError("the robots checks need the 'mujoco' package (pip install .[test])") from exc
    return mujoco


def _mass_error(robot: str):
    mujoco = _mujoco()
    model, data = mjcf.load_mujoco(robot)
    m_file, m_mj = data.total_mass, float(mujoco.mj_getTotalmass(model))
    ref = SOURCE_MASS[robot]
    err = max(abs(m_file - ref), abs(m_mj - ref), abs(m_file - m_mj))
    return err, {f"{robot}_file_kg": m_file, f"{robot}_mujoco_kg": m_mj, f"{robot}_reference_kg": ref}


@check("plant.cassie.total_mass", tolerance=1e-6, unit="kg")
def cassie_total_mass():
    """Cassie's total mass from models/robots/cassie.toml and from MuJoCo (mj_getTotalmass of the generated MJCF)
    against the source model's 33.312 kg: the largest of the three pairwise differences."""
    return _mass_error("cassie")


@check("plant.digit.total_mass", tolerance=1e-6, unit="kg")
def digit_total_mass():
    """Digit's total mass, file and MuJoCo, for digit.toml (source 47.925414 kg) and digit_no_rods.toml (source
    46.209874 kg): the largest difference. The details also give the differences to the quoted values 47.925
    and 46.2099 kg (roundings of the source sums) and to the thesis' 46.2104 kg (Table 4.1)."""
    e1, d1 = _mass_error("digit")
    e2, d2 = _mass_error("digit_no_rods")
    details = {**d1, **d2}
    details["no_rods_minus_thesis_kg"] = d2["digit_no_rods_file_kg"] - QUOTED_MASS["digit_thesis_table_4_1"]
    details["no_rods_minus_quoted_46.2099_kg"] = d2["digit_no_rods_file_kg"] - QUOTED_MASS["digit_issue_no_rods"]
    details["full_minus_quoted_47.925_kg"] = d1["digit_file_kg"] - QUOTED_MASS["digit_issue_full"]
    return max(e1, e2), details


def _random_pose(data: mjcf.RobotData, rng):
    joints, balls = {}, {}
    for b in data.joints:
        if b.joint_type == "ball":
            q = rng.normal(size=4)
            balls[b.joint] = q / np.linalg.norm(q)
        else:
            lo, hi = b.range if b.range is not None else (-math.pi, math.pi)
            joints[b.joint] = rng.uniform(lo, hi)
    qb = rng.normal(size=4)
    return rng.uniform(-1, 1, 3), qb / np.linalg.norm(qb), joints, balls


def _mujoco_qpos(model, data, base_pos, base_quat, joints, balls):
    mujoco = _mujoco()
    qpos = mjcf.reference_qpos(data, joints, base_pos, base_quat)
    for j, q in balls.items():
        a = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
        qpos[a:a + 4] = q
    return qpos


def _kinematics_error(robot: str, n_random: int = 5, seed: int = 3):
    """Largest body-frame discrepancy (m) between MuJoCo and numpy at the reference pose and random poses;
    a rotation error counts as the displacement of a point 1 m from the frame origin; the whole-body CoM too."""
    mujoco = _mujoco()
    model, data = mjcf.load_mujoco(robot)
    md = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.name) for b in data.bodies]
    poses = [(data.reference_base_position, data.reference_base_quat, {}, {})]
    poses += [_random_pose(data, rng) for _ in range(n_random)]
    worst = {"position_m": 0.0, "rotation": 0.0, "com_m": 0.0}
    for base_pos, base_quat, joints, balls in poses:
        md.qpos[:] = _mujoco_qpos(model, data, base_pos, base_quat, joints, balls)
        mujoco.mj_kinematics(model, md)
        mujoco.mj_comPos(model, md)
        fk = mjcf.forward_kinematics(data, base_pos, base_quat, joints, balls)
        for b, i in zip(data.bodies, ids):
            R, p = fk[b.name]
            worst["position_m"] = max(worst["position_m"], float(np.abs(md.xpos[i] - p).max()))
            worst["rotation"] = max(worst["rotation"], float(np.abs(md.xmat[i].reshape(3, 3) - R).max()))
        com = mjcf.body_com(data, fk)
        worst["com_m"] = max(worst["com_m"], float(np.abs(md.subtree_com[ids[0]] - com).max()))
    worst["poses"] = len(poses)
    return max(worst["position_m"], worst["rotation"], worst["com_m"]), worst


def _worst_of_digit_files(error_of):
    """``error_of(robot) -> (error, details)`` for digit.toml and digit_no_rods.toml: the larger error, both
    details."""
    e1, d1 = error_of("digit")
    e2, d2 = error_of("digit_no_rods")
    return max(e1, e2), {"digit": d1, "digit_no_rods": d2}


@check("robots.cassie.mjcf_matches_reference_kinematics", tolerance=1e-12, unit="m")
def cassie_mjcf_kinematics():
    """Body frames (origins and rotations) and whole-body CoM of the generated Cassie MJCF, computed by MuJoCo
    (mj_kinematics), against numpy forward kinematics of cassie.toml's origins, quaternions and axes: the
    reference pose and 5 random poses (base, hinges within their ranges, random ball quaternions)."""
    return _kinematics_error("cassie")


@check("robots.digit.mjcf_matches_reference_kinematics", tolerance=1e-12, unit="m")
def digit_mjcf_kinematics():
    """As robots.cassie.mjcf_matches_reference_kinematics, for digit.toml and digit_no_rods.toml."""
    return _worst_of_digit_files(_kinematics_error)


def _inertia_error(robot: str):
    """Largest |I_mujoco - I_file| over bodies (kg m^2): MuJoCo's principal moments rotated by its inertial
    frame against the file's central tensor, both in the body frame; and the CoM offsets (m)."""
    mujoco = _mujoco()
    model, data = mjcf.load_mujoco(robot)
    worst_i = worst_c = 0.0
    for b in data.bodies:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.name)
        R = mjcf.quat_to_matrix(model.body_iquat[i])
        I_mj = R @ np.diag(model.body_inertia[i]) @ R.T
        worst_i = max(worst_i, float(np.abs(I_mj - b.inertia_matrix()).max()))
        worst_c = max(worst_c, float(np.abs(model.body_ipos[i] - b.com).max()))
    return worst_i, {"com_offset_m": worst_c}


@check("robots.cassie.mjcf_matches_data_inertia", tolerance=1e-14, unit="kg m^2")
def cassie_mjcf_inertia():
    """Every body's central inertia tensor as compiled by MuJoCo from the generated MJCF (fullinertia ->
    principal moments and axes) against cassie.toml's [ixx, iyy, izz] and products [ixy, ixz, iyz]; this pins the
    product-of-inertia sign convention. The CoM offsets must agree to the same digits (details)."""
    err, det = _inertia_error("cassie")
    return max(err, det["com_offset_m"]), det


@check("robots.digit.mjcf_matches_data_inertia", tolerance=1e-14, unit="kg m^2")
def digit_mjcf_inertia():
    """As robots.cassie.mjcf_matches_data_inertia, for digit.toml and digit_no_rods.toml."""
    e1, d1 = _inertia_error("digit")
    e2, d2 = _inertia_error("digit_no_rods")
    return max(e1, e2, d1["com_offset_m"], d2["com_offset_m"]), {"digit": d1, "digit_no_rods": d2}


@check("robots.cassie.loop_closure_gap_at_reference_pose", tolerance=1e-6, unit="m")
def cassie_loop_gap():
    """The achilles and plantar loops of cassie.toml, closed at the source's reference pose (knee -45 deg,
    tarsus 58 deg): |p_a - p_b| from numpy kinematics. The loop points point_b were derived by MuJoCo from the
    source model, so the gap measures how faithfully the frames, axes and offsets were transcribed (published
    digits: 6 significant figures, so gaps of ~1e-7 m are rounding)."""
    res = mjcf.loop_closure_residuals(mjcf.load_robot_data("cassie"))
    return max(res.values()), res


@check("robots.digit.loop_closure_gap_at_reference_pose", tolerance=1e-6, unit="m")
def digit_loop_gap():
    """As robots.cassie.loop_closure_gap_at_reference_pose for Digit's six loops at the zero pose, and the
    distance loops of digit_no_rods.toml (their lengths were computed from digit.toml's frames)."""
    r1 = mjcf.loop_closure_residuals(mjcf.load_robot_data("digit"))
    r2 = mjcf.loop_closure_residuals(mjcf.load_robot_data("digit_no_rods"))
    return max(max(r1.values()), max(r2.values())), {"digit": r1, "digit_no_rods": r2}


def _numpy_mass_matrix_and_gravity(data: mjcf.RobotData, base_pos, base_quat, joints, balls):
    """Joint-space mass matrix M (nv x nv, kg m^2 / kg) and gravity force dV/dq (nv,) from the robot file alone,
    in MuJoCo's velocity coordinates: free base (linear velocity in the world, angular velocity in the body
    frame), hinges, ball joints (angular velocity in the child frame).

    .. math::

        M = \\sum_b m_b J_{v,b}^T J_{v,b} + J_{\\omega,b}^T R_b I_b R_b^T J_{\\omega,b}, \\qquad
        \\partial V / \\partial q = \\sum_b m_b g\\, J_{v,b}^T e_z,

    with the Jacobians of each body's CoM velocity and angular velocity built from the world motion axis of
    every dof on the path to the root (rotation axis ``a`` through point ``o``: ``J_v = a x (c - o)``).
    """
    fk = mjcf.forward_kinematics(data, base_pos, base_quat, joints, balls)
    dofs = []  # (owner body, "rot" | "trans", world axis (3,), world point (3,) or None)
    for b in data.bodies:
        R, p = fk[b.name]
        if b.parent == "world":
            dofs += [(b.name, "trans", np.eye(3)[k], None) for k in range(3)]
            dofs += [(b.name, "rot", R[:, k], p) for k in range(3)]
        elif b.joint_type == "revolute":
            dofs.append((b.name, "rot", R @ b.axis, p))
        elif b.joint_type == "prismatic":
            dofs.append((b.name, "trans", R @ b.axis, None))
        elif b.joint_type == "ball":
            dofs += [(b.name, "rot", R[:, k], p) for k in range(3)]
    parent = {b.name: b.parent for b in data.bodies}
    n = len(dofs)
    M, grav = np.zeros((n, n)), np.zeros(n)
    for b in data.bodies:
        path, x = set(), b.name
        while x != "world":
            path.add(x)
            x = parent[x]
        R, p = fk[b.name]
        c = p + R @ b.com
        Jv, Jw = np.zeros((3, n)), np.zeros((3, n))
        for i, (owner, kind, a, o) in enumerate(dofs):
            if owner in path:
                if kind == "rot":
                    Jw[:, i], Jv[:, i] = a, np.cross(a, c - o)
                else:
                    Jv[:, i] = a
        M += b.mass * Jv.T @ Jv + Jw.T @ (R @ b.inertia_matrix() @ R.T) @ Jw
        grav += b.mass * data.gravity * Jv[2]
    return M, grav


def _dynamics_error(robot: str, n_poses: int = 6, seed: int = 11):
    """Relative max-norm differences of MuJoCo's mass matrix (mj_fullM, armature off) and gravity force
    (qfrc_bias at zero velocity) from the numpy ones, over random poses."""
    mujoco = _mujoco()
    model, data = mjcf.load_mujoco(robot, loops=False, armature=False, contacts=False)
    md = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    worst = {"mass_matrix_rel": 0.0, "gravity_rel": 0.0}
    Mmj = np.zeros((model.nv, model.nv))
    for _ in range(n_poses):
        base_pos, base_quat, joints, balls = _random_pose(data, rng)
        md.qpos[:] = _mujoco_qpos(model, data, base_pos, base_quat, joints, balls)
        md.qvel[:] = 0.0
        mujoco.mj_forward(model, md)
        e, col = np.zeros(model.nv), np.zeros(model.nv)
        for k in range(model.nv):  # column by column with mj_mulM (its signature is the same in MuJoCo 3 and 4)
            e[:] = 0.0
            e[k] = 1.0
            mujoco.mj_mulM(model, md, col, e)
            Mmj[:, k] = col
        M, g = _numpy_mass_matrix_and_gravity(data, base_pos, base_quat, joints, balls)
        worst["mass_matrix_rel"] = max(worst["mass_matrix_rel"], float(np.abs(Mmj - M).max() / np.abs(M).max()))
        worst["gravity_rel"] = max(worst["gravity_rel"], float(np.abs(md.qfrc_bias - g).max() / np.abs(g).max()))
    worst["poses"] = n_poses
    return max(worst["mass_matrix_rel"], worst["gravity_rel"]), worst


@check("robots.cassie.mjcf_mass_matrix_and_gravity_match_data", tolerance=1e-12, unit="rel")
def cassie_mjcf_dynamics():
    """The open-chain tree of cassie.toml (loops removed, armature zero): MuJoCo's joint-space mass matrix and
    gravity force at 6 random poses against the same quantities assembled in numpy from the file's masses,
    CoMs, inertias and frames (body Jacobians in MuJoCo's velocity coordinates). Relative to the largest entry."""
    return _dynamics_error("cassie")


@check("robots.digit.mjcf_mass_matrix_and_gravity_match_data", tolerance=1e-12, unit="rel")
def digit_mjcf_dynamics():
    """As robots.cassie.mjcf_mass_matrix_and_gravity_match_data, for digit.toml and digit_no_rods.toml."""
    return _worst_of_digit_files(_dynamics_error)
