"""Robot description files ``models/robots/<name>.toml`` -> MuJoCo MJCF, and their forward kinematics in numpy.

The project's robot files are the single description of RABBIT, Cassie and Digit: the C++ plant builds its
Simbody system from them (``plant/robot.py``) and this module writes the same tree as an MJCF, so MuJoCo (PyPI
``mujoco``, a test dependency) can serve as an independent reference for the plant. The reader here accepts
every key of ``docs/robots.md`` (the plant's keys plus the 3D keys Cassie and Digit need: ``joint_quat_wxyz``,
``joint_type = "ball"``, ``joint_range``, ``joint_damping``, ``joint_frictionloss``, actuator ``torque_limit``
and ``speed_limit``, contact ``radius``, loop ``kind``/``length``, ``[reference_pose]``, ``[source.*]``).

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
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

#: Joint types and their numbers of position coordinates (nq) and speeds (nv).
JOINT_NQ = {"revolute": 1, "prismatic": 1, "ball": 4, "fixed": 0}
#: Base coordinate names, plant order, per ``[base] type``.
BASE_COORDINATES = {"planar": ["x", "z", "pitch"], "fixed": [], "free": ["qw", "qx", "qy", "qz", "x", "y", "z"]}
#: A joint quaternion whose norm is farther than this from 1 is an error (published digits are rounded to ~1e-6).
QUAT_NORM_TOL = 1e-5


class RobotDataError(ValueError):
    """A robot description file is malformed; the message names the file, the table and key, expected and got."""


# ----------------------------------------------------------------------------------------------------------------
# Data classes (read-only views of one robot file)


@dataclass(frozen=True)
class Body:
    """One rigid body and the joint to its parent (see the module docstring for the frame convention).

    ``origin`` (3,) m; ``quat`` (4,) unit (w, x, y, z); ``axis`` (3,) unit, child frame; ``range`` (2,) rad or
    None; ``damping`` N m s/rad; ``frictionloss`` N m; ``mass`` kg; ``com`` (3,) m; ``inertia`` (3,) and
    ``products`` (3,) kg m^2 (xy, xz, yz tensor elements, about the CoM).
    """

    name: str
    parent: str
    joint: str
    joint_type: str
    origin: np.ndarray
    quat: np.ndarray
    axis: np.ndarray
    range: tuple[float, float] | None
    damping: float
    frictionloss: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    products: np.ndarray

    def inertia_matrix(self) -> np.ndarray:
        """Central inertia tensor (3 x 3, kg m^2, body axes)."""
        (ixx, iyy, izz), (ixy, ixz, iyz) = self.inertia, self.products
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@dataclass(frozen=True)
class Actuator:
    """A joint-side actuator: ``gear_ratio`` (-), ``rotor_inertia`` (kg m^2, motor side), ``torque_limit`` (N m,
    joint side, symmetric, None = unlimited), ``speed_limit`` (rad/s, joint side, None = not given)."""

    joint: str
    gear_ratio: float
    rotor_inertia: float
    torque_limit: float | None
    speed_limit: float | None

    @property
    def armature(self) -> float:
        """Reflected rotor inertia ``rotor_inertia * gear_ratio**2`` (kg m^2, joint side)."""
        return self.rotor_inertia * self.gear_ratio ** 2


@dataclass(frozen=True)
class Contact:
    """A contact sphere of ``radius`` (m) centred at ``pos`` (m, body frame) on ``body``."""

    name: str
    body: str
    pos: np.ndarray
    radius: float


@dataclass(frozen=True)
class Spring:
    """Joint spring-damper ``tau = -stiffness (q - rest) - damping qdot``."""

    joint: str
    stiffness: float
    rest: float
    damping: float


@dataclass(frozen=True)
class Loop:
    """Loop closure: ``kind = "point"``: point_a on body_a coincides with point_b on body_b (3 equations);
    ``kind = "distance"``: the two points stay ``length`` apart (1 equation, a massless rod)."""

    name: str
    kind: str
    body_a: str
    point_a: np.ndarray
    body_b: str
    point_b: np.ndarray
    length: float | None


@dataclass(frozen=True)
class RobotData:
    """Everything of one robot file that the MJCF and the kinematics need (``source`` is the file path)."""

    name: str
    source: str
    kind: str
    gravity: float
    base_body: str
    base_type: str
    coordinates: list[str]
    bodies: list[Body]
    actuators: list[Actuator] = field(default_factory=list)
    contacts: list[Contact] = field(default_factory=list)
    springs: list[Spring] = field(default_factory=list)
    loops: list[Loop] = field(default_factory=list)
    reflected_inertia: bool = False
    reference_base_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    reference_base_quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    reference_joints: dict[str, float] = field(default_factory=dict)
    sources: dict[str, dict] = field(default_factory=dict)

    @property
    def total_mass(self) -> float:
        """Sum of the body masses (kg)."""
        return float(math.fsum(b.mass for b in self.bodies))

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"{self.source}: no body '{name}'. Valid names: {[b.name for b in self.bodies]}")

    def body_of_joint(self, joint: str) -> Body:
        for b in self.bodies[1:]:
            if b.joint == joint:
                return b
        raise KeyError(f"{self.source}: no joint '{joint}'. Valid names: {[b.joint for b in self.joints]}")

    @property
    def joints(self) -> list[Body]:
        """The bodies with a moving joint (revolute, prismatic, ball), in file order."""
        return [b for b in self.bodies[1:] if JOINT_NQ[b.joint_type] > 0]


# ----------------------------------------------------------------------------------------------------------------
# Reader


class _Table:
    """Typed access to one TOML table; every key must be read, unknown keys are errors."""

    def __init__(self, data, where: str, source: str):
        if not isinstance(data, dict):
            raise RobotDataError(f"{source}: {where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.source, self.used = data, where, source, set()

    def err(self, key, expected, got) -> RobotDataError:
        return RobotDataError(f"{self.source}: {self.where}: key '{key}': expected {expected}, got {got!r}")

    def get(self, key, kind, default=..., check=None, expected=None):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise RobotDataError(f"{self.source}: {self.where}: missing key '{key}' (expected {expected or kind})")
            return default
        v = self.data[key]

        def num(x):
            return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

        if kind == "number":
            ok, exp = num(v), "a finite number"
            v = float(v) if ok else v
        elif kind.startswith("vec"):
            n = int(kind[3:])
            ok, exp = isinstance(v, list) and len(v) == n and all(num(c) for c in v), f"a list of {n} finite numbers"
            v = np.array(v, dtype=float) if ok else v
        elif kind == "str":
            ok, exp = isinstance(v, str) and v != "", "a non-empty string"
        elif kind == "bool":
            ok, exp = isinstance(v, bool), "true or false"
        elif kind == "list":
            ok, exp = isinstance(v, list), "a list"
        elif kind == "table":
            ok, exp = isinstance(v, dict), "a table"
        else:  # pragma: no cover
            raise AssertionError(kind)
        if not ok or (check is not None and not check(v)):
            raise self.err(key, expected or exp, v.tolist() if isinstance(v, np.ndarray) else v)
        return v

    def finish(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise RobotDataError(f"{self.source}: {self.where}: unknown key(s) {extra}; valid: {sorted(self.used)}")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _tables(doc, key, src) -> list:
    v = doc.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise RobotDataError(f"{src}: key '{key}': expected an array of tables [[{key}]], got {type(v).__name__}")
    return v


def resolve_path(robot) -> Path:
    """``"cassie"`` -> ``models/robots/cassie.toml``; a path is returned as is."""
    p = Path(robot)
    if p.suffix == ".toml" or p.exists():
        return p
    return ROBOTS_DIR / f"{robot}.toml"


def load_robot_data(robot) -> RobotData:
    """Read and check a robot file (``models/robots/<robot>.toml`` or a path).

    Raises
    ------
    RobotDataError
        Naming the file, the table and key, what was expected and what was found.
    """
    path = resolve_path(robot)
    src = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        known = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))
        raise RobotDataError(f"{src}: cannot read the file ({exc.strerror}); robots in {ROBOTS_DIR}: {known}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotDataError(f"{src}: not valid TOML: {exc}") from None
    known = {"meta", "base", "body", "actuator", "contact", "spring", "loop", "options", "reference_pose", "source"}
    extra = sorted(set(doc) - known)
    if extra:
        raise RobotDataError(f"{src}: unknown top-level key(s) {extra}; valid: {sorted(known)}")
    if "meta" not in doc:
        raise RobotDataError(f"{src}: missing table [meta]")
    meta = _Table(doc["meta"], "[meta]", src)
    name = meta.get("name", "str")
    kind = meta.get("kind", "str", "planar", lambda v: v in ("planar", "3d"), "'planar' or '3d'")
    gravity = meta.get("gravity", "number", 9.81, lambda v: v >= 0, "a number >= 0 (m/s^2)")
    coords = meta.get("coordinates", "list", None)
    meta.finish()
    if "base" not in doc:
        raise RobotDataError(f"{src}: missing table [base]")
    base = _Table(doc["base"], "[base]", src)
    base_body = base.get("body", "str")
    base_type = base.get("type", "str", check=lambda v: v in BASE_COORDINATES,
                         expected="one of 'planar', 'fixed', 'free'")
    base.finish()

    bodies: list[Body] = []
    names = ["world"]
    raw_bodies = _tables(doc, "body", src)
    if not raw_bodies:
        raise RobotDataError(f"{src}: missing [[body]] tables (at least one is required)")
    for k, t in enumerate(raw_bodies):
        tb = _Table(t, f"[[body]] #{k + 1} ('{t.get('name', '?')}')", src)
        bname = tb.get("name", "str")
        parent = tb.get("parent", "str")
        if bname in names:
            raise tb.err("name", "a unique body name", bname)
        if parent not in names:
            raise tb.err("parent", f"'world' or a body listed before it {names}", parent)
        if (parent == "world") != (k == 0):
            raise tb.err("parent", "'world' for the first body only", parent)
        if k == 0 and bname != base_body:
            raise RobotDataError(f"{src}: [base] key 'body': expected the first body '{bname}', got '{base_body}'")
        joint, jtype, origin = "", "free", np.zeros(3)
        quat, axis, rng, damping, friction = np.array([1.0, 0, 0, 0]), np.array([0.0, 1, 0]), None, 0.0, 0.0
        if k > 0:
            joint = tb.get("joint", "str")
            jtype = tb.get("joint_type", "str", "revolute", lambda v: v in JOINT_NQ,
                           f"one of {sorted(JOINT_NQ)}")
            origin = tb.get("joint_origin", "vec3", np.zeros(3))
            quat = tb.get("joint_quat_wxyz", "vec4", np.array([1.0, 0, 0, 0]),
                          lambda v: abs(np.linalg.norm(v) - 1.0) <= QUAT_NORM_TOL,
                          f"a unit quaternion [w, x, y, z] (norm within {QUAT_NORM_TOL} of 1)")
            quat = _unit(quat)
            axis = _unit(tb.get("joint_axis", "vec3", np.array([0.0, 1, 0]), lambda v: np.linalg.norm(v) > 0,
                                "a non-zero 3-vector"))
            r = tb.get("joint_range", "vec2", None, lambda v: v[0] < v[1], "[lower, upper] with lower < upper (rad)")
            rng = None if r is None else (float(r[0]), float(r[1]))
            if rng is not None and jtype not in ("revolute", "prismatic"):
                raise tb.err("joint_range", "no range on a ball or fixed joint", rng)
            damping = tb.get("joint_damping", "number", 0.0, lambda v: v >= 0, "a number >= 0 (N m s/rad)")
            friction = tb.get("joint_frictionloss", "number", 0.0, lambda v: v >= 0, "a number >= 0 (N m)")
        mass = tb.get("mass", "number", check=lambda v: v >= 0, expected="a number >= 0 (kg)")
        com = tb.get("com", "vec3", np.zeros(3))
        iyy = tb.get("inertia_yy", "number", None, lambda v: v >= 0, "a number >= 0 (kg m^2)")
        inertia = tb.get("inertia", "vec3", None, lambda v: v.min() >= 0, "[ixx, iyy, izz] >= 0 (kg m^2)")
        products = tb.get("inertia_products", "vec3", np.zeros(3))
        tb.get("length", "number", 0.0)  # informational (RABBIT)
        tb.finish()
        if inertia is None:
            if iyy is None:
                raise RobotDataError(f"{src}: {tb.where}: missing key 'inertia' ([ixx, iyy, izz]) or 'inertia_yy'")
            if kind != "planar":
                raise tb.err("inertia_yy", "'inertia' = [ixx, iyy, izz] for a 3d robot", iyy)
            inertia = np.array([iyy, iyy, iyy])
        b = Body(bname, parent, joint, jtype, origin, quat, axis, rng, damping, friction, mass, com, inertia, products)
        if mass > 0:
            ev = np.linalg.eigvalsh(b.inertia_matrix())
            if ev.min() <= 0 or 2 * ev.max() > ev.sum() * (1 + 1e-9):
                raise RobotDataError(f"{src}: {tb.where}: keys 'inertia', 'inertia_products': expected a positive "
                                     f"definite central inertia satisfying the triangle inequality, got principal "
                                     f"moments {ev.tolist()}")
        bodies.append(b)
        names.append(bname)

    moving = [b for b in bodies[1:] if JOINT_NQ[b.joint_type] > 0]
    expected = list(BASE_COORDINATES[base_type])
    for b in moving:
        expected += [b.joint] if JOINT_NQ[b.joint_type] == 1 else [f"{b.joint}:{c}" for c in ("qw", "qx", "qy", "qz")]
    if coords is not None and list(coords) != expected:
        raise RobotDataError(f"{src}: [meta] key 'coordinates': expected {expected} (base, then joints in body "
                             f"order; a ball joint j as j:qw, j:qx, j:qy, j:qz), got {coords}")
    one_dof = [b.joint for b in moving if JOINT_NQ[b.joint_type] == 1]

    def joint_of(tb, key):
        j = tb.get(key, "str")
        if j not in one_dof:
            raise tb.err(key, f"one of the 1-DoF joints {one_dof}", j)
        return j

    def body_of(tb, key):
        return tb.get(key, "str", check=lambda v: v in names[1:], expected=f"one of the bodies {names[1:]}")

    actuators = []
    for k, t in enumerate(_tables(doc, "actuator", src)):
        tb = _Table(t, f"[[actuator]] #{k + 1}", src)
        a = Actuator(joint_of(tb, "joint"),
                     tb.get("gear_ratio", "number", 1.0, lambda v: v > 0, "a number > 0"),
                     tb.get("rotor_inertia", "number", 0.0, lambda v: v >= 0, "a number >= 0 (kg m^2)"),
                     tb.get("torque_limit", "number", None, lambda v: v > 0, "a number > 0 (N m, joint side)"),
                     tb.get("speed_limit", "number", None, lambda v: v > 0, "a number > 0 (rad/s, joint side)"))
        tb.finish()
        if a.joint in [x.joint for x in actuators]:
            raise tb.err("joint", "at most one actuator per joint", a.joint)
        actuators.append(a)
    contacts = []
    for k, t in enumerate(_tables(doc, "contact", src)):
        tb = _Table(t, f"[[contact]] #{k + 1}", src)
        c = Contact(tb.get("name", "str"), body_of(tb, "body"), tb.get("pos", "vec3", np.zeros(3)),
                    tb.get("radius", "number", 0.0, lambda v: v >= 0, "a number >= 0 (m)"))
        for key, kind_, d in (("restitution", "number", 0.0), ("bilateral", "bool", False),
                              ("enabled", "bool", True), ("release_on_impact", "bool", False)):
            tb.get(key, kind_, d)  # plant options, not part of the MJCF
        tb.finish()
        contacts.append(c)
    springs = []
    for k, t in enumerate(_tables(doc, "spring", src)):
        tb = _Table(t, f"[[spring]] #{k + 1}", src)
        s = Spring(joint_of(tb, "joint"),
                   tb.get("stiffness", "number", check=lambda v: v >= 0, expected="a number >= 0"),
                   tb.get("rest", "number", 0.0),
                   tb.get("damping", "number", 0.0, lambda v: v >= 0, "a number >= 0"))
        tb.finish()
        if s.joint in [x.joint for x in springs]:
            raise tb.err("joint", "at most one spring per joint", s.joint)
        if next(b for b in moving if b.joint == s.joint).damping and s.damping:
            raise tb.err("damping", f"no spring damping on '{s.joint}', which has joint_damping (give the joint's "
                         f"damping in one place)", s.damping)
        springs.append(s)
    loops = []
    for k, t in enumerate(_tables(doc, "loop", src)):
        tb = _Table(t, f"[[loop]] #{k + 1}", src)
        lname = tb.get("name", "str")
        lkind = tb.get("kind", "str", "point", lambda v: v in ("point", "distance"), "'point' or 'distance'")
        ba, pa = body_of(tb, "body_a"), tb.get("point_a", "vec3", np.zeros(3))
        bb, pb = body_of(tb, "body_b"), tb.get("point_b", "vec3", np.zeros(3))
        length = tb.get("length", "number", None, lambda v: v > 0, "a number > 0 (m)")
        tb.finish()
        if (lkind == "distance") != (length is not None):
            raise tb.err("length", "a length for kind = 'distance' and none for kind = 'point'", length)
        if ba == bb:
            raise tb.err("body_b", "a body other than body_a", bb)
        loops.append(Loop(lname, lkind, ba, pa, bb, pb, length))
    opts = _Table(doc.get("options", {}), "[options]", src)
    reflected = opts.get("reflected_inertia", "bool", False)
    for key in ("joint_stop_stiffness", "joint_stop_damping"):  # the plant's stop law; the MJCF's limits (limits=True)
        opts.get(key, "number", 0.0)                            # use MuJoCo's own soft limit constraint
    opts.get("joint_stops", "bool", False)
    opts.finish()
    rp = _Table(doc.get("reference_pose", {}), "[reference_pose]", src)
    rpos = rp.get("base_position", "vec3", np.zeros(3))
    rquat = _unit(rp.get("base_quat_wxyz", "vec4", np.array([1.0, 0, 0, 0]),
                         lambda v: abs(np.linalg.norm(v) - 1) <= QUAT_NORM_TOL, "a unit quaternion [w, x, y, z]"))
    rjoints = rp.get("joints", "table", {})
    rp.finish()
    for j, v in rjoints.items():
        if j not in one_dof or not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
            raise RobotDataError(f"{src}: [reference_pose.joints] key '{j}': expected one of the 1-DoF joints "
                                 f"{one_dof} = a finite angle (rad), got {v!r}")
    sources = doc.get("source", {})
    if not isinstance(sources, dict) or not all(isinstance(v, dict) for v in sources.values()):
        raise RobotDataError(f"{src}: key 'source': expected tables [source.<id>] (repo, path, commit, kind)")
    return RobotData(name, src, kind, gravity, base_body, base_type, expected, bodies, actuators, contacts, springs,
                     loops, reflected, rpos, rquat, {j: float(v) for j, v in rjoints.items()}, dict(sources))


# ----------------------------------------------------------------------------------------------------------------
# Kinematics in numpy (independent of MuJoCo)


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3 x 3) of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = _unit(np.asarray(q, dtype=float))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by ``angle`` (rad) about the unit ``axis``."""
    a = _unit(np.asarray(axis, dtype=float))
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
        raise RobotDataError(f"{data.source}: to_mjcf needs kind = '3d' and a free base, got kind = '{data.kind}', "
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
    qb = data.reference_base_quat if base_quat is None else _unit(np.asarray(base_quat, float))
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
        return _unit(np.concatenate([[1.0], 0.5 * r]))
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
        raise RobotDataError(f"{data.source}: standing_pose: joints {outside} (rad) outside their joint_range; "
                             f"give first guesses in another assembly branch")
    return qj, qb, np.array([0.0, 0.0, -bottom]), worst
