"""What the plant FMU declarations share (plant_rabbit, plant_cassie, plant_digit).

The C++ side is one model file and one glue for every robot (``plant_model.cpp``, ``plant_glue.cpp`` next to
this file): the FMU's variables are bound by name to the plant's coordinates, speeds, actuators and contacts.
This module gives the declarations the matching pieces: the build settings, the terrain and tolerance
parameters, the variables of a 3D robot generated from its robot file, and the Python reference (``plant.Plant``
driven like the FMU, its outputs computed here independently of the C++ glue).

Stance contact (what ALIP-based controllers read, docs/robots.md "Plant FMUs"): a foot is the set of contact
points whose names start with ``left`` / ``right``. The stance foot is held while one of its points is in
contact (stick or slip), also in double support; when all its points are free it becomes the foot of the first
point in contact (contact order), and in flight the last stance foot is kept (at initialisation in flight: the
foot of the lowest point). The stance contact point ``p_st`` is the mean of the ground points
``c_i - r_i n`` (sphere centre, radius, terrain normal) of the stance foot's points in contact (in flight: of all
its points). ``L`` is the angular momentum about ``p_st`` and ``com_rel = com - p_st``, both in world axes.
"""
from __future__ import annotations

import math

import numpy as np

from fmus.toolchain import Case, Integer, Real, StateField

SIMBODY_LIBS = ("-lSimTKsimbody", "-lSimTKmath", "-lSimTKcommon")
SUNDIALS_LIBS = tuple(f"/usr/lib/x86_64-linux-gnu/libsundials_{lib}.a" for lib in (
    "cvode", "arkode", "nvecserial", "sunlinsoldense", "sunmatrixdense", "sunnonlinsolfixedpoint", "sunnonlinsolnewton",
    "generic"))
CXX_SOURCES = ("fmus/plant_common/plant_model.cpp", "fmus/plant_common/plant_glue.cpp", "plant/src/plant_c.cpp",
               "plant/src/hybrid.cpp", "plant/src/terrain.cpp", "plant/src/integrator.cpp",
               "plant/src/cvode_glue.cpp", "plant/src/erk_glue.cpp",
               "plant/src/contact_forces.cpp", "plant/src/modes.cpp", "plant/src/events.cpp",
               "plant/src/impact_map.cpp", "plant/src/snapshot.cpp", "plant/src/model.cpp")
CXX_HEADERS = ("fmus/plant_common/plant_glue.h", "plant/src/plant_c.h", "plant/src/hybrid.hpp",
               "plant/src/integrator.hpp", "plant/src/model.hpp", "plant/src/spec.hpp")
INCLUDE_DIRS = ("/usr/include/simbody", "/usr/include/eigen3")
CODEGEN_SOURCES = ("plant/src", "plant/robot.py", "fmus/plant_common")
MODE_CODE = {"free": 0, "stick": 1, "slip": 2}


def build_settings(robot: str) -> dict:
    """Keyword arguments of FMUDeclaration common to the plant FMUs of ``robot`` (models/robots/<robot>.toml)."""
    def write_resources(dest) -> None:
        from plant.robot import write_flat_spec

        write_flat_spec(f"{dest}/{robot}.spec", robot, {"kind": "flat", "mu": 1.0})

    return dict(casadi_functions=lambda: [], extra_sources=(), cxx_sources=CXX_SOURCES, cxx_headers=CXX_HEADERS,
                include_dirs=INCLUDE_DIRS, link_libs=SIMBODY_LIBS, static_libs=SUNDIALS_LIBS,
                resources=write_resources, model_hooks=True,
                codegen_sources=(*CODEGEN_SOURCES, f"models/robots/{robot}.toml"))


def state_fields(state_max: int) -> list[StateField]:
    return [StateField(f"double[{state_max}]", "plant_state", "the plant's complete hybrid state (plant_get_state)"),
            StateField("int", "n_state", "number of valid values in plant_state"),
            StateField("int", "stance_side", "held stance foot: -1 right, +1 left, 0 not chosen yet"),
            StateField("double", "key_id", "instance that saved plant_state"),
            StateField("double", "key_count", "its save counter (plant object holds this state if equal)")]


def sanitise(name: str) -> str:
    """FMU variable name part of a plant name ('left-achilles-rod:qw' -> 'left_achilles_rod_qw')."""
    return name.replace("-", "_").replace(":", "_")


MAX_PATCHES = 8   # PG_MAX_PATCHES of plant_glue.h
#: the plant FMUs' default first step after a restart (s): plant.Plant's default init_step (docs/plant.md)
INIT_STEP = 0.0
#: the plant FMUs' default continue_tol: plant.Plant's default (docs/plant.md, "Continuing CVODE across inputs")
CONTINUE_TOL = 0.1
#: the plant FMUs' integrator parameter `method` (Integer) and the plant option it stands for; the default is
#: plant.Plant's (docs/plant.md, "A one-step method: ARKODE's explicit Runge-Kutta pairs")
METHODS = ("adams", "bdf", "erk")
METHOD = 0
UNBOUNDED = 1e300  # the patch bound meaning "no bound" (as plant.robot.terrain_spec)


def patch_parameters(k_y: bool) -> list:
    """Parameters of terrain_kind 3: ``n_patches`` and per patch i < MAX_PATCHES its box, plane and friction.

    Patch i is ``z = z_0 + k_x x + k_y y`` over ``[x_min, x_max) x [y_min, y_max)`` with friction ``mu``; the first
    patch containing a point wins and the last used one extends beyond every box (plant/src/terrain.cpp). Planar
    robots (``k_y`` false) see the section y = 0 and have no y bounds and no k_y.
    """
    out = [Integer("n_patches", "parameter", "number of terrain patches used (terrain_kind 3)", start=1, min=1,
                   max=MAX_PATCHES)]
    for i in range(MAX_PATCHES):
        keys = [("x_min", -UNBOUNDED, "m"), ("x_max", UNBOUNDED, "m")]
        if k_y:
            keys += [("y_min", -UNBOUNDED, "m"), ("y_max", UNBOUNDED, "m")]
        keys += [("z_0", 0.0, "m"), ("k_x", 0.0, "1")] + ([("k_y", 0.0, "1")] if k_y else []) + [("mu", 1.0, "1")]
        for key, start, unit in keys:
            extra = dict(min=0.0, max=100.0) if key == "mu" else (dict(min=-1.0, max=1.0) if key[0] == "k" else {})
            out.append(Real(f"patch_{i}_{key}", "parameter", f"terrain patch {i}: {key} (terrain_kind 3)", unit,
                            start=start, **extra))
    return out


def terrain_parameters(k_y: bool) -> list:
    """Terrain, friction change and CVODE tolerance parameters (``k_y``: the lateral slope too, 3D robots)."""
    slope = "slope z = k_x x + k_y y" if k_y else "slope z = k_x x"
    return [
        Integer("terrain_kind", "parameter", f"terrain: 0 flat, 1 {slope}, 2 stairs, 3 patches", start=0, min=0,
                max=3, allowed=(0, 1, 2, 3)),
        Real("k_x", "parameter", "slope dz/dx (terrain_kind 1)", "1", start=0.0, min=-1.0, max=1.0),
        *([Real("k_y", "parameter", "slope dz/dy (terrain_kind 1)", "1", start=0.0, min=-1.0, max=1.0)]
          if k_y else []),
        Real("rise", "parameter", "stair rise (terrain_kind 2)", "m", start=0.05, min=1e-6, max=1.0),
        Real("run", "parameter", "stair tread depth (terrain_kind 2)", "m", start=0.3, min=1e-3, max=100.0),
        Integer("count", "parameter", "number of stairs (terrain_kind 2)", start=5, min=1, max=1000),
        Integer("direction", "parameter", "stairs +1 up, -1 down", start=1, min=-1, max=1, allowed=(-1, 1)),
        Real("start_x", "parameter", "x of the first riser (terrain_kind 2)", "m", start=0.5),
        Real("mu", "parameter", "friction coefficient", "1", start=1.0, min=0.0, max=100.0),
        Real("friction_change_time", "parameter", "time of a friction change (negative: none)", "s", start=-1.0),
        Real("friction_change_mu", "parameter", "friction coefficient after the change", "1", start=1.0,
             min=0.0, max=100.0),
        Real("rtol", "parameter", "CVODE relative tolerance", "1", start=1e-8, min=1e-14, max=1e-2),
        Real("atol", "parameter", "CVODE absolute tolerance", "1", start=1e-9, min=1e-16, max=1.0),
        Integer("max_num_steps", "parameter", "integrator steps allowed in one fmi2DoStep (more: the step fails "
                "with fmi2Error and a message naming the time reached)", start=500000, min=1, max=2147483647),
        *patch_parameters(k_y),
    ]


def _unit_q(name: str) -> str:
    base = name.split(":")[-1]
    if base in ("x", "y", "z"):
        return "m"
    return "1" if base in ("qw", "qx", "qy", "qz") else "rad"


def _unit_u(name: str) -> str:
    base = name.split(":")[-1]
    return "m/s" if base in ("vx", "vy", "vz") else "rad/s"


def standing_state(robot: str, clearance: float = 0.0):
    """(q, u = 0) of the robot file's [reference_pose] with the base lowered (or raised) so that the lowest
    contact ground point is ``clearance`` m above z = 0; returns (plant, q, u)."""
    import plant
    from plant.robot import reference_configuration

    p = plant.Plant(robot)
    q = np.array(reference_configuration(robot, p.coordinate_names))
    low = min(p.contact_position(c, q)[2] - p.spec.contacts[i].radius for i, c in enumerate(p.contact_names))
    q[p.coordinate_names.index("z")] += clearance - low
    return p, q, np.zeros(p.nu)


def solver_parameters() -> list:
    """Integrator parameters declared last (after every output), so that the value references of the older
    variables stay as they were."""
    return [Real("init_step", "parameter", "CVODE's first step after every restart (each fmi2DoStep and each "
                 "event); 0: CVODE's own estimate", "s", start=INIT_STEP, min=0.0, max=1.0),
            Real("continue_tol", "parameter", "a step whose only change is a jump of the inputs continues CVODE's "
                 "history when the jump's error estimate is at most this (docs/plant.md); 0: restart at every step",
                 "1", start=CONTINUE_TOL, min=0.0),
            Integer("method", "parameter", "integrator: 0 CVODE Adams (functional iteration), 1 CVODE BDF (dense "
                    "Newton), 2 explicit Runge-Kutta (ARKODE, the plant's erk_table; docs/plant.md)",
                    start=METHOD, min=0, max=len(METHODS) - 1)]


def first_step_parameter(j: int) -> dict:
    """init_step of random case j: a fixed first step of 0.2 ms in every fourth case, else the default; drawn
    without the random generator, so that the other parameters of the cases stay as they were."""
    return {"init_step": 2e-4} if j % 4 == 3 else {}


def robot_variables(robot: str, q0, what: str) -> list:
    """Initial state parameters, inputs and outputs of a 3D robot's plant FMU (names from the robot file)."""
    import plant

    p = plant.Plant(robot)
    qn, un = p.coordinate_names, list(p.core.speed_names)
    base = p.body_names[0]
    V = [*[Real(f"q0_{sanitise(c)}", "parameter", f"initial {c}", _unit_q(c), start=float(q0[i]))
           for i, c in enumerate(qn)],
         *[Real(f"qd0_{sanitise(c)}", "parameter", f"initial speed {c}", _unit_u(c), start=0.0) for c in un],
         *[Real(f"tau_{sanitise(j)}", "input", f"motor torque at {j} (joint side)", "N.m", start=0.0)
           for j in p.actuated_joints],
         *[Real(f"F_push_{a}", "input", f"external force on the {base} origin, world {a}", "N", start=0.0)
           for a in "xyz"],
         *[Real(f"q_{sanitise(c)}", "output", f"generalised coordinate {c}", _unit_q(c)) for c in qn],
         *[Real(f"qd_{sanitise(c)}", "output", f"generalised speed {c}", _unit_u(c)) for c in un],
         *[Real(f"com_{a}", "output", f"centre of mass {a} (world)", "m") for a in "xyz"],
         *[Real(f"com_v{a}", "output", f"centre of mass velocity {a} (world)", "m/s") for a in "xyz"],
         Integer("stance", "output", f"stance foot of {what}: -1 right, +1 left (held through flight)"),
         Integer("n_contacts", "output", "contact points in contact (stick or slip), both feet; 0 in flight"),
         *[Real(f"p_st_{a}", "output", f"stance contact point {a} (world; see the FMU doc)", "m") for a in "xyz"],
         *[Real(f"com_rel_{a}", "output", f"CoM minus the stance contact point, world {a}", "m") for a in "xyz"],
         *[Real(f"L_{a}", "output", f"angular momentum about the stance contact point, world {a}", "kg.m2/s")
           for a in "xyz"]]
    for c in p.contact_names:
        s = sanitise(c)
        V += [Integer(f"mode_{s}", "output", f"{c} mode: 0 free, 1 stick, 2 slip"),
              Real(f"F_n_{s}", "output", f"{c} contact force along the terrain normal n", "N"),
              Real(f"F_t1_{s}", "output", f"{c} contact force along the terrain tangent t1", "N"),
              Real(f"F_t2_{s}", "output", f"{c} contact force along the terrain tangent t2 = n x t1", "N")]
    V += [Real("friction_ratio", "output", "max |F_t|/F_n over points in contact (0 if none)", "1"),
          Integer("impact_count", "output", "impacts since initialisation"),
          Integer("frictionless_fallbacks", "output", "impacts since initialisation whose impulse needed the impact "
                  "map's frictionless fallback (off the Coulomb cone by mu; not a slip on the cone)")]
    return V


# ---- Python reference ----------------------------------------------------------------------------------

_PATCH_DEFAULT = {"x_min": -UNBOUNDED, "x_max": UNBOUNDED, "y_min": -UNBOUNDED, "y_max": UNBOUNDED, "z0": 0.0,
                  "k_x": 0.0, "k_y": 0.0, "mu": 1.0}


def terrain_dict(decl, p: dict) -> tuple[dict, dict]:
    """The ``plant.Plant`` terrain of the FMU parameters ``p`` (defaults from the declaration), and all values."""
    v = decl.start_values("parameter", p)
    kind = int(v["terrain_kind"])
    t = {"kind": ("flat", "slope", "stairs", "patches")[kind], "mu": float(v["mu"])}
    if kind == 1:
        t["k_x"] = float(v["k_x"])
        if "k_y" in v:
            t["k_y"] = float(v["k_y"])
    elif kind == 2:
        t.update(rise=float(v["rise"]), run=float(v["run"]), count=int(v["count"]),
                 direction="up" if int(v["direction"]) > 0 else "down", start_x=float(v["start_x"]))
    elif kind == 3:
        keys = ("x_min", "x_max", "y_min", "y_max", "z0", "k_x", "k_y", "mu")
        t["patch"] = [{k: float(v.get(f"patch_{i}_{'z_0' if k == 'z0' else k}", _PATCH_DEFAULT[k])) for k in keys}
                      for i in range(int(v["n_patches"]))]
    if float(v["friction_change_time"]) >= 0:
        t["friction_change"] = [{"time": float(v["friction_change_time"]), "mu": float(v["friction_change_mu"])}]
    return t, v


def _side(name: str) -> int:
    return -1 if name.startswith("right") else (1 if name.startswith("left") else 0)


def _terrain_frame(p, point) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Terrain frame of the patch below ``point`` (plant/src Terrain::frame): n = (-k_x, -k_y, 1)/|.|,
    t1 = (1, 0, k_x)/|.|, t2 = n x t1 (a planar robot sees k_y = 0)."""
    pl = p.terrain_plane(point)
    k_x, k_y = pl["k_x"], pl["k_y"]
    n = np.array([-k_x, -k_y, 1.0]) / math.sqrt(k_x * k_x + k_y * k_y + 1.0)
    t1 = np.array([1.0, 0.0, k_x]) / math.sqrt(1.0 + k_x * k_x)
    return n, t1, np.cross(n, t1)


def python_outputs(p, held: int) -> tuple[dict, int]:
    """Every plant FMU output computed from a ``plant.Plant`` (independently of the C++ glue), and the stance foot
    to hold (``held``: the previous one, 0 at initialisation). Forces are resolved in the terrain frame of the
    patch below each contact point (:func:`_terrain_frame`)."""
    out = {f"q_{sanitise(c)}": float(x) for c, x in zip(p.coordinate_names, p.q)}
    out.update({f"qd_{sanitise(c)}": float(x) for c, x in zip(p.core.speed_names, p.u)})
    com, vc = p.com(), p.com_velocity()
    for i, a in enumerate("xyz"):
        out[f"com_{a}"], out[f"com_v{a}"] = float(com[i]), float(vc[i])
    modes = p.modes()
    forces = p.contact_forces()
    names = p.contact_names
    frames = {c: _terrain_frame(p, p.contact_position(c)) for c in names}
    ground = {c: p.contact_position(c) - p.spec.contacts[i].radius * frames[c][0] for i, c in enumerate(names)}

    def in_contact(side):
        return any(_side(c) == side and modes[c] != "free" for c in names)

    first = next((_side(c) for c in names if modes[c] != "free"), 0)
    if held == 0 or not in_contact(held):
        if first != 0:
            held = first
        elif held == 0:
            held = _side(min((c for c in names if _side(c)), key=lambda c: ground[c][2]))  # first on ties
    touching = in_contact(held)
    pts = [ground[c] for c in names if _side(c) == held and (not touching or modes[c] != "free")]
    ps = sum(pts[1:], pts[0].copy()) / len(pts)
    L = p.angular_momentum(ps)
    out["stance"] = held
    out["n_contacts"] = sum(modes[c] != "free" for c in names)
    for i, a in enumerate("xyz"):
        out[f"p_st_{a}"], out[f"com_rel_{a}"], out[f"L_{a}"] = float(ps[i]), float(com[i] - ps[i]), float(L[i])
    ratio = 0.0
    for c in names:
        s = sanitise(c)
        n, t1, t2 = frames[c]
        fn, ft1, ft2 = float(forces[c] @ n), float(forces[c] @ t1), float(forces[c] @ t2)
        out[f"mode_{s}"] = MODE_CODE[modes[c]]
        out[f"F_n_{s}"], out[f"F_t_{s}"], out[f"F_t1_{s}"], out[f"F_t2_{s}"] = fn, ft1, ft1, ft2
        if modes[c] != "free" and fn > 0:
            ratio = max(ratio, math.hypot(ft1, ft2) / fn)
    out["friction_ratio"] = ratio
    out["impact_count"] = p.impact_count
    out["frictionless_fallbacks"] = p.frictionless_fallback_count
    return out, held


def reference(decl, robot: str, case: Case) -> list[dict]:
    """``plant.Plant`` (Python module over the same core) driven as the FMU is: state, torques, push, advance;
    the declared outputs after every step."""
    import plant

    terrain, v = terrain_dict(decl, case.params)
    p = plant.Plant(robot, terrain=terrain, rtol=float(v["rtol"]), atol=float(v["atol"]),
                    max_num_steps=int(v.get("max_num_steps", 500000)), init_step=float(v.get("init_step", INIT_STEP)),
                    continue_tol=float(v.get("continue_tol", CONTINUE_TOL)),
                    method=METHODS[int(v.get("method", METHOD))])
    declared = [x.name for x in decl.variables if x.causality == "output"]
    p.set_state([v[f"q0_{sanitise(c)}"] for c in p.coordinate_names],
                [v[f"qd0_{sanitise(c)}"] for c in p.core.speed_names], t=case.start_time)
    out = []
    _, held = python_outputs(p, 0)  # the FMU's outputs at initialisation choose the first stance
    for k, inputs in enumerate(decl.held_inputs(case)):
        p.set_torques([inputs[f"tau_{sanitise(j)}"] for j in p.actuated_joints])
        p.push(p.body_names[0], [inputs["F_push_x"], inputs.get("F_push_y", 0.0), inputs["F_push_z"]])
        p.advance(case.start_time + k * case.h + case.h)
        row, held = python_outputs(p, held)
        out.append({name: row[name] for name in declared})
    return out


def _case_plane(params: dict, x) -> tuple[float, float, float]:
    """(k_x, k_y, z_0) of the terrain below point ``x`` for the terrain parameters ``params`` (flat, slope, the
    patches of terrain_kind 3; stairs are flat below the drop's contact points)."""
    if params.get("terrain_kind") == 3:
        for i in range(int(params["n_patches"])):
            v = {k: params.get(f"patch_{i}_{k}", _PATCH_DEFAULT["z0" if k == "z_0" else k])
                 for k in ("x_min", "x_max", "y_min", "y_max", "z_0", "k_x", "k_y")}
            last = i == int(params["n_patches"]) - 1
            if last or (v["x_min"] <= x[0] < v["x_max"] and v["y_min"] <= x[1] < v["y_max"]):
                return v["k_x"], v["k_y"], v["z_0"]
    return params.get("k_x", 0.0), params.get("k_y", 0.0), 0.0


def random_drops(rng, n: int, decl, robot: str, q0, torque: float = 20.0) -> list[Case]:
    """Short drops of a 3D robot (3-4 steps of 2-4 ms, the lowest contact point 0-4 mm above the ground, most touch
    down): random base position, small tilt, base velocity, torques, pushes, terrain and tolerances. The joints
    stay at the posture of ``q0`` (its closed loops stay closed). ``n`` cases on flat, sloped and stepped ground,
    then ``max(1, n // 4)`` on two patches (terrain_kind 3)."""
    import plant

    p = plant.Plant(robot)
    qn = p.coordinate_names
    has_y = any(v.name == "k_y" for v in decl.variables)
    cases = []
    # the two-patch cases (terrain_kind 3) come after the n cases of the other kinds, which stay as they were
    for j in range(n + max(1, n // 4)):
        kind = int(rng.integers(0, 3)) if j < n else 3
        params = {"terrain_kind": kind, "mu": float(rng.uniform(0.4, 1.5)),
                  "rtol": float(10 ** rng.uniform(-9, -7)), "atol": 1e-9, **first_step_parameter(j)}
        # tilt: a small rotation about a random horizontal axis, composed with the standing orientation
        ang = float(rng.uniform(0.0, 0.05))
        ax = rng.normal(size=2)
        ax /= np.linalg.norm(ax)
        dq = np.array([math.cos(ang / 2), ax[0] * math.sin(ang / 2), ax[1] * math.sin(ang / 2), 0.0])
        qb = np.array([q0[qn.index(c)] for c in ("qw", "qx", "qy", "qz")])
        w1, x1, y1, z1 = dq
        w2, x2, y2, z2 = qb
        qt = [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
              w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]
        for c, val in zip(("qw", "qx", "qy", "qz"), qt):
            params[f"q0_{c}"] = float(val)
        params["q0_x"] = float(q0[qn.index("x")] + rng.uniform(-0.1, 0.1))
        params["q0_y"] = float(q0[qn.index("y")] + rng.uniform(-0.1, 0.1))
        for c in ("wx", "wy", "wz"):
            params[f"qd0_{c}"] = float(rng.uniform(-0.3, 0.3))
        for c in ("vx", "vy"):
            params[f"qd0_{c}"] = float(rng.uniform(-0.3, 0.3))
        params["qd0_vz"] = float(rng.uniform(-0.8, 0.0))
        if kind == 1:
            params["k_x"] = float(rng.uniform(-0.15, 0.15))
            if has_y:
                params["k_y"] = float(rng.uniform(-0.15, 0.15))
        elif kind == 2:
            params.update(rise=float(rng.uniform(0.02, 0.08)), run=float(rng.uniform(0.2, 0.4)),
                          count=int(rng.integers(1, 5)), direction=int(rng.choice([-1, 1])),
                          start_x=float(rng.uniform(0.3, 0.6)))
        elif kind == 3:
            # two patches meeting along y = y_split under the base (one foot on each, different slopes and
            # friction); continuous there, so no riser; the second extends beyond its box
            ys, k_x = params["q0_y"], float(rng.uniform(-0.1, 0.1))
            params["n_patches"] = 2
            for i, y_box in enumerate(((ys, UNBOUNDED), (-UNBOUNDED, ys))):
                k_y = float(rng.uniform(-0.1, 0.1)) if has_y else 0.0
                params.update({f"patch_{i}_k_x": k_x, f"patch_{i}_z_0": -k_y * ys, f"patch_{i}_mu":
                               float(rng.uniform(0.3, 1.2))})
                if has_y:
                    params.update({f"patch_{i}_y_min": y_box[0], f"patch_{i}_y_max": y_box[1],
                                   f"patch_{i}_k_y": k_y})
        # base height: the lowest contact ground point 0-4 mm above the terrain (gap along its patch's normal)
        q = np.array(q0, float)
        for i, c in enumerate(qn):
            q[i] = params.get(f"q0_{sanitise(c)}", q[i])
        gaps = []
        for i, x in enumerate(p.contact_position(c, q) for c in p.contact_names):
            k_x, k_y, z_0 = _case_plane(params, x)
            nrm = math.sqrt(1.0 + k_x * k_x + k_y * k_y)
            gaps.append(((x[2] - z_0 - k_x * x[0] - k_y * x[1]) / nrm - p.spec.contacts[i].radius, nrm))
        gap, nrm = min(gaps)
        params["q0_z"] = float(q[qn.index("z")] + (float(rng.uniform(0.0, 0.004)) - gap) * nrm)
        if rng.random() < 0.3:
            params.update(friction_change_time=float(rng.uniform(0.0, 0.005)),
                          friction_change_mu=float(rng.uniform(0.3, 1.0)))
        h = float(rng.choice([2e-3, 3e-3, 4e-3]))
        inputs = []
        for _k in range(int(rng.integers(3, 5))):
            step = {f"tau_{sanitise(j)}": float(rng.uniform(-torque, torque)) for j in p.actuated_joints}
            if rng.random() < 0.3:
                step.update({f"F_push_{a}": float(rng.uniform(-50, 50)) for a in "xyz"})
            inputs.append(step)
        cases.append(Case(params, inputs, h, start_time=float(rng.choice([0.0, 0.5]))))
    return cases


DOC_3D = r"""
The hybrid {title} plant of `plant/` (docs/plant.md: Simbody multibody dynamics with the closed chains as
constraints, SUNDIALS CVODE with every event — touchdown, impact map, lift-off, stick/slip — located inside each
`fmi2DoStep`). The same C++ core and the same model as the Python `plant.Plant("{robot}")`; the generic
`fmu.plant_{robot}.matches_reference` checks the FMU reproduces it. Model, glue and build are shared with the
other plant FMUs (fmus/plant_common): the variables are bound by name to the plant's coordinates, speeds,
actuators and contact points, with `-` and `:` of those names written `_`.

- **Run-time requirement (C++ FMU):** Debian 12's Simbody 3.7 shared libraries (`libsimbody3.7`) and the C++
  runtime must be installed on the importing machine; SUNDIALS is linked statically with its symbols hidden;
  only `fmi2*` is exported.
- **Robot:** `resources/{robot}.spec`, the flat specification of `models/robots/{robot}.toml` written by
  `plant.robot.write_flat_spec` at build time (every key of the robot file: joint quaternions, child-frame axes,
  ball joints, point loops, springs, damping, reflected rotor inertia, torque limits, contact radii); its
  terrain records are replaced by the terrain parameters.
- **Inputs** are held over the step: motor torques `tau_<joint>` (N m, joint side, {n_act} actuators, saturated
  at the robot file's torque limits), and a force `F_push_x, F_push_y, F_push_z` (N, world frame) on the
  origin of the base body `{base}`. Non-finite inputs are refused with `fmi2Error` by the generic layer.
- **Parameters:** terrain `terrain_kind` 0 flat / 1 slope `z = k_x x + k_y y` / 2 stairs along x (`rise`, `run`,
  `count`, `direction` +1 up / -1 down, `start_x`) / 3 patches (`n_patches` <= 8, patch `i` is
  `z = patch_i_z_0 + patch_i_k_x x + patch_i_k_y y` over `[patch_i_x_min, patch_i_x_max) x [patch_i_y_min,
  patch_i_y_max)` with friction `patch_i_mu`; the first containing patch wins and the last used one extends beyond
  every box; a scenario component with `terrain_parameters = true` gets them from `[terrain].patches`), friction
  `mu` (kinds 0-2), one friction change (`friction_change_time`
  >= 0, to `friction_change_mu`; negative: none), CVODE `rtol`/`atol` and `init_step` (the first step after every restart, 0: CVODE's estimate), initial state `q0_<coordinate>` and
  `qd0_<speed>`. Coordinates: base quaternion `qw, qx, qy, qz` (world from base; normalised by the plant) and
  base origin `x, y, z` (m, world), then the joints in body order (ball joints: `<joint>_qw .. _qz`). Speeds:
  base angular velocity `wx, wy, wz` and origin velocity `vx, vy, vz`, both in world axes, then the joints
  (ball joints: `<joint>_wx .. _wz`, relative angular velocity in the joint's parent frame). Defaults: the
  robot file's `[reference_pose]` lowered so that the lowest contact point is {clearance} m above the ground, at
  rest (points touching and pressed start in stick). The closed chains should be closed by the initial state:
  Baumgarte stabilisation pulls a violated loop closed, violently if far.
- **Outputs** at the communication point: `q_<coordinate>`, `qd_<speed>` (the floating-base pose and velocity
  are the base coordinates and speeds); CoM `com_x, com_y, com_z` and `com_vx, com_vy, com_vz` (world);
  per contact point `mode_<point>` (0 free, 1 stick, 2 slip) and the contact force on the robot along the
  terrain normal `F_n_<point>` and tangents `F_t1_<point>`, `F_t2_<point>` (`n = (-k_x, -k_y, 1)/|.|`,
  `t1 = (1, 0, k_x)/|.|`, `t2 = n x t1`; from the inputs held over the last step); `friction_ratio` = max
  `sqrt(F_t1^2 + F_t2^2)/F_n` over points in contact; `impact_count`; `frictionless_fallbacks` (impacts whose
  impulse needed the impact map's frictionless fallback, off the Coulomb cone by mu); `n_contacts` (points in
  contact).
- **Stance contact** (what ALIP-based controllers read): the feet are the contact points named `left-*` and
  `right-*` ({feet}). `stance` is the stance foot (-1 right, +1 left): it is kept while one of its points is in
  contact (stick or slip), also in double support; when all its points are free it becomes the foot of the
  first point in contact (contact order); in flight the last stance foot is kept (at initialisation in flight:
  the foot of the lowest point). The **stance contact point** `p_st_x, p_st_y, p_st_z` (world) is the mean of
  the ground points `c_i - r_i n` (contact sphere centre `c_i`, radius `r_i`) of the stance foot's points in
  contact — the mid-point of the foot when it is flat on the ground, the toe or the heel alone when the foot
  rolls — and in flight the mean of all the stance foot's points. The mean is used, not the centre of pressure:
  it depends on the state and the modes only (not on the torques of the step), it is fixed while the foot's
  contact set is (sticking points do not move), and it is the pivot the ALIP model assumes (thesis (3.6):
  `com_rel` is (x_c, y_c, z_c), `L` is L^x, L^y, L^z); the centre of pressure moves with every torque change
  and is undefined in flight. `L_x, L_y, L_z` is the angular momentum of the whole robot about `p_st` and
  `com_rel_x, com_rel_y, com_rel_z = com - p_st`, both in **world-aligned axes** with origin `p_st` (x forward,
  y left, z up; not the slope frame: on a slope a controller rotates them itself). When the contact set of the
  stance foot changes, `p_st` jumps and `L` with it (`L' = L + (p_st - p_st') x m v_com`).
- **Events:** with logging on, every plant event (touchdown, impact, liftoff, stick_to_slip, ...) is logged in
  category `logEvents` with its time.
- **Errors:** an integrator failure returns `fmi2Error` with the time and CVODE's message logged; the instance
  stays alive (`fmi2Reset` or `fmi2SetFMUstate` recovers).
- **FMU state:** `fmi2Get/SetFMUstate` and serialisation hold the plant's complete hybrid state ({n_state}
  doubles, `plant_get_state`); a restored state continues bit-identically.
- **Checks:** the generic `fmu.plant_{robot}.*` checks with fewer random runs than the C FMUs (a run of 3-4
  steps of 2-4 ms with touchdowns costs about 0.1 s (Cassie) to 0.35 s (Digit) per importer on the 2-core CI
  machine): {cases}; `lifecycle`: {cycles} instantiate/run/reset/state/free cycle under valgrind (about 20 s).
"""


def declaration_3d(robot: str, title: str, description: str, state_max: int, check_cases: dict,
                   lifecycle_cycles: int, clearance: float = 0.01, torque: float = 20.0):
    """The FMUDeclaration of ``plant_<robot>.fmu`` for a 3D robot file."""
    from fmus.toolchain import FMUDeclaration

    p, q0, _ = standing_state(robot, clearance)
    feet = ", ".join(f"`{c}`" for c in p.contact_names)
    cases = ", ".join(f"`{k}` {v}" for k, v in check_cases.items())
    doc = DOC_3D.format(title=title, robot=robot, n_act=len(p.actuated_joints), base=p.body_names[0],
                        clearance=clearance, feet=feet, n_state=len(p.save()), cases=cases,
                        cycles=lifecycle_cycles)
    decl = None

    def reference_fn(case):
        return reference(decl, robot, case)

    def random_fn(rng, n):
        return random_drops(rng, n, decl, robot, q0, torque)

    decl = FMUDeclaration(
        name=f"plant_{robot}", description=description, doc=doc,
        variables=[*terrain_parameters(k_y=True), *robot_variables(robot, q0, title), *solver_parameters()],
        state=state_fields(state_max), random_cases=random_fn, reference=reference_fn,
        **build_settings(robot), step_size=1e-3, lifecycle_cycles=lifecycle_cycles, check_cases=check_cases)
    return decl
