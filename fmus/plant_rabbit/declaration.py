"""plant_rabbit.fmu: the hybrid RABBIT plant (plant/src: Simbody + SUNDIALS CVODE) as FMI 2.0 Co-Simulation.

C++ FMU: the plant core's sources are compiled into the binary (Simbody is a Debian shared library needed at
run time, SUNDIALS is linked statically with hidden symbols); the robot is ``resources/rabbit.spec``, a flat
specification written by ``plant.robot.write_flat_spec`` at build time. The Python reference is
``plant.Plant`` driven exactly like the FMU (``reference_run``).
"""
from __future__ import annotations

import math

import numpy as np

from fmus.toolchain import Case, FMUDeclaration, Integer, Real, StateField

COORDS = ("x", "z", "pitch", "right_hip", "right_knee", "left_hip", "left_knee")
JOINTS = COORDS[3:]
CONTACTS = ("right_foot", "left_foot")
# RABBIT dropped from 5 cm above its swing-down posture: both legs touch down within 0.2 s.
Q0 = (0.0, 0.85, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2)
SIMBODY_LIBS = ("-lSimTKsimbody", "-lSimTKmath", "-lSimTKcommon")
SUNDIALS_LIBS = tuple(f"/usr/lib/x86_64-linux-gnu/libsundials_{lib}.a" for lib in (
    "cvode", "nvecserial", "sunlinsoldense", "sunmatrixdense", "sunnonlinsolfixedpoint", "sunnonlinsolnewton",
    "generic"))
STATE_MAX = 256  # doubles of the plant's hybrid state the FMU state holds (RABBIT: 141)


def _casadi_functions():
    return []  # numerical code is the C++ plant core, not generated


def write_resources(dest) -> None:
    from plant.robot import write_flat_spec

    write_flat_spec(f"{dest}/rabbit.spec", "rabbit", {"kind": "flat", "mu": 1.0})


def terrain_dict(p: dict) -> dict:
    """The ``plant.Plant`` terrain of the FMU parameters ``p`` (defaults from the declaration)."""
    v = {x.name: x.start for x in FMU.variables if x.causality == "parameter"}
    v.update(p)
    kind = int(v["terrain_kind"])
    t = {"kind": ("flat", "slope", "stairs")[kind], "mu": float(v["mu"])}
    if kind == 1:
        t["k_x"] = float(v["k_x"])
    elif kind == 2:
        t.update(rise=float(v["rise"]), run=float(v["run"]), count=int(v["count"]),
                 direction="up" if int(v["direction"]) > 0 else "down", start_x=float(v["start_x"]))
    if float(v["friction_change_time"]) >= 0:
        t["friction_change"] = [{"time": float(v["friction_change_time"]), "mu": float(v["friction_change_mu"])}]
    return t, v


def python_outputs(p, held, k_x: float) -> tuple[dict, str]:
    """The FMU's outputs computed from a ``plant.Plant`` (independently of the FMU's C++ glue), and the stance
    contact name to hold (``held``: the previous one, None at initialisation)."""
    out = {f"q_{c}": float(x) for c, x in zip(COORDS, p.q)}
    out.update({f"qd_{c}": float(x) for c, x in zip(COORDS, p.u)})
    com, vc = p.com(), p.com_velocity()
    out.update(com_x=com[0], com_z=com[2], com_vx=vc[0], com_vz=vc[2])
    modes = p.modes()
    forces = p.contact_forces()
    code = {"free": 0, "stick": 1, "slip": 2}
    stance = next((c for c in CONTACTS if modes[c] != "free"), None)
    if held is None or modes[held] == "free":  # held while in contact and through flight
        if stance is not None:
            held = stance
        elif held is None:
            z = {c: p.contact_position(c)[2] for c in CONTACTS}
            held = min(CONTACTS, key=lambda c: z[c])  # first on ties
    out["stance"] = -1 if held == "right_foot" else 1
    out["n_contacts"] = sum(modes[c] != "free" for c in CONTACTS)
    ps = p.contact_position(held)
    out.update(p_st_x=ps[0], p_st_z=ps[2], L_y=p.angular_momentum(ps)[1])
    ratio = 0.0
    for c in CONTACTS:
        # contact frame of plant/src (Terrain::frame): n = (-k_x, 0, 1)/|.|, t1 = (1, 0, k_x)/|.| (stairs: k_x 0)
        n = np.array([-k_x, 0.0, 1.0]) / math.sqrt(1 + k_x * k_x)
        t1 = np.array([1.0, 0.0, k_x]) / math.sqrt(1 + k_x * k_x)
        fn, ft = float(forces[c] @ n), float(forces[c] @ t1)
        out[f"mode_{c}"] = code[modes[c]]
        out[f"F_n_{c}"], out[f"F_t_{c}"] = fn, ft
        if modes[c] != "free" and fn > 0:
            ratio = max(ratio, abs(ft) / fn)
    out["friction_ratio"] = ratio
    out["impact_count"] = p.impact_count
    return out, held


def reference(case: Case) -> list[dict]:
    """``plant.Plant`` (Python module over the same core) driven as the FMU is: state, torques, push, advance."""
    import plant

    terrain, v = terrain_dict(case.params)
    p = plant.Plant("rabbit", terrain=terrain, rtol=float(v["rtol"]), atol=float(v["atol"]))
    inputs = {x.name: x.start for x in FMU.variables if x.causality == "input"}
    p.set_state([v[f"q0_{c}"] for c in COORDS], [v[f"qd0_{c}"] for c in COORDS], t=case.start_time)
    k_x = float(v["k_x"]) if int(v["terrain_kind"]) == 1 else 0.0
    out = []
    _, held = python_outputs(p, None, k_x)  # the FMU's outputs at initialisation choose the first stance
    for k, inp in enumerate(case.inputs):
        inputs.update(inp)
        p.set_torques([inputs[f"tau_{j}"] for j in JOINTS])
        p.push("torso", [inputs["F_push_x"], 0.0, inputs["F_push_z"]])
        p.advance(case.start_time + k * case.h + case.h)
        row, held = python_outputs(p, held, k_x)
        out.append(row)
    return out


def pd_torques(q, u, kp=200.0, kd=10.0, q_ref=Q0[3:]):
    """PD torques toward the initial joint posture (the drop profile of the checks)."""
    return [kp * (q_ref[i] - q[3 + i]) - kd * u[3 + i] for i in range(4)]


def random_cases(rng, n: int) -> list[Case]:
    """Short RABBIT drops (up to 0.16 s, most touch down): random posture near the drop pose (lowest foot
    1-6 cm above the ground), speeds, torques, pushes, terrain and tolerances."""
    cases = []
    for _ in range(n):
        kind = int(rng.integers(0, 3))
        params = {"terrain_kind": kind, "mu": float(rng.uniform(0.4, 1.5)),
                  "q0_z": float(rng.uniform(0.80, 0.85)), "q0_x": float(rng.uniform(-0.1, 0.1)),
                  "rtol": float(10 ** rng.uniform(-10, -7)), "atol": 1e-9}
        for i, c in enumerate(COORDS[2:]):
            params[f"q0_{c}"] = Q0[2 + i] + float(rng.uniform(-0.1, 0.1))
        for c in COORDS:
            params[f"qd0_{c}"] = float(rng.uniform(-0.5, 0.5))
        params["qd0_z"] = float(rng.uniform(-1.0, 0.0))
        if kind == 1:
            params["k_x"] = float(rng.uniform(-0.15, 0.15))
        elif kind == 2:
            params.update(rise=float(rng.uniform(0.02, 0.08)), run=float(rng.uniform(0.2, 0.4)),
                          count=int(rng.integers(1, 5)), direction=int(rng.choice([-1, 1])),
                          start_x=float(rng.uniform(0.1, 0.4)))
        if rng.random() < 0.3:
            params.update(friction_change_time=float(rng.uniform(0.0, 0.02)),
                          friction_change_mu=float(rng.uniform(0.3, 1.0)))
        n_steps = int(rng.integers(3, 8))
        h = float(rng.choice([5e-3, 1e-2, 2e-2]))
        inputs = []
        for _k in range(n_steps):
            step = {f"tau_{j}": float(rng.uniform(-20, 20)) for j in JOINTS}
            if rng.random() < 0.3:
                step.update(F_push_x=float(rng.uniform(-50, 50)), F_push_z=float(rng.uniform(-20, 20)))
            inputs.append(step)
        cases.append(Case(params, inputs, h, start_time=float(rng.choice([0.0, 0.5]))))
    return cases


DOC = r"""
The hybrid RABBIT plant of `plant/` (docs/plant.md: Simbody multibody dynamics, SUNDIALS CVODE with every
event — touchdown, impact map, lift-off, stick/slip — located inside each `fmi2DoStep`). The same C++ core as
the Python `plant.Plant`; `plant.fmu.matches_python_plant` checks the FMU reproduces it.

- **Run-time requirement (C++ FMU):** unlike the C FMUs, the binary links Debian 12's Simbody 3.7 shared
  libraries (`libSimTKsimbody.so.3.7`, `libSimTKmath`, `libSimTKcommon`: package `libsimbody3.7`) and the C++
  runtime; they must be installed on the importing machine. SUNDIALS is linked statically with its symbols
  hidden; only `fmi2*` is exported. The FMU therefore runs on Debian 12 / x86_64 (or a system with the same
  Simbody 3.7 ABI), not on an arbitrary Linux.
- **Robot:** `resources/rabbit.spec`, the flat specification of `models/robots/rabbit.toml` written by
  `plant.robot.write_flat_spec` at build time; the terrain records are replaced by the terrain parameters.
- **Inputs** are held over the step: joint torques `tau_<joint>` (N m, actuator order), and a force
  (`F_push_x`, 0, `F_push_z`) N on the torso origin (world frame). Non-finite inputs are refused with
  `fmi2Error` by the generic layer.
- **Parameters:** terrain `terrain_kind` 0 flat / 1 slope `z = k_x x` / 2 stairs (`rise`, `run`, `count`,
  `direction` +1 up / -1 down, `start_x`), friction `mu`, one friction change (`friction_change_time` >= 0, to
  `friction_change_mu`; negative: none), CVODE `rtol`/`atol`, initial state `q0_<coord>`, `qd0_<coord>`
  (coordinates x, z, pitch, right_hip, right_knee, left_hip, left_knee; points touching and pressed start in
  stick).
- **Outputs** at the communication point: `q_<coord>`, `qd_<coord>`; CoM `com_x, com_z, com_vx, com_vz`;
  `stance` (-1 right, +1 left, as the RABBIT controllers' input): the stance point is kept while it is in
  contact (also in double support) and through flight, and switches to the first point in contact (right
  first) when it becomes free; at initialisation in flight it is the lower foot. `n_contacts` counts points in
  contact (0: flight). The stance point's position `p_st_x, p_st_z` and the angular momentum `L_y` about it;
  per point `mode_<point>` (0 free,
  1 stick, 2 slip), `F_n_<point>`, `F_t_<point>` (force on the robot along the contact normal and tangent
  `t1 = (1, 0, k_x)/|.|`, from the torques held over the last step); `friction_ratio` = max |F_t|/F_n over
  points in contact; `impact_count` (impacts since initialisation).
- **Events:** with logging on, every plant event (touchdown, impact, liftoff, stick_to_slip, zeno, ...) is
  logged in category `logEvents` with its time.
- **Errors:** an integrator failure (CVODE step-size collapse, too many steps) returns `fmi2Error` with the
  time and CVODE's message logged; the instance stays alive (`fmi2Reset` or `fmi2SetFMUstate` recovers).
- **FMU state:** `fmi2Get/SetFMUstate` and serialisation work: the FMU state holds the plant's complete hybrid
  state as 141 doubles (`plant_get_state`: time, q, u, held inputs, per-point mode, anchor, slip direction,
  arming, terrain friction), loaded into the instance's C++ plant object before the next step; a restored
  state continues bit-identically.
- **Checks:** the generic `fmu.plant_rabbit.*` checks run with the usual numbers of random runs, except
  `lifecycle`: 20 instantiate/run/reset/state/free cycles under valgrind instead of 1000 (each builds a Simbody
  system, about 2 s under valgrind).
"""

FMU = FMUDeclaration(
    name="plant_rabbit",
    description="Hybrid RABBIT plant (Simbody + SUNDIALS CVODE, C++), every event inside each step",
    doc=DOC,
    variables=[
        Integer("terrain_kind", "parameter", "terrain: 0 flat, 1 slope z = k_x x, 2 stairs", start=0,
                min=0, max=2, allowed=(0, 1, 2)),
        Real("k_x", "parameter", "slope dz/dx (terrain_kind 1)", "1", start=0.0, min=-1.0, max=1.0),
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
        *[Real(f"q0_{c}", "parameter", f"initial {c}", "m" if c in ("x", "z") else "rad", start=Q0[i])
          for i, c in enumerate(COORDS)],
        *[Real(f"qd0_{c}", "parameter", f"initial rate of {c}", "m/s" if c in ("x", "z") else "rad/s", start=0.0)
          for c in COORDS],
        *[Real(f"tau_{j}", "input", f"motor torque at {j} (joint side)", "N.m", start=0.0) for j in JOINTS],
        Real("F_push_x", "input", "external force on the torso origin, world x", "N", start=0.0),
        Real("F_push_z", "input", "external force on the torso origin, world z", "N", start=0.0),
        *[Real(f"q_{c}", "output", f"generalised coordinate {c}", "m" if c in ("x", "z") else "rad")
          for c in COORDS],
        *[Real(f"qd_{c}", "output", f"rate of {c}", "m/s" if c in ("x", "z") else "rad/s") for c in COORDS],
        Real("com_x", "output", "centre of mass x", "m"),
        Real("com_z", "output", "centre of mass z", "m"),
        Real("com_vx", "output", "centre of mass velocity x", "m/s"),
        Real("com_vz", "output", "centre of mass velocity z", "m/s"),
        Real("L_y", "output", "angular momentum about the stance contact point", "kg.m2/s"),
        Integer("stance", "output", "stance leg: -1 right, +1 left (held through flight)"),
        Integer("n_contacts", "output", "contact points in contact (stick or slip); 0 in flight"),
        Real("p_st_x", "output", "stance contact point position x", "m"),
        Real("p_st_z", "output", "stance contact point position z", "m"),
        *[v for c in CONTACTS for v in (
            Integer(f"mode_{c}", "output", f"{c} mode: 0 free, 1 stick, 2 slip"),
            Real(f"F_n_{c}", "output", f"{c} contact force along the terrain normal", "N"),
            Real(f"F_t_{c}", "output", f"{c} contact force along the terrain tangent t1", "N"))],
        Real("friction_ratio", "output", "max |F_t|/F_n over points in contact (0 if none)", "1"),
        Integer("impact_count", "output", "impacts since initialisation"),
    ],
    state=[StateField(f"double[{STATE_MAX}]", "plant_state", "the plant's complete hybrid state (plant_get_state)"),
           StateField("int", "n_state", "number of valid values in plant_state"),
           StateField("int", "stance_contact", "index of the held stance contact point (-1: not chosen yet)"),
           StateField("double", "key_id", "instance that saved plant_state"),
           StateField("double", "key_count", "its save counter (plant object holds this state if equal)")],
    casadi_functions=_casadi_functions, random_cases=random_cases, reference=reference,
    extra_sources=(),
    cxx_sources=("plant_glue.cpp", "plant/src/plant_c.cpp", "plant/src/hybrid.cpp", "plant/src/model.cpp"),
    cxx_headers=("plant/src/plant_c.h", "plant/src/hybrid.hpp", "plant/src/model.hpp", "plant/src/spec.hpp"),
    include_dirs=("/usr/include/simbody", "/usr/include/eigen3"),
    link_libs=SIMBODY_LIBS, static_libs=SUNDIALS_LIBS,
    resources=write_resources, model_hooks=True,
    codegen_sources=("plant/src", "plant/robot.py", "models/robots/rabbit.toml"),
    step_size=1e-3, lifecycle_cycles=20,
)
