"""The robot description files ``models/robots/<name>.toml``: one reader for every model built from them.

:func:`read_robot_file` checks every key of ``docs/robots.md`` once and returns a :class:`RobotData`; the
plant (``plant/robot.py``, Simbody specs), the MJCF writer and kinematics (``models/mjcf.py``) and the symbolic
RABBIT model (``models/rabbit_symbolic.py``) convert that result. A malformed file raises
:class:`RobotFileError` (a ``ValueError``) whose message names the file, the table and key, what was expected
and what was found, e.g. ``rabbit.toml: [[body]] #2 ('right_femur'): key 'mass': expected a number >= 0 (kg),
got -1.0``.

Frames and units are those of ``docs/robots.md``: lengths in m, angles in rad, ``joint_axis`` in the child
frame, inertias about the CoM in body axes (tensor elements). Quaternions and axes are normalised on reading.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

#: Joint types and their numbers of position coordinates (nq).
JOINT_NQ = {"revolute": 1, "prismatic": 1, "ball": 4, "fixed": 0}
#: Base coordinate names, plant order, per ``[base] type``.
BASE_COORDINATES = {"planar": ["x", "z", "pitch"], "fixed": [], "free": ["qw", "qx", "qy", "qz", "x", "y", "z"]}
#: A quaternion whose norm is farther than this from 1 is an error (published digits are rounded to ~1e-6).
QUAT_NORM_TOL = 1e-5
TOP_LEVEL_TABLES = ("meta", "base", "body", "actuator", "contact", "spring", "loop", "options", "reference_pose",
                    "source")


class RobotFileError(ValueError):
    """A robot or terrain description is malformed; the message names the file, the table and key, what was
    expected and what was found."""


# ----------------------------------------------------------------------------------------------------------------
# What a robot file holds


@dataclass(frozen=True)
class Body:
    """One rigid body and the joint to its parent.

    ``origin`` (3,) m; ``quat`` (4,) unit (w, x, y, z); ``axis`` (3,) unit, child frame; ``range`` (2,) rad or
    None; ``damping`` N m s/rad; ``frictionloss`` N m; ``mass`` kg; ``com`` (3,) m; ``inertia`` (3,) and
    ``products`` (3,) kg m^2 (xy, xz, yz tensor elements, about the CoM). The base body (the first) has no
    joint: ``joint = ""``, ``joint_type = "free"``. ``rod_spin_damping`` (ball joints of two-ball rods only):
    False = the joint damping leaves the rod's spin about its own axis undamped (docs/plant.md, "Rod spin").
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
    rod_spin_damping: bool = True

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
    """A contact sphere of ``radius`` (m) centred at ``pos`` (m, body frame) on ``body``, and the plant's
    options for it (``restitution``, ``bilateral``, ``enabled``, ``release_on_impact``, ``ignore_scuffing``)."""

    name: str
    body: str
    pos: np.ndarray
    radius: float
    restitution: float = 0.0
    bilateral: bool = False
    enabled: bool = True
    release_on_impact: bool = False
    ignore_scuffing: bool = False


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
    """Everything one robot file says, checked (``source`` is the file path, ``coordinates`` the plant's
    coordinate order: base, then the moving joints in body order)."""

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
    joint_stop_stiffness: float = 0.0  #: N m/rad, [options]; 0 = no joint stops
    joint_stop_damping: float = 0.0  #: N m s/rad, [options]
    joint_stops: bool = False  #: [options] joint_stops (default: a stiffness > 0 is given)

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

    @property
    def one_dof_joints(self) -> list[str]:
        """The names of the revolute and prismatic joints, in body order."""
        return [b.joint for b in self.joints if JOINT_NQ[b.joint_type] == 1]


# ----------------------------------------------------------------------------------------------------------------
# Reading


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class Table:
    """Typed access to one TOML table of a description file; every key must be read, unknown keys are errors.

    ``get(key, kind, default, check, expected)``: kinds ``number``, ``int``, ``str`` (non-empty), ``bool``,
    ``list``, ``table`` and ``vecN`` (N finite numbers, returned as an array); without a default the key is
    required; ``check`` is a further test of the value, ``expected`` the text of the error when it fails.
    """

    def __init__(self, data, where: str, source: str):
        if not isinstance(data, dict):
            raise RobotFileError(f"{source}: {where}: expected a table, got {type(data).__name__}")
        self.data, self.where, self.source, self.used = data, where, source, set()

    def err(self, key, expected, got) -> RobotFileError:
        return RobotFileError(f"{self.source}: {self.where}: key '{key}': expected {expected}, got {got!r}")

    def get(self, key, kind, default=..., check=None, expected=None):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise RobotFileError(f"{self.source}: {self.where}: missing key '{key}' (expected {expected or kind})")
            return default
        v = self.data[key]
        if kind == "number":
            ok, exp = _finite(v), "a finite number"
            v = float(v) if ok else v
        elif kind.startswith("vec"):
            n = int(kind[3:])
            ok, exp = isinstance(v, list) and len(v) == n and all(_finite(c) for c in v), f"a list of {n} finite numbers"
            v = np.array(v, dtype=float) if ok else v
        elif kind == "str":
            ok, exp = isinstance(v, str) and v != "", "a non-empty string"
        elif kind == "bool":
            ok, exp = isinstance(v, bool), "true or false"
        elif kind == "int":
            ok, exp = isinstance(v, int) and not isinstance(v, bool), "an integer"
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
            raise RobotFileError(f"{self.source}: {self.where}: unknown key(s) {extra}; valid: {sorted(self.used)}")


def array_of_tables(doc: dict, key: str, src: str) -> list[dict]:
    """The ``[[key]]`` tables of ``doc`` (none: an empty list)."""
    v = doc.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise RobotFileError(f"{src}: key '{key}': expected an array of tables [[{key}]], got {type(v).__name__}")
    return v


def _numbered_tables(doc: dict, key: str, src: str) -> list[Table]:
    """A :class:`Table` for each ``[[key]]`` entry, named ``[[key]] #n`` (from 1) in the errors."""
    return [Table(t, f"[[{key}]] #{k + 1}", src) for k, t in enumerate(array_of_tables(doc, key, src))]


def resolve_path(robot) -> Path:
    """``"cassie"`` -> ``models/robots/cassie.toml``; a path is returned as is."""
    p = Path(robot)
    if p.suffix == ".toml" or p.exists():
        return p
    return ROBOTS_DIR / f"{robot}.toml"


def read_toml(robot) -> tuple[dict, str]:
    """The parsed TOML document of a description file (a path or a name in ``models/robots/``) and its path."""
    path = resolve_path(robot)
    src = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        known = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))
        raise RobotFileError(f"{src}: cannot read the file ({exc.strerror}); robots in {ROBOTS_DIR}: {known}") from None
    try:
        return tomllib.loads(text), src
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{src}: not valid TOML: {exc}") from None


def unit_vector(v: np.ndarray) -> np.ndarray:
    """``v`` divided by its Euclidean norm."""
    return v / np.linalg.norm(v)


def _is_unit_quat(v: np.ndarray) -> bool:
    return abs(np.linalg.norm(v) - 1.0) <= QUAT_NORM_TOL


UNIT_QUAT = f"a unit quaternion [w, x, y, z] (norm within {QUAT_NORM_TOL} of 1)"


def _read_body(tb: Table, k: int, kind: str, names: list[str], base_body: str) -> Body:
    """Body ``k`` (0: the base), its parent among ``names`` (the bodies before it, after 'world')."""
    bname = tb.get("name", "str")
    parent = tb.get("parent", "str")
    if bname in names:
        raise tb.err("name", "a unique body name", bname)
    if parent not in names:
        raise tb.err("parent", f"'world' or a body listed before it {names}", parent)
    if (parent == "world") != (k == 0):
        raise tb.err("parent", "'world' for the first body only", parent)
    if k == 0 and bname != base_body:
        raise RobotFileError(f"{tb.source}: [base] key 'body': expected the first body '{bname}', got '{base_body}'")
    joint, jtype, origin = "", "free", np.zeros(3)
    quat, axis, rng, damping, friction = np.array([1.0, 0, 0, 0]), np.array([0.0, 1, 0]), None, 0.0, 0.0
    rod_spin = True
    if k > 0:
        joint = tb.get("joint", "str")
        jtype = tb.get("joint_type", "str", "revolute", lambda v: v in JOINT_NQ, f"one of {sorted(JOINT_NQ)}")
        if jtype == "ball" and kind == "planar":
            raise tb.err("joint_type", "not 'ball' in a planar robot", jtype)
        origin = tb.get("joint_origin", "vec3", np.zeros(3))
        quat = unit_vector(tb.get("joint_quat_wxyz", "vec4", np.array([1.0, 0, 0, 0]), _is_unit_quat, UNIT_QUAT))
        axis = unit_vector(tb.get("joint_axis", "vec3", np.array([0.0, 1, 0]), lambda v: np.linalg.norm(v) > 0,
                            "a non-zero 3-vector (child frame)"))
        r = tb.get("joint_range", "vec2", None, lambda v: v[0] < v[1], "[lower, upper] with lower < upper (rad)")
        rng = None if r is None else (float(r[0]), float(r[1]))
        if rng is not None and JOINT_NQ[jtype] != 1:
            raise tb.err("joint_range", "no range on a ball or fixed joint", list(rng))
        damping = tb.get("joint_damping", "number", 0.0, lambda v: v >= 0, "a number >= 0 (N m s/rad)")
        friction = tb.get("joint_frictionloss", "number", 0.0, lambda v: v >= 0, "a number >= 0 (N m)")
        if jtype == "fixed" and (damping or friction):
            raise tb.err("joint_damping", "no damping or friction on a fixed joint", damping or friction)
        rod_spin = tb.get("rod_spin_damping", "bool", True)
        if not rod_spin and jtype != "ball":
            raise tb.err("rod_spin_damping", "true (the default) on a joint that is not a ball joint", rod_spin)
    mass = tb.get("mass", "number", check=lambda v: v >= 0, expected="a number >= 0 (kg)")
    com = tb.get("com", "vec3", np.zeros(3))
    iyy = tb.get("inertia_yy", "number", None, lambda v: v >= 0, "a number >= 0 (kg m^2)")
    inertia = tb.get("inertia", "vec3", None, lambda v: v.min() >= 0, "[ixx, iyy, izz] >= 0 (kg m^2)")
    products = tb.get("inertia_products", "vec3", np.zeros(3))
    tb.get("length", "number", 0.0)  # informational (RABBIT)
    tb.finish()
    if inertia is None:
        if iyy is None:
            raise RobotFileError(f"{tb.source}: {tb.where}: missing key 'inertia' ([ixx, iyy, izz]) or 'inertia_yy'")
        if kind != "planar":
            raise tb.err("inertia_yy", "'inertia' = [ixx, iyy, izz] for a 3d robot", iyy)
        inertia = np.array([iyy, iyy, iyy])  # only iyy acts in planar motion; ixx = izz = iyy keeps it valid
    b = Body(bname, parent, joint, jtype, origin, quat, axis, rng, damping, friction, mass, com, inertia, products,
             rod_spin)
    point_mass = not (inertia.any() or products.any())
    if mass > 0 and not point_mass:
        ev = np.linalg.eigvalsh(b.inertia_matrix())
        if ev.min() <= 0 or 2 * ev.max() > ev.sum() * (1 + 1e-9):
            raise RobotFileError(f"{tb.source}: {tb.where}: keys 'inertia', 'inertia_products': expected a positive "
                                 f"definite central inertia satisfying the triangle inequality (or all zero: a "
                                 f"point mass), got principal moments {ev.tolist()}")
    return b


def _read_bodies(doc: dict, src: str, kind: str, base_body: str) -> list[Body]:
    raw_bodies = array_of_tables(doc, "body", src)
    if not raw_bodies:
        raise RobotFileError(f"{src}: missing [[body]] tables (at least one is required)")
    bodies: list[Body] = []
    names = ["world"]
    for k, t in enumerate(raw_bodies):
        tb = Table(t, f"[[body]] #{k + 1} ('{t.get('name', '?')}')", src)
        b = _read_body(tb, k, kind, names, base_body)
        bodies.append(b)
        names.append(b.name)
    return bodies


def _coordinates(base_type: str, bodies: list[Body]) -> list[str]:
    names = list(BASE_COORDINATES[base_type])
    for b in bodies[1:]:
        if JOINT_NQ[b.joint_type] == 1:
            names.append(b.joint)
        elif b.joint_type == "ball":
            names += [f"{b.joint}:{c}" for c in ("qw", "qx", "qy", "qz")]
    return names


def _read_actuators(doc, src, joint_of) -> list[Actuator]:
    actuators = []
    for tb in _numbered_tables(doc, "actuator", src):
        a = Actuator(joint_of(tb, "joint"),
                     tb.get("gear_ratio", "number", 1.0, lambda v: v > 0, "a number > 0"),
                     tb.get("rotor_inertia", "number", 0.0, lambda v: v >= 0, "a number >= 0 (kg m^2)"),
                     tb.get("torque_limit", "number", None, lambda v: v > 0, "a number > 0 (N m, joint side)"),
                     tb.get("speed_limit", "number", None, lambda v: v > 0, "a number > 0 (rad/s, joint side)"))
        tb.finish()
        if a.joint in [x.joint for x in actuators]:
            raise tb.err("joint", "at most one actuator per joint", a.joint)
        actuators.append(a)
    return actuators


def _read_contacts(doc, src, body_of) -> list[Contact]:
    contacts = []
    for tb in _numbered_tables(doc, "contact", src):
        contacts.append(Contact(
            tb.get("name", "str"), body_of(tb, "body"), tb.get("pos", "vec3", np.zeros(3)),
            tb.get("radius", "number", 0.0, lambda v: v >= 0, "a number >= 0 (m)"),
            tb.get("restitution", "number", 0.0, lambda v: 0 <= v <= 1, "a number in [0, 1]"),
            tb.get("bilateral", "bool", False), tb.get("enabled", "bool", True),
            tb.get("release_on_impact", "bool", False), tb.get("ignore_scuffing", "bool", False)))
        tb.finish()
    return contacts


def _read_springs(doc, src, joint_of, bodies: list[Body]) -> list[Spring]:
    springs = []
    for tb in _numbered_tables(doc, "spring", src):
        s = Spring(joint_of(tb, "joint"),
                   tb.get("stiffness", "number", check=lambda v: v >= 0, expected="a number >= 0"),
                   tb.get("rest", "number", 0.0),
                   tb.get("damping", "number", 0.0, lambda v: v >= 0, "a number >= 0"))
        tb.finish()
        if s.joint in [x.joint for x in springs]:
            raise tb.err("joint", "at most one spring per joint", s.joint)
        if next(b for b in bodies[1:] if b.joint == s.joint).damping:
            if s.damping:
                raise tb.err("damping", f"no spring damping on '{s.joint}', which has joint_damping (give the "
                                        "joint's damping in one place, never both)", s.damping)
            raise tb.err("joint", "a joint without joint_damping (a spring joint's damping is its [[spring]] "
                                  "damping, never both)", s.joint)
        springs.append(s)
    return springs


def _read_loops(doc, src, body_of) -> list[Loop]:
    loops = []
    for tb in _numbered_tables(doc, "loop", src):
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
    return loops


#: m: a rod whose spin is left undamped must have its CoM this close to the line through its ball centres, so that
#: gravity exerts no torque about it (the spin is a null mode); Digit's toe rods are 4e-4 m off and swing as pendula
ROD_COM_OFF_AXIS_TOL = 1e-9


def _check_rods(src, bodies: list[Body], contacts: list[Contact], loops: list[Loop]) -> None:
    """A body with ``rod_spin_damping = false`` must be a two-ball rod whose spin is a null mode: no child bodies,
    no contacts, its far end closed by exactly one point loop, its CoM on the line from the ball centre to that
    point (within ROD_COM_OFF_AXIS_TOL). Its spin about that line then moves nothing else and gravity has no torque
    about it."""
    for k, b in enumerate(bodies):
        if b.rod_spin_damping:
            continue
        where = f"{src}: [[body]] #{k + 1} ('{b.name}'): key 'rod_spin_damping': expected a two-ball rod ("
        children = [c.name for c in bodies if c.parent == b.name]
        on = [lp for lp in loops if b.name in (lp.body_a, lp.body_b)]
        if children:
            raise RobotFileError(where + f"no child bodies), got children {children}")
        if any(c.body == b.name for c in contacts):
            raise RobotFileError(where + f"no contacts), got {[c.name for c in contacts if c.body == b.name]}")
        if len(on) != 1 or on[0].kind != "point":
            raise RobotFileError(where + f"exactly one point loop on it), got loops {[lp.name for lp in on]}")
        point = on[0].point_a if on[0].body_a == b.name else on[0].point_b
        if not np.linalg.norm(point) > 0:
            raise RobotFileError(where + f"its loop point away from the ball centre), got {point.tolist()}")
        e = point / np.linalg.norm(point)
        off = float(np.linalg.norm(b.com - (b.com @ e) * e))
        if off > ROD_COM_OFF_AXIS_TOL:
            raise RobotFileError(where + f"its CoM on the line from the ball centre to the loop point within "
                                         f"{ROD_COM_OFF_AXIS_TOL:g} m), got {off:.3g} m off it")


def read_robot_file(robot) -> RobotData:
    """Read and check a robot file (``models/robots/<robot>.toml`` or a path).

    Raises
    ------
    RobotFileError
        Naming the file, the table and key, what was expected and what was found.
    """
    doc, src = read_toml(robot)
    extra = sorted(set(doc) - set(TOP_LEVEL_TABLES))
    if extra:
        raise RobotFileError(f"{src}: unknown top-level key(s) {extra}; valid: {sorted(TOP_LEVEL_TABLES)}")
    for table in ("meta", "base"):
        if not isinstance(doc.get(table), dict):
            raise RobotFileError(f"{src}: missing table [{table}]")
    meta = Table(doc["meta"], "[meta]", src)
    name = meta.get("name", "str")
    kind = meta.get("kind", "str", "planar", lambda v: v in ("planar", "3d"), "'planar' or '3d'")
    gravity = meta.get("gravity", "number", 9.81, lambda v: v >= 0, "a number >= 0 (m/s^2)")
    coords = meta.get("coordinates", "list", None)
    meta.finish()
    base = Table(doc["base"], "[base]", src)
    base_body = base.get("body", "str")
    base_type = base.get("type", "str", check=lambda v: v in BASE_COORDINATES,
                         expected="one of 'planar', 'fixed', 'free'")
    base.finish()
    if kind == "planar" and base_type == "free":
        raise RobotFileError(f"{src}: [base] key 'type': a planar robot cannot have a 'free' base")

    bodies = _read_bodies(doc, src, kind, base_body)
    expected = _coordinates(base_type, bodies)
    if coords is not None and list(coords) != expected:
        raise RobotFileError(f"{src}: [meta] key 'coordinates': expected {expected} (base, then joints in body "
                             f"order; a ball joint j as j:qw, j:qx, j:qy, j:qz), got {coords}")
    one_dof = [b.joint for b in bodies[1:] if JOINT_NQ[b.joint_type] == 1]
    body_names = [b.name for b in bodies]

    def joint_of(tb, key):
        j = tb.get(key, "str")
        if j not in one_dof:
            raise tb.err(key, f"one of the 1-DoF joints {one_dof}", j)
        return j

    def body_of(tb, key):
        return tb.get(key, "str", check=lambda v: v in body_names, expected=f"one of the bodies {body_names}")

    actuators = _read_actuators(doc, src, joint_of)
    contacts = _read_contacts(doc, src, body_of)
    springs = _read_springs(doc, src, joint_of, bodies)
    loops = _read_loops(doc, src, body_of)
    _check_rods(src, bodies, contacts, loops)
    opts = Table(doc.get("options", {}), "[options]", src)
    reflected = opts.get("reflected_inertia", "bool", False)
    ks = opts.get("joint_stop_stiffness", "number", 0.0, lambda v: v >= 0,
                  "a number >= 0 (N m/rad; 0 = no joint stops)")
    cs = opts.get("joint_stop_damping", "number", 0.0, lambda v: v >= 0, "a number >= 0 (N m s/rad)")
    stops = opts.get("joint_stops", "bool", ks > 0)
    opts.finish()
    rp = Table(doc.get("reference_pose", {}), "[reference_pose]", src)
    rpos = rp.get("base_position", "vec3", np.zeros(3))
    rquat = unit_vector(rp.get("base_quat_wxyz", "vec4", np.array([1.0, 0, 0, 0]), _is_unit_quat, UNIT_QUAT))
    rjoints = rp.get("joints", "table", {})
    rp.finish()
    for j, v in rjoints.items():
        if j not in one_dof or not _finite(v):
            raise RobotFileError(f"{src}: [reference_pose.joints] key '{j}': expected one of the 1-DoF joints "
                                 f"{one_dof} = a finite angle (rad), got {v!r}")
    sources = doc.get("source", {})
    if not isinstance(sources, dict) or not all(isinstance(v, dict) for v in sources.values()):
        raise RobotFileError(f"{src}: key 'source': expected tables [source.<id>] (repo, path, commit, kind)")
    return RobotData(name, src, kind, gravity, base_body, base_type, expected, bodies, actuators, contacts, springs,
                     loops, reflected, rpos, rquat, {j: float(v) for j, v in rjoints.items()}, dict(sources),
                     ks, cs, stops)
