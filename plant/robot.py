"""Robot and terrain description files (TOML) -> the flat specs of the C++ core.

Every key is checked here, once; a malformed file raises :class:`RobotFileError` (a ``ValueError``) whose
message names the file, the table and key, what was expected and what was found.
"""
from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path

from . import _plant

ROBOTS_DIR = Path(__file__).resolve().parent.parent / "models" / "robots"


class RobotFileError(ValueError):
    """A robot or terrain description is malformed (the message names file, key, expected and actual)."""


class _Table:
    """Typed, path-aware access to one TOML table; unknown keys are errors too."""

    def __init__(self, data: dict, where: str, source: str):
        self.data, self.where, self.source = data, where, source
        self.used: set[str] = set()

    def _err(self, key: str, expected: str, got) -> RobotFileError:
        return RobotFileError(f"{self.source}: {self.where}: key '{key}': expected {expected}, got {got!r}")

    def get(self, key, kind, default=..., check=None, expected=None):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise RobotFileError(f"{self.source}: {self.where}: missing key '{key}' (expected {expected or kind})")
            return default
        v = self.data[key]
        if kind == "number":
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            v = float(v) if ok else v
            exp = expected or "a finite number"
        elif kind == "vec3":
            ok = (isinstance(v, list) and len(v) == 3
                  and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v))
            v = [float(c) for c in v] if ok else v
            exp = expected or "a list of 3 finite numbers"
        elif kind == "str":
            ok, exp = isinstance(v, str) and v != "", expected or "a non-empty string"
        elif kind == "bool":
            ok, exp = isinstance(v, bool), expected or "true or false"
        elif kind == "int":
            ok, exp = isinstance(v, int) and not isinstance(v, bool), expected or "an integer"
        elif kind == "list":
            ok, exp = isinstance(v, list), expected or "a list"
        else:  # pragma: no cover
            raise AssertionError(kind)
        if not ok or (check is not None and not check(v)):
            raise self._err(key, exp, v)
        return v

    def finish(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise RobotFileError(f"{self.source}: {self.where}: unknown key(s) {extra}; valid: {sorted(self.used)}")


def _tables(doc: dict, key: str, source: str, required: bool = False) -> list[dict]:
    v = doc.get(key, [])
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise RobotFileError(f"{source}: key '{key}': expected an array of tables [[{key}]], got {type(v).__name__}")
    if required and not v:
        raise RobotFileError(f"{source}: missing [[{key}]] tables (at least one is required)")
    return v


def _read(path) -> tuple[dict, str]:
    p = Path(path)
    if not p.suffix and not p.exists():
        p = ROBOTS_DIR / f"{path}.toml"
    try:
        text = p.read_text()
    except OSError as exc:
        raise RobotFileError(f"{p}: cannot read the file ({exc.strerror})") from None
    try:
        return tomllib.loads(text), str(p)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{p}: not valid TOML: {exc}") from None


def _positive(v):
    return v > 0


def _nonneg(v):
    return v >= 0


def _unit_quat(v):
    return (len(v) == 4 and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                                for c in v) and abs(math.sqrt(sum(c * c for c in v)) - 1.0) <= 1e-5)


def _reference_pose(doc: dict, src: str) -> dict:
    t = doc.get("reference_pose", {})
    if not isinstance(t, dict):
        raise RobotFileError(f"{src}: key 'reference_pose': expected a table [reference_pose]")
    tb = _Table(t, "[reference_pose]", src)
    pos = tb.get("base_position", "vec3", [0.0, 0.0, 0.0])
    quat = tb.get("base_quat_wxyz", "list", [1.0, 0.0, 0.0, 0.0], _unit_quat,
                  "a unit quaternion [w, x, y, z] (norm within 1e-5 of 1)")
    joints = t.get("joints", {})
    tb.used.add("joints")
    tb.finish()
    if not isinstance(joints, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in joints.values()):
        raise RobotFileError(f"{src}: [reference_pose] key 'joints': expected a table of joint name = angle (rad)")
    nrm = math.sqrt(sum(c * c for c in quat))
    return {"base_position": [float(c) for c in pos], "base_quat_wxyz": [float(c) / nrm for c in quat],
            "joints": {k: float(v) for k, v in joints.items()}}


def reference_pose(path) -> dict:
    """The file's ``[reference_pose]`` (base_position, base_quat_wxyz, joints by name; defaults 0 / identity)."""
    doc, src = _read(path)
    return _reference_pose(doc, src)


def reference_configuration(path, coordinate_names) -> list[float]:
    """The file's ``[reference_pose]`` as a configuration q in the plant's coordinate order ``coordinate_names``
    (base quaternion and position, 1-DoF joints by name or 0, ball joints at identity)."""
    ref = reference_pose(path)
    q = []
    for n in coordinate_names:
        if n in ("qw", "qx", "qy", "qz"):
            q.append(ref["base_quat_wxyz"]["wxyz".index(n[1])])
        elif n in ("x", "y", "z"):
            q.append(ref["base_position"]["xyz".index(n)])
        elif n.endswith(":qw"):
            q.append(1.0)
        elif ":q" in n:
            q.append(0.0)
        else:
            q.append(ref["joints"].get(n, 0.0))
    return q


def load_robot(path, reflected_inertia: bool | None = None, joint_stops: bool | None = None) -> "_plant.RobotSpec":
    """Read a robot description (``models/robots/<name>.toml`` or a path) into a ``RobotSpec``.

    Parameters
    ----------
    path : str or Path
        File path, or the bare name of a file in ``models/robots/`` (e.g. ``"rabbit"``).
    reflected_inertia : bool, optional
        Add the reflected rotor inertia ``I_r N^2`` of each actuator to the mass matrix; default: the file's
        ``[options] reflected_inertia`` (false when absent, as in the thesis model (A.1)).
    joint_stops : bool, optional
        Joint stops at the ``joint_range`` bounds with the file's ``[options] joint_stop_stiffness`` and
        ``joint_stop_damping``; default: the file's ``[options] joint_stops`` (true when a stiffness > 0 is given).
    """
    doc, src = _read(path)
    spec = _plant.RobotSpec()
    spec.source = src
    known = {"meta", "base", "body", "actuator", "contact", "spring", "loop", "options", "reference_pose", "source"}
    extra = sorted(set(doc) - known)
    if extra:
        raise RobotFileError(f"{src}: unknown top-level key(s) {extra}; valid: {sorted(known)}")
    if not isinstance(doc.get("meta"), dict):
        raise RobotFileError(f"{src}: missing table [meta]")
    meta = _Table(doc["meta"], "[meta]", src)
    spec.name = meta.get("name", "str")
    kind = meta.get("kind", "str", "planar", lambda v: v in ("planar", "3d"), "'planar' or '3d'")
    spec.gravity = meta.get("gravity", "number", 9.81, _nonneg, "a number >= 0 (m/s^2)")
    coords = meta.get("coordinates", "list", None)
    meta.finish()
    if not isinstance(doc.get("base"), dict):
        raise RobotFileError(f"{src}: missing table [base]")
    base = _Table(doc["base"], "[base]", src)
    base_body = base.get("body", "str")
    spec.base_type = base.get("type", "str", check=lambda v: v in ("planar", "fixed", "free"),
                              expected="one of 'planar', 'fixed', 'free'")
    base.finish()
    ref = _reference_pose(doc, src)  # checked here; read by reference_pose()
    sources = doc.get("source", {})
    if not isinstance(sources, dict) or not all(isinstance(v, dict) for v in sources.values()):
        raise RobotFileError(f"{src}: key 'source': expected tables [source.<id>] (provenance, ignored)")
    if kind == "planar" and spec.base_type == "free":
        raise RobotFileError(f"{src}: [base] key 'type': a planar robot cannot have a 'free' base")
    bodies = []
    names = ["world"]
    for k, t in enumerate(_tables(doc, "body", src, required=True)):
        name = t.get("name", f"#{k + 1}")
        tb = _Table(t, f"[[body]] #{k + 1} ('{name}')", src)
        b = _plant.BodySpec()
        b.name = tb.get("name", "str")
        b.parent = tb.get("parent", "str")
        if b.parent not in names:
            raise tb._err("parent", f"'world' or a body listed before it {names}", b.parent)
        if b.name in names:
            raise tb._err("name", "a unique body name", b.name)
        is_base = b.parent == "world"
        if is_base != (k == 0):
            raise tb._err("parent", "'world' for the first body only", b.parent)
        if is_base and b.name != base_body:
            raise RobotFileError(f"{src}: [base] key 'body': expected the first body '{b.name}', got '{base_body}'")
        if not is_base:
            b.joint = tb.get("joint", "str")
            b.joint_type = tb.get("joint_type", "str", "revolute",
                                  lambda v: v in ("revolute", "prismatic", "ball", "fixed"),
                                  "one of 'revolute', 'prismatic', 'ball', 'fixed'")
            if b.joint_type == "ball" and kind == "planar":
                raise tb._err("joint_type", "not 'ball' in a planar robot", b.joint_type)
            b.joint_origin = tb.get("joint_origin", "vec3", [0.0, 0.0, 0.0])
            quat = tb.get("joint_quat_wxyz", "list", [1.0, 0.0, 0.0, 0.0], _unit_quat,
                          "a unit quaternion [w, x, y, z] (norm within 1e-5 of 1)")
            nrm = math.sqrt(sum(c * c for c in quat))
            b.joint_quat = [float(c) / nrm for c in quat]
            b.joint_axis = tb.get("joint_axis", "vec3", [0.0, 1.0, 0.0],
                                  lambda v: math.hypot(*v) > 0, "a non-zero 3-vector (child frame)")
            one_dof = b.joint_type in ("revolute", "prismatic")
            rng = tb.get("joint_range", "list", None,
                         lambda v: (len(v) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                        and math.isfinite(c) for c in v) and v[0] <= v[1]),
                         "[lower, upper] with lower <= upper")
            if rng is not None:
                if not one_dof:
                    raise tb._err("joint_range", "no range on a ball or fixed joint", rng)
                b.has_range, b.range_lo, b.range_hi = True, float(rng[0]), float(rng[1])
            b.damping = tb.get("joint_damping", "number", 0.0, _nonneg, "a number >= 0 (N m s/rad)")
            b.frictionloss = tb.get("joint_frictionloss", "number", 0.0, _nonneg, "a number >= 0 (N m)")
            if b.joint_type == "fixed" and (b.damping or b.frictionloss):
                raise tb._err("joint_damping", "no damping or friction on a fixed joint", b.damping or b.frictionloss)
        b.mass = tb.get("mass", "number", check=_nonneg, expected="a number >= 0 (kg)")
        b.com = tb.get("com", "vec3", [0.0, 0.0, 0.0])
        iyy = tb.get("inertia_yy", "number", None, _nonneg, "a number >= 0 (kg m^2)")
        inertia = tb.get("inertia", "vec3", None, lambda v: min(v) >= 0, "[ixx, iyy, izz] >= 0 (kg m^2)")
        products = tb.get("inertia_products", "vec3", [0.0, 0.0, 0.0])
        tb.get("length", "number", 0.0)  # informational
        tb.finish()
        if inertia is None and iyy is None:
            raise RobotFileError(f"{src}: {tb.where}: missing key 'inertia' ([ixx, iyy, izz]) or 'inertia_yy'")
        if inertia is None:
            if kind != "planar":
                raise tb._err("inertia_yy", "'inertia' = [ixx, iyy, izz] for a 3d robot", iyy)
            inertia = [iyy, iyy, iyy]  # only iyy acts in planar motion; ixx = izz = iyy keeps it a valid inertia
        b.inertia_diag = inertia
        b.inertia_offdiag = products
        bodies.append(b)
        names.append(b.name)
    spec.bodies = bodies
    joints = [b.joint for b in bodies[1:]]
    one_dof_joints = [b.joint for b in bodies[1:] if b.joint_type in ("revolute", "prismatic")]
    bad = sorted(set(ref["joints"]) - set(one_dof_joints))
    if bad:
        raise RobotFileError(f"{src}: [reference_pose.joints]: unknown 1-DoF joint(s) {bad}; valid: {one_dof_joints}")
    if coords is not None:
        base_names = {"planar": ["x", "z", "pitch"], "fixed": [],
                      "free": ["qw", "qx", "qy", "qz", "x", "y", "z"]}[spec.base_type]
        expected = list(base_names)
        for b in bodies[1:]:
            if b.joint_type == "ball":
                expected += [f"{b.joint}:{c}" for c in ("qw", "qx", "qy", "qz")]
            elif b.joint_type != "fixed":
                expected.append(b.joint)
        if list(coords) != expected:
            raise RobotFileError(f"{src}: [meta] key 'coordinates': expected {expected} (base, then joints in body "
                                 f"order), got {coords}")

    def joint_check(tb, key):
        j = tb.get(key, "str")
        if j not in one_dof_joints:
            raise tb._err(key, f"one of the joints {one_dof_joints} (1-DoF joints only)", j)
        return j

    acts = []
    for k, t in enumerate(_tables(doc, "actuator", src)):
        tb = _Table(t, f"[[actuator]] #{k + 1}", src)
        a = _plant.ActuatorSpec()
        a.joint = joint_check(tb, "joint")
        a.gear_ratio = tb.get("gear_ratio", "number", 1.0, _positive, "a number > 0")
        a.rotor_inertia = tb.get("rotor_inertia", "number", 0.0, _nonneg, "a number >= 0 (kg m^2)")
        a.torque_limit = tb.get("torque_limit", "number", 0.0, _positive, "a number > 0 (N m, joint side)")
        a.speed_limit = tb.get("speed_limit", "number", 0.0, _positive, "a number > 0 (rad/s, joint side)")
        tb.finish()
        acts.append(a)
    spec.actuators = acts
    contacts = []
    for k, t in enumerate(_tables(doc, "contact", src)):
        tb = _Table(t, f"[[contact]] #{k + 1}", src)
        c = _plant.ContactSpec()
        c.name = tb.get("name", "str")
        c.body = tb.get("body", "str", check=lambda v: v in names[1:], expected=f"one of the bodies {names[1:]}")
        c.pos = tb.get("pos", "vec3", [0.0, 0.0, 0.0])
        c.radius = tb.get("radius", "number", 0.0, _nonneg, "a number >= 0 (m)")
        c.restitution = tb.get("restitution", "number", 0.0, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        c.bilateral = tb.get("bilateral", "bool", False)
        c.enabled = tb.get("enabled", "bool", True)
        c.release_on_impact = tb.get("release_on_impact", "bool", False)
        c.ignore_scuffing = tb.get("ignore_scuffing", "bool", False)
        tb.finish()
        contacts.append(c)
    spec.contacts = contacts
    springs = []
    for k, t in enumerate(_tables(doc, "spring", src)):
        tb = _Table(t, f"[[spring]] #{k + 1}", src)
        s = _plant.SpringSpec()
        s.joint = joint_check(tb, "joint")
        s.stiffness = tb.get("stiffness", "number", check=_nonneg, expected="a number >= 0")
        s.rest = tb.get("rest", "number", 0.0)
        s.damping = tb.get("damping", "number", 0.0, _nonneg, "a number >= 0")
        tb.finish()
        if next(b for b in bodies[1:] if b.joint == s.joint).damping:
            raise tb._err("joint", "a joint without joint_damping (a spring joint's damping is its [[spring]] "
                                   "damping, never both)", s.joint)
        springs.append(s)
    spec.springs = springs
    loops = []
    for k, t in enumerate(_tables(doc, "loop", src)):
        tb = _Table(t, f"[[loop]] #{k + 1}", src)
        lp = _plant.LoopSpec()
        lp.name = tb.get("name", "str")
        for side in ("a", "b"):
            setattr(lp, f"body_{side}", tb.get(f"body_{side}", "str", check=lambda v: v in names[1:],
                                               expected=f"one of the bodies {names[1:]}"))
            setattr(lp, f"point_{side}", tb.get(f"point_{side}", "vec3", [0.0, 0.0, 0.0]))
        lp.kind = tb.get("kind", "str", "point", lambda v: v in ("point", "distance"), "'point' or 'distance'")
        length = tb.get("length", "number", None, _positive, "a number > 0 (m)")
        if (length is None) == (lp.kind == "distance"):
            raise tb._err("length", "a length for (and only for) kind = 'distance'", length)
        lp.length = length or 0.0
        tb.finish()
        loops.append(lp)
    spec.loops = loops
    opts = _Table(doc.get("options", {}), "[options]", src)
    ri = opts.get("reflected_inertia", "bool", False)
    ks = opts.get("joint_stop_stiffness", "number", 0.0, _nonneg, "a number >= 0 (N m/rad; 0 = no joint stops)")
    cs = opts.get("joint_stop_damping", "number", 0.0, _nonneg, "a number >= 0 (N m s/rad)")
    stops = opts.get("joint_stops", "bool", ks > 0)
    opts.finish()
    spec.reflected_inertia = ri if reflected_inertia is None else bool(reflected_inertia)
    on = stops if joint_stops is None else bool(joint_stops)
    if on and not ks > 0:
        raise RobotFileError(f"{src}: [options]: joint_stops requested but joint_stop_stiffness is not given (> 0)")
    spec.joint_stop_stiffness, spec.joint_stop_damping = (ks, cs) if on else (0.0, 0.0)
    return spec


def _patch(x_min=-1e300, x_max=1e300, z0=0.0, k_x=0.0, k_y=0.0, mu=1.0):
    p = _plant.PatchSpec()
    p.x_min, p.x_max, p.z0, p.k_x, p.k_y, p.mu = x_min, x_max, z0, k_x, k_y, mu
    return p


def terrain_spec(terrain=None) -> "_plant.TerrainSpec":
    """Build a ``TerrainSpec`` from ``None`` (flat, mu = 1), a dict (the ``[terrain]`` table) or a TOML path.

    Kinds: ``flat`` (``height``), ``slope`` (``k_x``, ``k_y``: z = height + k_x x + k_y y), ``stairs``
    (``rise``, ``run``, ``count``, ``direction`` up/down, ``start_x``: flat before ``start_x``, ``count`` treads
    of depth ``run``, each ``rise`` higher (up) or lower (down), flat after), ``patches`` (explicit
    ``[[terrain.patch]]`` with x_min, x_max, z0, k_x, k_y, mu). Every kind takes ``mu`` and
    ``[[terrain.friction_change]]`` entries (``time``, ``mu``, optional ``patch`` index).
    """
    if isinstance(terrain, _plant.TerrainSpec):
        return terrain
    src = "<terrain dict>"
    if terrain is None:
        data = {"kind": "flat"}
    elif isinstance(terrain, dict):
        data = terrain.get("terrain", terrain)
    else:
        doc, src = _read(terrain)
        if not isinstance(doc.get("terrain"), dict):
            raise RobotFileError(f"{src}: missing table [terrain]")
        data = doc["terrain"]
    tb = _Table(data, "[terrain]", src)
    kind = tb.get("kind", "str", "flat", lambda v: v in ("flat", "slope", "stairs", "patches"),
                  "one of 'flat', 'slope', 'stairs', 'patches'")
    mu = tb.get("mu", "number", 1.0, _nonneg, "a number >= 0")
    h = tb.get("height", "number", 0.0)
    patches = []
    if kind == "flat":
        patches = [_patch(z0=h, mu=mu)]
    elif kind == "slope":
        patches = [_patch(z0=h, k_x=tb.get("k_x", "number", 0.0), k_y=tb.get("k_y", "number", 0.0), mu=mu)]
    elif kind == "stairs":
        rise = tb.get("rise", "number", check=_positive, expected="a number > 0 (m)")
        run = tb.get("run", "number", check=_positive, expected="a number > 0 (m)")
        count = tb.get("count", "int", check=_positive, expected="an integer > 0")
        direction = tb.get("direction", "str", "up", lambda v: v in ("up", "down"), "'up' or 'down'")
        x0 = tb.get("start_x", "number", 0.0)
        sgn = 1.0 if direction == "up" else -1.0
        patches = [_patch(x_max=x0, z0=h, mu=mu)]
        for i in range(count):
            last = i == count - 1
            patches.append(_patch(x_min=x0 + i * run, x_max=1e300 if last else x0 + (i + 1) * run,
                                  z0=h + sgn * (i + 1) * rise, mu=mu))
    else:
        for k, t in enumerate(tb.get("patch", "list")):
            pt = _Table(t, f"[[terrain.patch]] #{k + 1}", src)
            patches.append(_patch(pt.get("x_min", "number", -1e300), pt.get("x_max", "number", 1e300),
                                  pt.get("z0", "number", 0.0), pt.get("k_x", "number", 0.0),
                                  pt.get("k_y", "number", 0.0), pt.get("mu", "number", mu, _nonneg, "a number >= 0")))
            pt.finish()
        if not patches:
            raise RobotFileError(f"{src}: [terrain] key 'patch': expected at least one [[terrain.patch]]")
    changes = []
    for k, t in enumerate(tb.get("friction_change", "list", [])):
        ft = _Table(t, f"[[terrain.friction_change]] #{k + 1}", src)
        f = _plant.FrictionChangeSpec()
        f.time = ft.get("time", "number", check=_nonneg, expected="a time >= 0 (s)")
        f.mu = ft.get("mu", "number", check=_nonneg, expected="a number >= 0")
        f.patch = ft.get("patch", "int", -1, lambda v: -1 <= v < len(patches),
                         f"-1 (all) or a patch index 0..{len(patches) - 1}")
        ft.finish()
        changes.append(f)
    tb.finish()
    spec = _plant.TerrainSpec()
    spec.patches = patches
    spec.friction_changes = changes
    return spec


def write_flat_spec(path, robot, terrain=None, **options) -> None:
    """Write robot, terrain and options as the flat specification file read by the C API (plant/src/plant_c.h).

    Parameters
    ----------
    path : str or Path
        Output file.
    robot : str, Path or RobotSpec
        Robot description (see :func:`load_robot`).
    terrain : None, dict, str or Path
        Terrain (see :func:`terrain_spec`).
    **options
        Integrator/event options as for :class:`plant.Plant`.
    """
    spec = robot if isinstance(robot, _plant.RobotSpec) else load_robot(robot)
    ter = terrain_spec(terrain)

    def nums(*xs) -> str:  # repr: the shortest decimal that reads back as the same double
        return " ".join(repr(float(x)) for x in xs)

    lines = [f"# flat plant specification generated from {spec.source}",
             f"robot {spec.name} {spec.base_type} {nums(spec.gravity)} {int(spec.reflected_inertia)} "
             + nums(spec.joint_stop_stiffness, spec.joint_stop_damping)]
    for b in spec.bodies:
        lines.append(f"body {b.name} {b.parent} {b.joint or '-'} {b.joint_type} "
                     + nums(*b.joint_origin, *b.joint_quat, *b.joint_axis) + f" {int(b.has_range)} "
                     + nums(b.range_lo, b.range_hi, b.damping, b.frictionloss, b.mass, *b.com, *b.inertia_diag,
                            *b.inertia_offdiag))
    for c in spec.contacts:
        lines.append(f"contact {c.name} {c.body} {nums(*c.pos, c.radius, c.restitution)} {int(c.bilateral)} "
                     f"{int(c.enabled)} {int(c.release_on_impact)} {int(c.ignore_scuffing)}")
    for s in spec.springs:
        lines.append(f"spring {s.joint} {nums(s.stiffness, s.rest, s.damping)}")
    for lp in spec.loops:
        lines.append(f"loop {lp.name} {lp.kind} {lp.body_a} {nums(*lp.point_a)} {lp.body_b} "
                     f"{nums(*lp.point_b, lp.length)}")
    for a in spec.actuators:
        lines.append(f"actuator {a.joint} {nums(a.gear_ratio, a.rotor_inertia, a.torque_limit, a.speed_limit)}")
    for p in ter.patches:
        lines.append("patch " + nums(p.x_min, p.x_max, p.y_min, p.y_max, p.z0, p.k_x, p.k_y, p.mu))
    for f in ter.friction_changes:
        lines.append(f"friction_change {nums(f.time, f.mu)} {f.patch}")
    for k, v in options.items():
        lines.append(f"option {k} {v if isinstance(v, str) else nums(v)}")
    Path(path).write_text("\n".join(lines) + "\n")
