"""Robot description files ``models/robots/<name>.toml`` -> MuJoCo MJCF, and their forward kinematics in numpy.

The project's robot files are the single description of RABBIT, Cassie and Digit: the C++ plant builds its
Simbody system from them (``plant/robot.py``) and this module writes the same tree as an MJCF, so MuJoCo (PyPI
``mujoco``, a test dependency) can serve as an independent reference for the plant. Both read the files with
:func:`models.robot_file.read_robot_file` (here also as ``load_robot_data``), which checks every key of
``docs/robots.md``; its data classes (:class:`RobotData`, :class:`Body`, ...) are re-exported here.

Frames (all lengths in m, angles in rad). The child body frame of a joint with coordinate ``q`` is

.. math::

    {}^{P}T_{C}(q) = \\bigl(R(\\mathtt{joint\\_quat\\_wxyz})\\,\\mathrm{Rot}(\\mathtt{joint\\_axis}, q),\\;
    \\mathtt{joint\\_origin}\\bigr),

with ``joint_axis`` in the child frame (MuJoCo's hinge convention with ``ref = 0``); a ball joint's quaternion
``Q`` replaces ``Rot(axis, q)``. Inertias are about the CoM, in body axes, as tensor elements (MuJoCo
``fullinertia``).

Generated MJCF. Bodies, joints and sites keep the file's names; the base is a ``freejoint`` (MuJoCo qpos
``x, y, z, qw, qx, qy, qz``; the plant orders it ``qw, qx, qy, qz, x, y, z``); actuators are ``motor`` elements
with ``gear = 1``, so ``ctrl`` is the joint-side torque (N m), bounded by ``torque_limit``; each contact point
is a sphere of its ``radius`` (at least ``min_contact_radius``) colliding only with the floor; ``point`` loops
are ``connect`` equalities between two sites, ``distance`` loops a spatial tendon held at ``length`` by a
``tendon`` equality. The keyframe ``reference`` holds the file's ``[reference_pose]``.

:func:`standing_pose` solves a consistent standing pose (loops closed, soles flat, CoM over the feet).
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .robot_file import (BASE_COORDINATES, JOINT_NQ, QUAT_NORM_TOL, ROBOTS_DIR, Actuator, Body, Contact, Loop,
                         RobotData, RobotFileError, Spring, read_robot_file, resolve_path, unit_vector)

__all__ = ["BASE_COORDINATES", "JOINT_NQ", "QUAT_NORM_TOL", "ROBOTS_DIR", "Actuator", "Body", "Contact", "Loop",
           "RobotData", "RobotDataError", "Spring", "axis_angle_matrix", "body_com", "forward_kinematics",
           "load_mujoco", "load_robot_data", "loop_closure_residuals", "quat_to_matrix", "reference_qpos",
           "resolve_path", "standing_pose", "to_mjcf", "write_mjcf"]

#: The reader's error under its earlier name here.
RobotDataError = RobotFileError
#: The reader (``models/robot_file.py``) under its earlier name here.
load_robot_data = read_robot_file


# ----------------------------------------------------------------------------------------------------------------
# Kinematics in numpy (independent of MuJoCo)


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3 x 3) of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = unit_vector(np.asarray(q, dtype=float))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``angle`` (rad) about the unit ``axis``."""
    a = unit_vector(np.asarray(axis, dtype=float))
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def forward_kinematics(data: RobotData, base_position=None, base_quat=None, joints=None,
                       balls=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose ``(R, p)`` of every body frame.

    Parameters
    ----------
    data : RobotData
    base_position : (3,) array, optional
        Base body origin in the world (m); default: the reference pose's.
    base_quat : (4,) array, optional
        Base orientation (w, x, y, z); default: the reference pose's.
    joints : dict, optional
        1-DoF joint coordinates by name (rad or m); missing joints take their ``[reference_pose]`` value, else 0.
    balls : dict, optional
        Ball joint quaternions (w, x, y, z) by name; default identity.

    Returns
    -------
    dict
        body name -> (R (3 x 3) world-from-body rotation, p (3,) body origin in the world, m).
    """
    p0 = data.reference_base_position if base_position is None else np.asarray(base_position, float)
    q0 = data.reference_base_quat if base_quat is None else np.asarray(base_quat, float)
    qj = dict(data.reference_joints)
    qj.update(joints or {})
    balls = balls or {}
    out = {}
    for b in data.bodies:
        if b.parent == "world":
            out[b.name] = (quat_to_matrix(q0), np.array(p0, dtype=float))
            continue
        Rp, pp = out[b.parent]
        R = quat_to_matrix(b.quat)
        if b.joint_type == "revolute":
            R = R @ axis_angle_matrix(b.axis, qj.get(b.joint, 0.0))
            p = pp + Rp @ b.origin
        elif b.joint_type == "prismatic":
            p = pp + Rp @ (b.origin + R @ b.axis * qj.get(b.joint, 0.0))
        elif b.joint_type == "ball":
            R = R @ quat_to_matrix(balls.get(b.joint, [1.0, 0, 0, 0]))
            p = pp + Rp @ b.origin
        else:
            p = pp + Rp @ b.origin
        out[b.name] = (Rp @ R, p)
    return out


def loop_closure_residuals(data: RobotData, poses=None) -> dict[str, float]:
    """Per loop: |p_a - p_b| (point loops) or | |p_a - p_b| - length | (distance loops), m, at ``poses``
    (default: the reference pose)."""
    poses = forward_kinematics(data) if poses is None else poses
    out = {}
    for lp in data.loops:
        Ra, pa = poses[lp.body_a]
        Rb, pb = poses[lp.body_b]
        d = np.linalg.norm((pa + Ra @ lp.point_a) - (pb + Rb @ lp.point_b))
        out[lp.name] = float(d if lp.kind == "point" else abs(d - lp.length))
    return out


# ----------------------------------------------------------------------------------------------------------------
# MJCF


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def to_mjcf(robot, *, loops: bool = True, armature: bool = True, damping: bool = True, springs: bool = True,
            frictionloss: bool = True, limits: bool = True, contacts: bool = True, actuators: bool = True,
            timestep: float = 0.0005, min_contact_radius: float = 1e-3, floor_friction: float = 1.0,
            integrator: str = "implicitfast", eq_solref: tuple[float, float] = (0.001, 1.0)) -> str:
    """MJCF text of a robot file (or of a :class:`RobotData`).

    Parameters
    ----------
    robot : str, Path or RobotData
        Robot name (``"cassie"``), file path, or data already read.
    loops : bool
        Close the ``[[loop]]`` chains with equality constraints (False: the open-chain tree).
    armature : bool
        Put the reflected rotor inertia ``rotor_inertia * gear_ratio**2`` of each actuator on its joint
        (only when the file's ``[options] reflected_inertia`` is true).
    damping, springs, frictionloss, limits : bool
        Include joint damping (``joint_damping`` plus spring damping), spring stiffness, dry friction and ranges.
    contacts : bool
        Add the floor plane and one sphere per ``[[contact]]`` (radius ``max(radius, min_contact_radius)``, m).
    actuators : bool
        Add one ``motor`` (gear 1, ctrl = joint torque in N m, ``ctrlrange`` = +-``torque_limit``) per actuator.
    timestep : float
        Integration step (s); 0.0005 s is the source models' and the thesis' 2 kHz plant rate.
    floor_friction : float
        Sliding friction coefficient of the floor (MuJoCo combines geom frictions with max).
    integrator : str
        MuJoCo integrator name.
    eq_solref : (float, float)
        MuJoCo ``solref`` (time constant s, damping ratio) of the loop equalities. MuJoCo's loops are soft: with
        (0.001, 1) (Digit's source value; Cassie's source has 0.005, which lets its loops open by 2 mm under
        standing loads) they hold to about 2e-4 m when standing, not to solver precision. The time constant must
        be at least twice ``timestep``.
    """
    data = robot if isinstance(robot, RobotData) else load_robot_data(robot)
    if data.kind != "3d" or data.base_type != "free":
        raise RobotFileError(f"{data.source}: to_mjcf needs kind = '3d' and a free base, got kind = '{data.kind}', "
                             f"base type '{data.base_type}'")
    acts = {a.joint: a for a in data.actuators}
    spr = {s.joint: s for s in data.springs}
    children: dict[str, list[Body]] = {}
    for b in data.bodies[1:]:
        children.setdefault(b.parent, []).append(b)
    sites: dict[str, list[tuple[str, np.ndarray]]] = {}
    if loops:
        for lp in data.loops:
            sites.setdefault(lp.body_a, []).append((f"{lp.name}:a", lp.point_a))
            sites.setdefault(lp.body_b, []).append((f"{lp.name}:b", lp.point_b))
    geoms: dict[str, list[Contact]] = {}
    if contacts:
        for c in data.contacts:
            geoms.setdefault(c.body, []).append(c)
    q = quoteattr
    lines = [f"<mujoco model={q(data.name)}>",
             f"  <!-- generated by models/mjcf.py from {Path(data.source).name}; do not edit -->",
             '  <compiler angle="radian" autolimits="true" inertiafromgeom="false" balanceinertia="false"/>',
             f'  <option timestep="{_num(timestep)}" gravity="0 0 {_num(-data.gravity)}" integrator={q(integrator)}/>',
             "  <worldbody>"]
    if contacts:
        lines.append(f'    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" '
                     f'friction="{_num(floor_friction)} 0.005 0.0001"/>')

    def emit(b: Body, depth: int):
        ind = "  " * depth
        attrs = f"name={q(b.name)}"
        if b.parent == "world":
            attrs += f' pos="{_vec(data.reference_base_position)}" quat="{_vec(data.reference_base_quat)}"'
        else:
            attrs += f' pos="{_vec(b.origin)}" quat="{_vec(b.quat)}"'
        lines.append(f"{ind}<body {attrs}>")
        if b.parent == "world":
            lines.append(f"{ind}  <freejoint name={q(b.name + ':free')}/>")
        elif b.joint_type != "fixed":
            jt = {"revolute": "hinge", "prismatic": "slide", "ball": "ball"}[b.joint_type]
            j = f"{ind}  <joint name={q(b.joint)} type=\"{jt}\""
            if b.joint_type != "ball":
                j += f' axis="{_vec(b.axis)}"'
            d = (b.damping + (spr[b.joint].damping if b.joint in spr else 0.0)) if damping else 0.0
            if d:
                j += f' damping="{_num(d)}"'
            if springs and b.joint in spr and spr[b.joint].stiffness:
                j += f' stiffness="{_num(spr[b.joint].stiffness)}" springref="{_num(spr[b.joint].rest)}"'
            if limits and b.range is not None:
                j += f' range="{_vec(b.range)}"'
            if frictionloss and b.frictionloss:
                j += f' frictionloss="{_num(b.frictionloss)}"'
            if armature and data.reflected_inertia and b.joint in acts and acts[b.joint].armature:
                j += f' armature="{_num(acts[b.joint].armature)}"'
            lines.append(j + "/>")
        (ixx, iyy, izz), (ixy, ixz, iyz) = b.inertia, b.products
        lines.append(f'{ind}  <inertial pos="{_vec(b.com)}" mass="{_num(b.mass)}" '
                     f'fullinertia="{_vec([ixx, iyy, izz, ixy, ixz, iyz])}"/>')
        for sname, p in sites.get(b.name, []):
            lines.append(f'{ind}  <site name={q(sname)} pos="{_vec(p)}" size="0.005"/>')
        for c in geoms.get(b.name, []):
            r = max(c.radius, min_contact_radius)
            lines.append(f'{ind}  <geom name={q(c.name)} type="sphere" size="{_num(r)}" pos="{_vec(c.pos)}" '
                         'contype="1" conaffinity="0" condim="3"/>')
        for ch in children.get(b.name, []):
            emit(ch, depth + 1)
        lines.append(f"{ind}</body>")

    emit(data.bodies[0], 2)
    lines.append("  </worldbody>")
    if loops and data.loops:
        tendons = [lp for lp in data.loops if lp.kind == "distance"]
        if tendons:
            lines.append("  <tendon>")
            for lp in tendons:
                lines.append(f"    <spatial name={q(lp.name)}><site site={q(lp.name + ':a')}/>"
                             f"<site site={q(lp.name + ':b')}/></spatial>")
            lines.append("  </tendon>")
        # MuJoCo holds a lone tendon at L(qpos0) + polycoef[0]; qpos0 is the zero pose, so the offset is the
        # wanted length minus the points' distance at that pose (numpy kinematics, base at the origin).
        zero = forward_kinematics(data, np.zeros(3), [1.0, 0, 0, 0], {j.joint: 0.0 for j in data.joints})
        lines.append("  <equality>")
        for lp in data.loops:
            if lp.kind == "point":
                lines.append(f"    <connect name={q(lp.name)} site1={q(lp.name + ':a')} site2={q(lp.name + ':b')} "
                             f'solref="{_vec(eq_solref)}"/>')
            else:
                (Ra, pa), (Rb, pb) = zero[lp.body_a], zero[lp.body_b]
                l0 = np.linalg.norm((pa + Ra @ lp.point_a) - (pb + Rb @ lp.point_b))
                lines.append(f'    <tendon name={q(lp.name)} tendon1={q(lp.name)} '
                             f'polycoef="{_num(lp.length - l0)} 0 0 0 0" solref="{_vec(eq_solref)}"/>')
        lines.append("  </equality>")
    if actuators and data.actuators:
        lines.append("  <actuator>")
        for a in data.actuators:
            rng = f' ctrlrange="{_num(-a.torque_limit)} {_num(a.torque_limit)}"' if a.torque_limit else ""
            lines.append(f"    <motor name={q(a.joint)} joint={q(a.joint)} gear=\"1\"{rng}/>")
        lines.append("  </actuator>")
    lines.append("  <keyframe>")
    lines.append(f'    <key name="reference" qpos="{_vec(reference_qpos(data))}"/>')
    lines.append("  </keyframe>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def reference_qpos(data: RobotData, joints=None, base_position=None, base_quat=None) -> np.ndarray:
    """MuJoCo qpos of the generated MJCF for a pose: base ``x, y, z, qw, qx, qy, qz``, then the joints in body
    order (ball joints as identity quaternions). Defaults: the file's ``[reference_pose]``."""
    qj = dict(data.reference_joints)
    qj.update(joints or {})
    p = data.reference_base_position if base_position is None else np.asarray(base_position, float)
    qb = data.reference_base_quat if base_quat is None else unit_vector(np.asarray(base_quat, float))
    out = list(p) + list(qb)
    for b in data.joints:
        out += [1.0, 0.0, 0.0, 0.0] if b.joint_type == "ball" else [qj.get(b.joint, 0.0)]
    return np.array(out, dtype=float)


def write_mjcf(robot, path, **options) -> Path:
    """Write :func:`to_mjcf` of ``robot`` to ``path`` and return the path."""
    p = Path(path)
    p.write_text(to_mjcf(robot, **options))
    return p


def load_mujoco(robot, **options):
    """Compile the generated MJCF in MuJoCo; returns ``(mujoco.MjModel, RobotData)``.

    Keyword options are those of :func:`to_mjcf`. Requires the ``mujoco`` package (``pip install .[test]``).
    """
    import mujoco

    data = robot if isinstance(robot, RobotData) else load_robot_data(robot)
    return mujoco.MjModel.from_xml_string(to_mjcf(data, **options)), data


# ----------------------------------------------------------------------------------------------------------------
# A consistent standing pose (loops closed, soles flat, CoM over the feet), for PD standing and benchmarks


def _rotvec_quat(r) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    th = float(np.linalg.norm(r))
    if th < 1e-12:  # first order; exact to rounding at this size
        return unit_vector(np.concatenate([[1.0], 0.5 * r]))
    return np.concatenate([[math.cos(th / 2)], math.sin(th / 2) * r / th])


def body_com(data: RobotData, poses) -> np.ndarray:
    """Whole-body centre of mass in the world (m) for the body poses of :func:`forward_kinematics`."""
    m = np.array([b.mass for b in data.bodies])
    c = np.array([poses[b.name][1] + poses[b.name][0] @ b.com for b in data.bodies])
    return (m[:, None] * c).sum(axis=0) / m.sum()


def standing_pose(data: RobotData, fixed: dict[str, float], solve: list[str],
                  feet: list[list[str]], mirror: list[tuple[str, str, float]] = (), com_over_feet: bool = True,
                  guess: dict | None = None, tol: float = 1e-12):
    """Solve the joints ``solve`` (and every ball joint) so that all loops close, each group of contact points in
    ``feet`` lies at one height (flat soles), mirrored joint pairs agree, and the CoM is above the mean of all
    contact points in x.

    Parameters
    ----------
    data : RobotData
        The robot (base at the world origin, identity orientation, while solving).
    fixed : dict
        Joint coordinates held at given values (rad); every other 1-DoF joint not in ``solve`` is 0.
    solve : list of str
        1-DoF joints to solve for, started at their ``[reference_pose]`` value (or 0).
    feet : list of list of str
        Contact names per foot; the residual makes their sphere bottoms (pos z - radius) equal within a foot.
    mirror : list of (str, str, float)
        ``(a, b, s)``: joints of ``solve`` kept at ``q_a = s q_b`` (symmetric legs; s = -1 for mirrored axes).
    com_over_feet : bool
        Add the equation CoM x = mean x of the contact points (needs a free pitch joint in ``solve``).
    guess : dict, optional
        First guesses (rad) of joints in ``solve``, to pick the assembly branch of each closed chain.
    tol : float
        ``xtol``, ``ftol`` and ``gtol`` of the final (unbounded) least-squares polish.

    Returns
    -------
    (joints, balls, base_position, residual)
        1-DoF joint values (rad), ball quaternions, base origin putting the lowest sphere bottom at z = 0 (m), and
        the worst loop / flat-foot residual (m).
    """
    from scipy.optimize import least_squares

    balls = [b.joint for b in data.joints if b.joint_type == "ball"]
    byname = {c.name: c for c in data.contacts}

    def first_guess(j):  # the reference value, or the middle of the joint range when that is outside it
        v, r = data.reference_joints.get(j, 0.0), data.body_of_joint(j).range
        return v if r is None or r[0] <= v <= r[1] else 0.5 * (r[0] + r[1])

    guess = guess or {}
    start = np.array([guess.get(j, first_guess(j)) for j in solve] + [0.0] * (3 * len(balls)))

    def unpack(x):
        qj = {b.joint: 0.0 for b in data.joints if b.joint_type != "ball"}
        qj.update(fixed)
        qj.update(dict(zip(solve, x[:len(solve)])))
        qb = {j: _rotvec_quat(x[len(solve) + 3 * k:len(solve) + 3 * k + 3]) for k, j in enumerate(balls)}
        return qj, qb

    def contact_point(poses, c):
        R, p = poses[c.body]
        return p + R @ c.pos

    def residual(x, reg=0.0):
        qj, qb = unpack(x)
        poses = forward_kinematics(data, np.zeros(3), [1.0, 0, 0, 0], qj, qb)
        r = []
        for lp in data.loops:
            (Ra, pa), (Rb, pb) = poses[lp.body_a], poses[lp.body_b]
            d = (pa + Ra @ lp.point_a) - (pb + Rb @ lp.point_b)
            r.extend(d if lp.kind == "point" else [np.linalg.norm(d) - lp.length])
        pts = []
        for foot in feet:
            z = [contact_point(poses, byname[n])[2] - byname[n].radius for n in foot]
            r.extend(np.array(z[1:]) - z[0])
            pts += [contact_point(poses, byname[n]) for n in foot]
        if com_over_feet:
            r.append(body_com(data, poses)[0] - np.mean(pts, axis=0)[0])
        r.extend(qj[a] - sgn * qj[b] for a, b, sgn in mirror)
        if reg:  # the spin of a rod about its own axis is free: keep it small while the branch is found
            r.extend(reg * x[len(solve):])
        return np.array(r)

    lo = np.array([data.body_of_joint(j).range[0] if data.body_of_joint(j).range else -np.inf for j in solve]
                  + [-np.inf] * (3 * len(balls)))
    hi = np.array([data.body_of_joint(j).range[1] if data.body_of_joint(j).range else np.inf for j in solve]
                  + [np.inf] * (3 * len(balls)))
    # within the joint ranges first (this picks the assembly branch), then polished without bounds
    sol = least_squares(residual, np.clip(start, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), xtol=1e-8, ftol=1e-8,
                        gtol=1e-8, max_nfev=100, kwargs={"reg": 1e-3})
    method = "lm" if residual(sol.x).size >= sol.x.size else "trf"
    sol = least_squares(residual, sol.x, method=method, xtol=tol, ftol=tol, gtol=tol, max_nfev=2000)
    qj, qb = unpack(sol.x)
    poses = forward_kinematics(data, np.zeros(3), [1.0, 0, 0, 0], qj, qb)
    bottom = min(contact_point(poses, c)[2] - c.radius for c in data.contacts)
    worst = float(np.abs(residual(sol.x)).max())
    outside = {j: qj[j] for j in solve if data.body_of_joint(j).range is not None
               and not data.body_of_joint(j).range[0] <= qj[j] <= data.body_of_joint(j).range[1]}
    if outside:
        raise RobotFileError(f"{data.source}: standing_pose: joints {outside} (rad) outside their joint_range; "
                             f"give first guesses in another assembly branch")
    return qj, qb, np.array([0.0, 0.0, -bottom]), worst
