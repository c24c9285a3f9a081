"""plant_rabbit.fmu: the hybrid RABBIT plant (plant/src: Simbody + SUNDIALS CVODE) as FMI 2.0 Co-Simulation.

C++ FMU: the plant core's sources are compiled into the binary (Simbody is a Debian shared library needed at
run time, SUNDIALS is linked statically with hidden symbols); the robot is ``resources/rabbit.spec``, a flat
specification written by ``plant.robot.write_flat_spec`` at build time. The Python reference is
``plant.Plant`` driven exactly like the FMU (``reference_run``).
"""
from __future__ import annotations

import math

from fmus.plant_common import plant_fmu
from fmus.toolchain import Case, FMUDeclaration, Integer, Real

COORDS = ("x", "z", "pitch", "right_hip", "right_knee", "left_hip", "left_knee")
JOINTS = COORDS[3:]
CONTACTS = ("right_foot", "left_foot")
# RABBIT dropped from 5 cm above its swing-down posture: both legs touch down within 0.2 s.
Q0 = (0.0, 0.85, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2)
STATE_MAX = 256  # doubles of the plant's hybrid state the FMU state holds (RABBIT: 141)


def terrain_dict(p: dict) -> tuple[dict, dict]:
    """The ``plant.Plant`` terrain of the FMU parameters ``p`` (defaults from the declaration)."""
    return plant_fmu.terrain_dict(FMU, p)


def reference(case: Case) -> list[dict]:
    """``plant.Plant`` (Python module over the same core) driven as the FMU is: state, torques, push, advance."""
    return plant_fmu.reference(FMU, "rabbit", case)


def pd_torques(q, u, kp=200.0, kd=10.0, q_ref=Q0[3:]):
    """PD torques toward the initial joint posture (the drop profile of the checks)."""
    return [kp * (q_ref[i] - q[3 + i]) - kd * u[3 + i] for i in range(4)]


def random_cases(rng, n: int) -> list[Case]:
    """Short RABBIT drops (up to 0.16 s, most touch down): random posture near the drop pose (lowest foot
    1-6 cm above the ground), speeds, torques, pushes, terrain and tolerances."""
    cases = []
    for j in range(n):
        kind = int(rng.integers(0, 3))
        params = {"terrain_kind": kind, "mu": float(rng.uniform(0.4, 1.5)),
                  "q0_z": float(rng.uniform(0.80, 0.85)), "q0_x": float(rng.uniform(-0.1, 0.1)),
                  "rtol": float(10 ** rng.uniform(-10, -7)), "atol": 1e-9}
        params.update(plant_fmu.first_step_parameter(j))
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
  `friction_change_mu`; negative: none), CVODE `rtol`/`atol` and `init_step` (the first step after every restart, 0: CVODE's estimate), initial state `q0_<coord>`, `qd0_<coord>`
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
        *plant_fmu.terrain_parameters(k_y=False),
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
        *plant_fmu.solver_parameters(),
    ],
    state=plant_fmu.state_fields(STATE_MAX),
    **plant_fmu.build_settings("rabbit"),
    step_size=1e-3, lifecycle_cycles=20,
)
