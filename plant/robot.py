"""Robot and terrain description files (TOML) -> the flat specs of the C++ core.

Robot files are read and checked by :func:`models.robot_file.read_robot_file`, once for every model built from
them; :func:`load_robot` converts its result into a ``RobotSpec``. Terrain tables are checked here with the same
table reader. A malformed file raises :class:`RobotFileError` (a ``ValueError``) whose message names the file,
the table and key, what was expected and what was found.
"""
from __future__ import annotations

from pathlib import Path

from models.robot_file import ROBOTS_DIR, RobotData, RobotFileError, Table, read_robot_file, read_toml

from . import _plant

__all__ = ["ROBOTS_DIR", "RobotFileError", "load_robot", "reference_configuration", "reference_pose",
           "terrain_spec", "write_flat_spec"]


def reference_pose(path) -> dict:
    """The file's ``[reference_pose]`` (base_position, base_quat_wxyz, joints by name; defaults 0 / identity)."""
    data = read_robot_file(path)
    return {"base_position": [float(c) for c in data.reference_base_position],
            "base_quat_wxyz": [float(c) for c in data.reference_base_quat],
            "joints": dict(data.reference_joints)}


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


def _vec(v) -> list[float]:
    return [float(c) for c in v]


def robot_spec(data: RobotData, reflected_inertia: bool | None = None,
               joint_stops: bool | None = None) -> "_plant.RobotSpec":
    """The ``RobotSpec`` of a read robot file; ``reflected_inertia`` and ``joint_stops`` as in :func:`load_robot`."""
    spec = _plant.RobotSpec()
    spec.source = data.source
    spec.name = data.name
    spec.gravity = data.gravity
    spec.base_type = data.base_type
    bodies = []
    for k, body in enumerate(data.bodies):
        b = _plant.BodySpec()
        b.name, b.parent = body.name, body.parent
        if k > 0:  # the base body keeps the spec's joint defaults
            b.joint, b.joint_type = body.joint, body.joint_type
            b.joint_origin, b.joint_quat, b.joint_axis = _vec(body.origin), _vec(body.quat), _vec(body.axis)
            if body.range is not None:
                b.has_range, b.range_lo, b.range_hi = True, body.range[0], body.range[1]
            b.damping, b.frictionloss = body.damping, body.frictionloss
            b.rod_spin_damping = body.rod_spin_damping
        b.mass, b.com = body.mass, _vec(body.com)
        b.inertia_diag, b.inertia_offdiag = _vec(body.inertia), _vec(body.products)
        bodies.append(b)
    spec.bodies = bodies
    actuators = []
    for act in data.actuators:
        a = _plant.ActuatorSpec()
        a.joint, a.gear_ratio, a.rotor_inertia = act.joint, act.gear_ratio, act.rotor_inertia
        a.torque_limit = act.torque_limit or 0.0  # 0: unlimited
        a.speed_limit = act.speed_limit or 0.0
        actuators.append(a)
    spec.actuators = actuators
    contacts = []
    for con in data.contacts:
        c = _plant.ContactSpec()
        c.name, c.body, c.pos, c.radius = con.name, con.body, _vec(con.pos), con.radius
        c.restitution, c.bilateral, c.enabled = con.restitution, con.bilateral, con.enabled
        c.release_on_impact, c.ignore_scuffing = con.release_on_impact, con.ignore_scuffing
        contacts.append(c)
    spec.contacts = contacts
    springs = []
    for spr in data.springs:
        s = _plant.SpringSpec()
        s.joint, s.stiffness, s.rest, s.damping = spr.joint, spr.stiffness, spr.rest, spr.damping
        springs.append(s)
    spec.springs = springs
    loops = []
    for loop in data.loops:
        lp = _plant.LoopSpec()
        lp.name, lp.kind, lp.length = loop.name, loop.kind, loop.length or 0.0
        lp.body_a, lp.point_a = loop.body_a, _vec(loop.point_a)
        lp.body_b, lp.point_b = loop.body_b, _vec(loop.point_b)
        loops.append(lp)
    spec.loops = loops
    spec.reflected_inertia = data.reflected_inertia if reflected_inertia is None else bool(reflected_inertia)
    on = data.joint_stops if joint_stops is None else bool(joint_stops)
    if on and not data.joint_stop_stiffness > 0:
        raise RobotFileError(f"{data.source}: [options]: joint_stops requested but joint_stop_stiffness is not "
                             "given (> 0)")
    spec.joint_stop_stiffness, spec.joint_stop_damping = ((data.joint_stop_stiffness, data.joint_stop_damping)
                                                          if on else (0.0, 0.0))
    return spec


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
    return robot_spec(read_robot_file(path), reflected_inertia, joint_stops)


def _positive(v):
    return v > 0


def _nonneg(v):
    return v >= 0


def _patch(x_min=-1e300, x_max=1e300, z0=0.0, k_x=0.0, k_y=0.0, mu=1.0):
    p = _plant.PatchSpec()
    p.x_min, p.x_max, p.z0, p.k_x, p.k_y, p.mu = x_min, x_max, z0, k_x, k_y, mu
    return p


def terrain_spec(terrain=None) -> "_plant.TerrainSpec":
    """Build a ``TerrainSpec`` from ``None`` (flat, mu = 1), a dict (the ``[terrain]`` table) or a TOML path.

    Kinds: ``flat`` (``height``), ``slope`` (``k_x``, ``k_y``: z = height + k_x x + k_y y), ``stairs``
    (``rise``, ``run``, ``count``, ``direction`` up/down, ``start_x``: flat before ``start_x``, ``count`` treads
    of depth ``run``, each ``rise`` higher (up) or lower (down), flat after), ``patches`` (explicit
    ``[[terrain.patch]]`` with x_min, x_max, y_min, y_max, z0, k_x, k_y, mu). Every kind takes ``mu`` and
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
        doc, src = read_toml(terrain)
        if not isinstance(doc.get("terrain"), dict):
            raise RobotFileError(f"{src}: missing table [terrain]")
        data = doc["terrain"]
    tb = Table(data, "[terrain]", src)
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
            pt = Table(t, f"[[terrain.patch]] #{k + 1}", src)
            patch = _patch(pt.get("x_min", "number", -1e300), pt.get("x_max", "number", 1e300),
                           pt.get("z0", "number", 0.0), pt.get("k_x", "number", 0.0),
                           pt.get("k_y", "number", 0.0), pt.get("mu", "number", mu, _nonneg, "a number >= 0"))
            patch.y_min = pt.get("y_min", "number", -1e300)
            patch.y_max = pt.get("y_max", "number", 1e300)
            patches.append(patch)
            pt.finish()
        if not patches:
            raise RobotFileError(f"{src}: [terrain] key 'patch': expected at least one [[terrain.patch]]")
    changes = []
    for k, t in enumerate(tb.get("friction_change", "list", [])):
        ft = Table(t, f"[[terrain.friction_change]] #{k + 1}", src)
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
                            *b.inertia_offdiag) + f" {int(b.rod_spin_damping)}")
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
