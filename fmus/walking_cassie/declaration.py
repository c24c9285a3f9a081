"""walking_cassie.fmu: Cassie's walking law (controllers/walking.py) in C: virtual constraints (3.22)/(3.23), IK,
joint PD, step management, ALIP state for the MPC; kinematics generated from models/robots/cassie.toml."""
from __future__ import annotations

import math

import numpy as np

from fmus.toolchain import Case, FMUDeclaration, Integer, Real, StateField

ROBOT = "cassie"
ROLES = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "foot")
LEGS = ("left", "right")
SWING_INERTIA = ("hip_pitch", "knee", "hip_pitch_knee", "hip_roll")  # the order of WalkingConfig.swing_inertia
OUTPUT_DOC = ("torso pitch", "torso roll", "stance hip yaw", "swing hip yaw",
              "CoM height above the inclined ground", "swing foot x (heading frame) rel. stance foot",
              "swing foot y (heading frame) rel. stance foot", "swing foot z rel. stance foot",
              "swing toe pitch")


def fmu_name(n: str) -> str:
    """The plant FMU's variable-name form of a coordinate or speed name ("left-hip-roll" -> "left_hip_roll")."""
    return n.replace("-", "_").replace(":", "_")


def _layout():
    """Coordinate and speed names of the robot file (the plant's order)."""
    from models.kinematics import Kinematics
    k = Kinematics(ROBOT)
    return k.coordinate_names, k.speed_names, k.total_mass


def _config():
    from controllers.walking import load_walking_config
    return load_walking_config(ROBOT)


def layout_function(name: str = "layout"):
    """CasADi constant: indices (as doubles) per leg: q and u index of the 5 motors, of the tarsus, q index of
    the two chain springs (14 per leg, left then right)."""
    import casadi as ca
    cfg = _config()
    qn, un, _ = _layout()
    v = []
    for leg in LEGS:
        js = [f"{leg}-{cfg.joint[r]}" for r in ROLES]
        v += [qn.index(j) for j in js] + [un.index(j) for j in js]
        v += [qn.index(f"{leg}-{cfg.joint['tarsus']}"), un.index(f"{leg}-{cfg.joint['tarsus']}")]
        v += [qn.index(f"{leg}-{s}") for s in cfg.chain_springs]
    x = ca.SX.sym("unused", 1)
    return ca.Function(name, [x], [ca.DM(v)], ["unused"], ["layout"])


def casadi_functions():
    from controllers.walking import walking_controller
    ctl = walking_controller(ROBOT)
    f_kin, f_L = ctl.kin.functions()
    return [f_kin, f_L, layout_function("layout")]


def _params_of(cfg, total_mass) -> dict:
    """The FMU's parameter values from the data files (the defaults)."""
    P = {"T_s": cfg.alip.T_s, "z_H": cfg.alip.z_H, "g": cfg.alip.g, "m": total_mass, "z_cl": cfg.z_cl,
         "s_cl": cfg.s_cl, "height_blend_s": cfg.height_blend_s, "step_time_min": cfg.step_time_min,
         "step_time_max": cfg.step_time_max,
         "heading_gain": cfg.heading_gain, "heading_correction_max": cfg.heading_correction_max,
         "contact_radius": cfg.contact_radius,
         "foot_point_fraction": cfg.foot_point_fraction, "ik_iterations": cfg.ik_iterations, "ik_step_cap": cfg.ik_step_cap,
         "swing_reaction": int(cfg.swing_reaction), "stance0": 1,
         "heading_frame": int(cfg.desired_heading_frame)}
    for k, val in zip(SWING_INERTIA, cfg.swing_inertia):
        P[f"swing_inertia_{k}"] = val
    for r in ROLES:
        kp, kd = cfg.gains[cfg.joint[r]]
        P[f"kp_{r}"], P[f"kd_{r}"] = kp, kd
        if r != "foot":  # the stance toe is passive
            skp, skd = cfg.stance_gains.get(cfg.joint[r], (kp, kd))
            P[f"kp_stance_{r}"], P[f"kd_stance_{r}"] = skp, skd
    for a in ("pitch", "roll"):
        P[f"kp_torso_{a}"], P[f"kd_torso_{a}"] = cfg.torso_gains.get(a, (0.0, 0.0))
    for i, c in enumerate(cfg.height_bezier):
        P[f"height_bezier_{i}"] = c
    return P


def _controller_with(P: dict):
    """The Python reference law with the FMU's parameter values."""
    from dataclasses import replace
    from models.alip import AlipParams
    from controllers.walking import walking_controller
    ctl = walking_controller(ROBOT)
    cfg = ctl.cfg
    gains = {cfg.joint[r]: (P[f"kp_{r}"], P[f"kd_{r}"]) for r in ROLES}
    stance_gains = {cfg.joint[r]: (P[f"kp_stance_{r}"], P[f"kd_stance_{r}"]) for r in ROLES if r != "foot"}
    cfg = replace(cfg, alip=AlipParams(m=cfg.alip.m, z_H=P["z_H"], T_s=P["T_s"], W=cfg.alip.W, g=P["g"]),
                  z_cl=P["z_cl"], s_cl=P["s_cl"], height_blend_s=P["height_blend_s"],
                  height_bezier=tuple(P[f"height_bezier_{i}"] for i in range(6)),
                  step_time_min=P["step_time_min"], step_time_max=P["step_time_max"],
                  heading_gain=P["heading_gain"], heading_correction_max=P["heading_correction_max"],
                  contact_radius=P["contact_radius"],
                  foot_point_fraction=P["foot_point_fraction"],
                  ik_iterations=int(P["ik_iterations"]), ik_step_cap=P["ik_step_cap"], gains=gains,
                  stance_gains=stance_gains,
                  torso_gains={a: (P[f"kp_torso_{a}"], P[f"kd_torso_{a}"]) for a in ("pitch", "roll")},
                  swing_reaction=bool(P["swing_reaction"]),
                  desired_heading_frame=bool(P["heading_frame"]),
                  swing_inertia=tuple(P[f"swing_inertia_{k}"] for k in SWING_INERTIA))
    ctl.cfg = cfg
    ctl.mass = P["m"]
    ctl.kp = np.array([gains[cfg.joint[r]][0] for _ in LEGS for r in ROLES])
    ctl.kd = np.array([gains[cfg.joint[r]][1] for _ in LEGS for r in ROLES])
    return ctl


def _standing_q() -> np.ndarray:
    """Cassie's static standing equilibrium on flat ground (models/data/walking_cassie_standing.toml, generated by
    experiments/cassie_scenarios.py)."""
    import tomllib
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "models" / "data" / "walking_cassie_standing.toml"
    q = tomllib.loads(path.read_text())["q"]
    return np.array([q[n] for n in _layout()[0]], float)


def _reference_q(qn) -> np.ndarray:
    """The robot file's reference pose (start values of the q inputs; cheap to load, unlike the equilibrium)."""
    from models.robot_file import read_robot_file
    from plant.robot import reference_configuration
    return np.array(reference_configuration(read_robot_file(ROBOT).source, qn), float)


def _unit_ball_quaternions(q, qn) -> None:
    """Normalise the ball joints' quaternions of ``q`` in place."""
    for k, name in enumerate(qn):
        if name.endswith(":qw"):
            q[k:k + 4] /= np.linalg.norm(q[k:k + 4])


def random_cases(rng: np.random.Generator, n: int) -> list[Case]:
    """Random walks of a few control steps: states near the standing equilibrium (joint offsets up to 0.1 rad,
    tilted pelvis, random speeds), random contact modes (touchdowns after the minimum step time end the step),
    foot placements, slopes, turn rates; parameters at the data file's values or perturbed."""
    qn, un, mass = _layout()
    cfg = _config()
    base = _params_of(cfg, mass)
    q0 = _standing_q()
    contacts = [f"{leg}_{c}" for leg in LEGS for c in (cfg.toe, cfg.heel)]
    cases = []
    for i in range(n):
        P = dict(base)
        if i % 2:
            P["T_s"] = float(rng.uniform(0.25, 0.4))
            P["z_H"] = float(rng.uniform(0.7, 0.9))
            P["height_blend_s"] = float(rng.uniform(0.0, 0.5))
            P["stance0"] = int(rng.choice([-1, 1]))
            P["kp_knee"] = float(rng.uniform(200, 800))
            P["heading_gain"] = float(rng.uniform(0.0, 2.0))
            P["heading_correction_max"] = float(rng.uniform(0.0, 0.3))
            P["foot_point_fraction"] = float(rng.uniform(0.3, 0.7))
            P["swing_inertia_hip_pitch_knee"] = float(rng.uniform(0.0, 0.6))
            P["heading_frame"] = int(rng.choice([0, 1]))
        q = q0.copy()
        q[7:] += rng.normal(scale=0.05, size=q.size - 7)
        _unit_ball_quaternions(q, qn)
        ang = rng.normal(scale=0.05, size=3)
        qt = np.array([1.0, *(0.5 * ang)])
        q[0:4] = qt / np.linalg.norm(qt)
        q[4:7] += rng.normal(scale=0.02, size=3)
        u = rng.normal(scale=0.3, size=len(un))
        h = 1e-3 * int(rng.integers(1, 40))
        steps = []
        for k in range(int(rng.integers(2, 6))):
            inp = {f"q_{fmu_name(c)}": float(q[j]) for j, c in enumerate(qn)}
            inp.update({f"qd_{fmu_name(c)}": float(u[j]) for j, c in enumerate(un)})
            inp.update({f"mode_{c}": int(rng.choice([0, 1, 1, 2])) for c in contacts})
            inp.update({"u_x": float(rng.uniform(-0.25, 0.25)), "u_y": float(rng.uniform(-0.5, 0.5)),
                        "k_x": float(rng.uniform(-0.2, 0.2)) if i % 3 else 0.0,
                        "k_y": float(rng.uniform(-0.2, 0.2)) if i % 3 else 0.0,
                        "turn_rate": float(rng.uniform(-0.5, 0.5)), "v_x_des": 0.5, "v_y_des": 0.0})
            steps.append(inp)
            q = q.copy()
            q[7:] += rng.normal(scale=0.01, size=q.size - 7)
            _unit_ball_quaternions(q, qn)
        cases.append(Case(P, steps, h=h))
    return cases


def _law_inputs(inp: dict, qn, un, contacts):
    q = np.array([inp[f"q_{fmu_name(c)}"] for c in qn])
    u = np.array([inp[f"qd_{fmu_name(c)}"] for c in un])
    in_contact = {c: inp[f"mode_{fmu_name(c)}"] != 0 for c in contacts}
    return q, u, in_contact


def _row(out, ctl) -> dict:
    row = {f"tau_{fmu_name(j)}": float(out.tau[k]) for k, j in enumerate(ctl.motor_joints)}
    row.update({"stance": int(out.stance), "t_in_step": float(out.t_in_step),
                "x_c": float(out.alip[0]), "y_c": float(out.alip[1]), "L_x": float(out.alip[2]),
                "L_y": float(out.alip[3]), "ik_residual": float(out.ik_residual), "steps": int(ctl.steps),
                "guard_steps": int(ctl.guard_steps)})
    row.update({f"err_{k}": float(out.errors[k]) for k in range(9)})
    return row


def reference(case: Case) -> list[dict]:
    """The Python law (controllers/walking.py): each doStep commits the law at the step's start with that step's
    inputs; the outputs read after it are the law at the step's end with the same inputs, not committed."""
    import copy
    ctl = _controller_with(case.params)
    qn, un = ctl.qn, ctl.un
    contacts = [f"{leg}-{c}" for leg in LEGS for c in (ctl.cfg.toe, ctl.cfg.heel)]
    out = []
    started = False
    for k, inp in enumerate(case.inputs):
        t = case.start_time + k * case.h
        q, u, ic = _law_inputs(inp, qn, un, contacts)
        args = (np.array([inp["u_x"], inp["u_y"]]), inp["k_x"], inp["k_y"], inp["turn_rate"])
        if not started:
            ctl.start(t, q, stance=int(case.params["stance0"]), k_x=inp["k_x"], k_y=inp["k_y"])
            started = True
        ctl.step(t, q, u, ic, *args)
        saved = {a: copy.copy(getattr(ctl, a)) for a in ("stance", "t_start", "t0", "h_init", "z_init", "q_d",
                                                         "steps", "guard_steps", "psi_des", "dpsi")}
        o = ctl.step(t + case.h, q, u, ic, *args)
        out.append(_row(o, ctl))
        for a, v in saved.items():
            setattr(ctl, a, v)
    return out


def _variables():
    qn, un, mass = _layout()
    cfg = _config()
    P = _params_of(cfg, mass)
    V = [
        Real("T_s", "parameter", "nominal step duration (phase s = t_in_step / T_s)", "s", start=P["T_s"], min=1e-3),
        Real("z_H", "parameter", "CoM height above the inclined ground (3.23, row 5)", "m", start=P["z_H"], min=0.1),
        Real("g", "parameter", "gravitational acceleration", "m/s2", start=P["g"], min=1e-6),
        Real("m", "parameter", "robot mass (stance gravity feedforward)", "kg", start=P["m"], min=1e-6),
        Real("z_cl", "parameter", "swing clearance above the landing height", "m", start=P["z_cl"], min=0.0),
        Real("s_cl", "parameter", "phase of the swing clearance point", "1", start=P["s_cl"], min=1e-3, max=0.999),
        Real("height_blend_s", "parameter", "duration of the CoM-height start blend", "s", start=P["height_blend_s"],
             min=0.0),
        *[Real(f"height_bezier_{i}", "parameter", f"start-blend Bezier coefficient {i} (normalised)", "1",
               start=P[f"height_bezier_{i}"]) for i in range(6)],
        Real("step_time_min", "parameter", "fraction of T_s before a touchdown ends the step", "1",
             start=P["step_time_min"], min=0.0, max=1.0),
        Real("step_time_max", "parameter", "fraction of T_s at which the step ends without a touchdown", "1",
             start=P["step_time_max"], min=1.0, max=5.0),
        Real("heading_gain", "parameter", "heading feedback gain on the per-step turn (0 < g < 2)", "1",
             start=P["heading_gain"], min=0.0, max=2.0),
        Real("heading_correction_max", "parameter", "largest heading correction of one step's turn", "rad",
             start=P["heading_correction_max"], min=0.0, max=1.0),
        Real("contact_radius", "parameter", "contact sphere radius (stance point on the ground)", "m",
             start=P["contact_radius"], min=0.0),
        Real("foot_point_fraction", "parameter", "foot point = heel + f (toe - heel): ALIP pivot, outputs 5-8, "
             "gravity feedforward (data: under the foot joint)", "1", start=P["foot_point_fraction"], min=0.0,
             max=1.0),
        Integer("ik_iterations", "parameter", "Newton steps of the IK per call", start=P["ik_iterations"], min=1,
                max=20),
        Real("ik_step_cap", "parameter", "largest IK step per component", "rad", start=P["ik_step_cap"], min=1e-6),
        *[Real(f"{g}_{s}{r}", "parameter", f"{'stiffness' if g == 'kp' else 'damping'} of the "
               f"{'stance ' if s else 'swing '}{r.replace('_', ' ')} motor", "N.m/rad" if g == "kp" else "N.m.s/rad",
               start=P[f"{g}_{s}{r}"], min=0.0)
          for r in ROLES for s in ("", "stance_") for g in ("kp", "kd") if not (s and r == "foot")],
        *[Real(f"{g}_torso_{a}", "parameter", f"torso {a} feedback on the stance hip "
               f"({'stiffness' if g == 'kp' else 'damping'})", "N.m/rad" if g == "kp" else "N.m.s/rad",
               start=P[f"{g}_torso_{a}"], min=0.0) for a in ("pitch", "roll") for g in ("kp", "kd")],
        *[Real(f"swing_inertia_{k}", "parameter", f"swing leg inertial feedforward: {k.replace('_', ' ')} entry of "
               "the joint-space inertia", "kg.m2", start=P[f"swing_inertia_{k}"]) for k in SWING_INERTIA],
        Integer("swing_reaction", "parameter", "1: the stance hip pitch and roll cancel the swing hip's torque",
                start=P["swing_reaction"], min=0, max=1, allowed=(0, 1)),
        Integer("heading_frame", "parameter", "heading frame of the swing target, foot placement and ALIP state: "
                "1 the desired heading psi_des + turn_rate t_in, 0 the pelvis yaw", start=P["heading_frame"], min=0,
                max=1, allowed=(0, 1)),
        Integer("stance0", "parameter", "stance of the first step: +1 left, -1 right", start=1, min=-1, max=1,
                allowed=(-1, 1)),
    ]
    q0 = _reference_q(qn)
    for j, c in enumerate(qn):
        V.append(Real(f"q_{fmu_name(c)}", "input", f"plant coordinate {c}", "m" if c in ("x", "y", "z") else
                      ("1" if c.endswith("qw") or c.endswith("qx") or c.endswith("qy") or c.endswith("qz")
                       else "rad"), start=float(q0[j])))
    for c in un:
        V.append(Real(f"qd_{fmu_name(c)}", "input", f"plant speed {c}", "m/s" if c in ("vx", "vy", "vz") else
                      "rad/s", start=0.0))
    for leg in LEGS:
        for c in (cfg.toe, cfg.heel):
            V.append(Integer(f"mode_{leg}_{c}", "input", f"{leg}-{c} contact mode: 0 free, 1 stick, 2 slip",
                             start=1, min=0, max=2, allowed=(0, 1, 2)))
    V += [
        Real("u_x", "input", "MPC foot placement x (heading frame)", "m", start=0.0, min=-2.0, max=2.0),
        Real("u_y", "input", "MPC foot placement y (heading frame)", "m", start=0.0, min=-2.0, max=2.0),
        Real("k_x", "input", "ground slope tan(alpha_x)", "1", start=0.0, min=-1.0, max=1.0),
        Real("k_y", "input", "ground slope tan(alpha_y)", "1", start=0.0, min=-1.0, max=1.0),
        Real("v_x_des", "input", "velocity command (for the MPC; not used by the law)", "m/s", start=0.0),
        Real("v_y_des", "input", "velocity command (for the MPC; not used by the law)", "m/s", start=0.0),
        Real("turn_rate", "input", "turn rate command (dpsi = turn_rate T_s per step plus the heading feedback)", "rad/s", start=0.0,
             min=-3.0, max=3.0),
    ]
    for leg in LEGS:
        for r in ROLES:
            V.append(Real(f"tau_{leg}_{cfg.joint[r].replace('-', '_')}", "output",
                          f"motor torque at {leg}-{cfg.joint[r]} (joint side)", "N.m"))
    V += [
        Integer("stance", "output", "current stance: +1 left, -1 right"),
        Real("t_in_step", "output", "time since the step started", "s"),
        Real("x_c", "output", "ALIP state: CoM x rel. stance point (heading frame)", "m"),
        Real("y_c", "output", "ALIP state: CoM y rel. stance point (heading frame)", "m"),
        Real("L_x", "output", "ALIP state: angular momentum about the stance point, x (heading frame)", "kg.m2/s"),
        Real("L_y", "output", "ALIP state: angular momentum about the stance point, y (heading frame)", "kg.m2/s"),
        *[Real(f"err_{k}", "output", f"tracking error h - h_d of (3.22) row {k + 1}: {OUTPUT_DOC[k]}",
               "m" if k in (4, 5, 6, 7) else "rad") for k in range(9)],
        Real("ik_residual", "output", "largest IK residual after its last step (outputs and stance-foot pins)", "1"),
        Integer("steps", "output", "steps ended since the start"),
        Integer("guard_steps", "output", "steps ended by the maximum duration (no touchdown seen)"),
    ]
    return V


FMU = FMUDeclaration(
    name="walking_cassie",
    description="Cassie walking controller: virtual constraints (3.22)/(3.23), IK, joint PD, step management",
    doc=r"""
The walking law of `controllers/walking.py` (Gibson 2023, Sect. 3.4) for Cassie, in C, with the kinematics
(points, Jacobians, CoM, angular momentum) generated from `models/robots/cassie.toml` by `models/kinematics.py`.
Inputs: the plant state by the plant FMU's names (`q_*`, `qd_*`), the contact modes (`mode_*`), the MPC's foot
placement `u_x, u_y`, the slopes `k_x, k_y` and `turn_rate`. Each call: step management (a step ends on a
touchdown of the swing foot after `step_time_min T_s`, or at `step_time_max T_s`), references (3.23) at phase
`s = t_in_step / T_s` with the per-step turn `turn_rate T_s` plus the heading feedback (`heading_gain`,
`heading_correction_max`), IK (`ik_iterations` capped Newton steps, least squares, warm-started, stance foot pinned,
`q_tarsus = q_tarsus,meas - (q_knee - q_knee,meas)`), joint PD plus the stance gravity feedforward along the ALIP
ground force, torso feedback on the stance hip, passive stance toe. Outputs: the 10 motor torques (names of the
plant FMU's inputs), `stance`, `t_in_step`, the ALIP state `x_c, y_c, L_x, L_y` about the stance point in the
heading frame, the tracking errors `err_0..8` of (3.22), `ik_residual`, step counters. Outputs are direct
feedthrough of the inputs at the current time; `fmi2DoStep` commits the step bookkeeping and the IK warm start
computed at the step's start. A coordinate quaternion whose norm is not within 1e-3 of 1 is refused.
""",
    variables=_variables(),
    state=[StateField("double[55]", "law", "the law's state, packed (model.c law_pack): started, stance, has_q_d, "
                      "steps, guard_steps, t_start (s), t0 (s), z_init (m), h_init[9], q_d[35], psi_des (rad), dpsi (rad), "
                      "dpsi_set"),
           # the law state that the last output calculation produced, reused by doStep when neither the inputs
           # nor the time changed since (one law run per communication step instead of two)
           StateField("double[55]", "c_law", "cached law state of the last output calculation (packed)"),
           StateField("int", "c_valid", "1 when c_law holds the last output calculation's law state"),
           StateField("double", "c_time", "s, the time of that calculation"),
           StateField("double[35]", "kin_q", "the measured q of the cached kinematics"),
           StateField("double[702]", "kin", "cached kinematics at kin_q (model.c Kin: points, Jacobians, CoM, R)"),
           StateField("int", "kin_valid", "1 when kin holds the kinematics at kin_q"),
           StateField("double[70]", "am_key", "q, u and the reference point of the cached angular momentum"),
           StateField("double[3]", "am", "cached angular momentum (world) at am_key"),
           StateField("int", "am_valid", "1 when am holds the angular momentum at am_key")],
    codegen_sources=("controllers/walking.py", "models/kinematics.py", "models/data/walking_cassie.toml",
                     "models/robots/cassie.toml", "models/data/walking_cassie_standing.toml"),
    step_size=1e-3,
    check_cases={"matches_reference": 200, "rebuild_from_sources": 20, "libcosim_equals_fmpy": 20},
    lifecycle_cycles=200,
)
