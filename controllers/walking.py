"""Walking controller of the 3D bipeds: virtual constraints (3.22)/(3.23), inverse kinematics, joint PD.

Gibson (2023), Sect. 3.4 (Cassie) and Sect. 4.4 (Digit). One law for both robots: one configuration type
(:class:`WalkingConfig`) read by one reader (:func:`load_walking_config`, every key through
``models.robot_file.Table``) from ``models/data/walking_<robot>.toml``, the ALIP constants (m, z_H, T_s, W) from
``models/data/alip_<robot>.toml``. The configuration picks the robot's pieces:

- ``[robot] toe_actuation``: ``"direct"`` (Cassie: one toe motor is the foot joint; 9 outputs, the 9th the swing
  toe pitch) or ``"linkage"`` (Digit: toe pitch and roll joints driven by two motors through rods; 10 outputs, the
  9th and 10th the swing foot's pitch and roll from its sole corners, :meth:`WalkingController.outputs_sole`;
  the toe targets mapped to motor targets by ``models.toe_linkage.ToeLinkage``);
- ``[ik] method``: ``"pinned_newton"`` (Cassie's whole-body Newton below) or ``"algorithm_b1"`` (Digit: the
  thesis' Algorithm B.1 on the legs plus direct joint tasks plus the arms' IK,
  :meth:`WalkingController.inverse_kinematics_b1`);
- ``[feedforward]``: the ALIP ground force (Cassie) or the stance-knee torque (Digit); ``[torso]`` and
  ``[swing_inertia]`` (Cassie only); ``[gains]`` in Table 4.3's form (swing K_p, stance K_p, K_d x rho) for both;
  ``[robot] clip_torques`` (Digit: the robot file's torque limits).

The sections below describe Cassie's instance; Digit's differs where the list above says, and shares the phase,
step management, references (3.23) (plus the foot roll row ``atan(k)`` across the heading), heading frame and
ALIP state.

Phase and steps
---------------
``s = t / T_s`` with t the time since the last step start (the thesis prints ``s = (T_s - t)/T_s``, but its
(3.23) equals the initial outputs ``h^init`` at ``s = 0`` and the targets at ``s = 1``, so ``t / T_s`` is meant;
``s`` is clipped to [0, 1]). A step ends when a contact point of the swing foot is in contact (the plant's
contact modes) after ``step_time_min T_s``, or at ``step_time_max T_s`` as a guard (counted). Stance sign
``sigma`` = +1 left, -1 right.

Outputs (3.22), all measured in the heading frame (``R_z(psi)``, "Heading frame" below)
------------------------------------------------------------------------------------
1. torso pitch, 2. torso roll (Z-Y-X Euler angles of the pelvis),
3. stance hip yaw, 4. swing hip yaw (joint angles),
5. CoM height above the inclined ground, ``p^z - k_x p^x - k_y p^y`` with ``p = p_CoM - p_st`` (world),
6.-8. ``p_st->sw``: swing foot point minus stance foot point, in the heading frame,
9. absolute swing toe pitch: the angle of the swing foot's heel->toe line above the horizontal, along the heading.

Heading frame
-------------
The frame of outputs 6-9, of the foot placement ``u`` and of the ALIP state is ``R_z(psi)``. With ``[reference]
heading_frame = "pelvis"`` (the law before session 9) ``psi`` is the pelvis yaw. With ``"desired"`` (the data
file's choice since session 9; project choice, measured) it is the desired heading of the turning feedback below,
advancing within the step: ``psi = psi_des + turn_rate t`` (continuous across step ends, where ``psi_des`` takes
that value). Why: a line foot's toe slips in yaw (torsion), so the pelvis yaw swings every step and drifts in
slip-heavy walks; in the pelvis frame the swing target, the placement and the ALIP state turn with it, the
placement's lateral offset (``|u_y|`` ~ 0.25-0.5 m) then moves the landing foot by about ``|u_y| delta`` along the
walk, and a heading offset turns the commanded velocity in the world. The desired frame does not swing; the pelvis
is still turned towards it by the stance hip yaw and the heading feedback. Measured (R4, 1 m/s sideways on mu =
0.6, MPC told 0.6; docs/walking.md, "Heading frame"): the pelvis frame fell at 3.997 s, the desired frame walks
the 10 s at (-0.025, 0.816) m/s in the world for (0, 1.0).

Foot point
----------
The foot point of a leg is ``heel + f (toe - heel)`` on the line of its toe and heel contact sphere centres; the
stance point of the ALIP state and of output 5 is that point moved by one contact radius onto the ground (along
the terrain normal). ``f`` ([robot] foot_point of the data file): ``"under_joint"`` puts the point on the line
nearest to the foot joint's axis (robot file; 0.375 from the heel on Cassie). With the stance toe passive the
joint carries no torque, so the ground force of a flat stance foot passes through its axis and the centre of
pressure lies under it (plus ``h F_x/F_z``, h = 0.057 m the axis height, zero on average over a step): the ALIP
pivot of (3.10) is there. The midpoint (``"midpoint"``, f = 0.5, the law before) is 0.02 m ahead of it on Cassie,
and the ALIP state measured about it carried that offset in x_c: a forward drift of 0.06 m/s at zero command
(docs/walking.md, "The forward drift"). The swing target (outputs 6-8, the MPC's contact to contact placement) and
the gravity feedforward use the same point.

References (3.23)
-----------------
``0, 0, (1-s) h3^init - s dpsi/2, (1-s) h4^init + s dpsi/2, z_H(t), cosine blend from h6,7^init to u,
parabola through (0, h8^init), (s_cl, D + z_cl), (1, D) with D = k_x u^w_x + k_y u^w_y`` (``models.swing``;
``u^w = R_z(psi) u`` the placement in world axes, as the slopes are), and
``atan(k)`` along the heading (the slope; (3.23)'s ``k_x`` is its small-angle form).

Turning: the thesis's per-step turn is ``dpsi = turn_rate T_s``. Open loop, the heading is an integrator of every
yaw error of a step (stance hip yaw tracking at the step end, the stance foot twisting on the ground), so the
mean yaw rate is not the command (measured: 0.377 rad/s for 0.3, a drift of -0.39 rad/s while walking
sideways; docs/walking.md). The law closes the loop on the heading (project choice): a desired heading
``psi_des`` starts at the measured heading and advances at every step end by ``turn_rate`` times that step's
duration; each step's turn, fixed at its start, is ``dpsi = turn_rate T_s + clip(g_psi (psi_des - psi), +-c)``
(``psi`` the measured heading at the step start, ``g_psi`` = [reference] heading_gain, ``c`` =
heading_correction_max). Over a step the pelvis turns by ``h3^init + dpsi/2`` relative to the stance foot
(``h3^init`` ~ the previous step's ``dpsi/2``), so the heading error obeys
``e_{k+1} = (1 - g_psi/2) e_k - (g_psi/2) e_{k-1} + d_k`` (``d_k`` the step's yaw disturbance): stable for
``0 < g_psi < 2``, a constant disturbance leaves the constant offset ``d/g_psi`` and no rate error. The data
file sets ``g_psi = 0.5``, ``c = 0.15`` rad (since session 8: the turning walk then tracks 0.312 rad/s for 0.3,
open loop it turned at 0.370; ``heading_gain = 0`` gives the open-loop ``dpsi = turn_rate T_s``; docs/walking.md).
``z_H(t)`` blends from the initial CoM height to z_H with the Bezier polynomial of the data file over
``height_blend_s`` (the standing start).

Inverse kinematics (Appendix B.1 style)
---------------------------------------
Unknowns: the pelvis pose (6, in the plant's speed coordinates: world angular and linear velocity) and the nine
motor joints other than the stance toe (stance hip roll, yaw, pitch, knee; swing hip roll, yaw, pitch, knee, toe).
Cassie's closed chain is approximated by its slope: a knee step moves the tarsus by minus the same amount (the
public code's rule ``q_tarsus = -q_knee + 13 deg``, the springs held), anchored at the measured state:
``q_tarsus = q_tarsus,meas - (q_knee - q_knee,meas)``, so the IK's model of the robot is exact at the measured
state. (The rule's absolute form ``q_tarsus = -q_knee - q_shin - q_heel_spring + 13 deg``, which the law used
before, is 3.6 mrad off at the standing equilibrium but 17 mrad off on a loaded stance leg and -10 mrad on the
swing leg while walking: the IK then saw a pelvis pitched 17 mrad from the measured one and held the torso
leaning forward by about that, which put the swing foot 1.2 cm short of the placement at touchdown; measured,
docs/walking.md.) The stance toe joint and the springs are held at their measured
values, and the stance foot's pose is pinned at its measured pose (its toe, heel and a third point one
decimetre off the toe-heel line: 9 rows of rank 6). Rows: the nine outputs at their references and the nine pin
rows; Newton steps ``dz = J^+ r`` (least squares by Householder QR: J has full column rank), each component
capped at ``step_cap``, a fixed number per call, warm-started from the last call's joints. The residual (largest output error after the last step) is
reported. The joint velocity targets are ``J^+ [dh_d/dt; 0]``.

Joint PD
--------
``tau = kp (q_d - q) + kd (qd_d - qd) + tau_g`` on the nine motors ([gains], with [stance_gains] on the stance
leg), plus the torso feedback on the stance hip, ``-(kp e + kd e_dot)`` for pitch and roll (targets 0; [torso]),
plus the swing leg's inertial feedforward ``M_sw qdd_d`` on its hip pitch, knee and hip roll
(:meth:`WalkingController.swing_inertia_torques`; ``qdd_d = J^+ [d^2 h_d/dt^2; 0]``, [swing_inertia]),
and, with ``swing_reaction``, the stance hip pitch and roll minus the swing hip's (the two hips' reaction
torques on the pelvis add up); the stance toe gets 0 (passive).
``tau_g = -J_leg^T F`` with ``J_leg`` the stance foot point's Jacobian over the stance leg's motor joints
(closed-chain approximation as above) and ``F = m g (p_CoM - p_st) / (p_CoM - p_st)_z``, the ground force of
the point-mass ALIP (along the leg, vertical part m g; (3.18)): the joint torques that make the leg push the
robot's weight, ignoring the legs' own weight (documented choice: the thesis's "passivity-based" low level is
not printed). A purely vertical F pitched the torso forward whenever the CoM was ahead of the foot (measured).

ALIP state for the MPC
----------------------
``[x_c, y_c] = (R_z^T (p_CoM - p_st))_{x,y}``, ``[L_x, L_y] = (R_z^T L_st)_{x,y}`` with ``L_st`` the angular
momentum about the stance point and ``R_z`` the heading frame's.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from models.alip import AlipParams, load_alip_params
from models.errors import ParameterError
from models.swing import swing_z_coefficients

DATA_DIR = Path(__file__).resolve().parents[1] / "models" / "data"
N_OUT = 9
OUTPUT_NAMES = ("torso_pitch", "torso_roll", "stance_hip_yaw", "swing_hip_yaw", "com_height", "swing_x",
                "swing_y", "swing_z", "swing_toe_pitch")


@dataclass(frozen=True)
class WalkingConfig:
    """Every constant of the walking law of one robot (``models/data/walking_<robot>.toml`` + ALIP constants),
    one type for Cassie and Digit. Fields a robot's file does not give are ``None`` or empty (Cassie: no arms, no
    toe linkage; Digit: no torso or swing-inertia terms)."""

    robot: str
    alip: AlipParams
    legs: tuple
    joint: dict            # role -> joint suffix (hip_roll, hip_yaw, hip_pitch, knee, tarsus; foot or toe_pitch/roll)
    chain_springs: tuple
    tarsus_offset: float   # rad
    pelvis: str
    toe_actuation: str     # "direct": one toe motor is the toe joint (Cassie); "linkage": toe pitch, roll by 2 motors
    clip_torques: bool     # clip every motor torque to the robot file's limit
    foot_body: str | None  # direct: the foot body; its toe/heel contacts
    toe: str | None
    heel: str | None
    contact_radius: float
    foot_point_fraction: float  # direct: the foot point heel + f (toe - heel) (module docstring, "Foot point")
    z_cl: float
    s_cl: float
    height_blend_s: float
    height_bezier: tuple
    step_time_min: float
    step_time_max: float
    heading_gain: float           # g_psi of the heading feedback (module docstring, "Turning")
    heading_correction_max: float  # rad: largest heading correction added to one step's turn
    desired_heading_frame: bool   # the law's heading frame: the desired heading (True) or the pelvis yaw (False)
    ik_method: str         # "pinned_newton" (Cassie) or "algorithm_b1" (Digit, Appendix B.2)
    ik_iterations: int
    ik_step_cap: float
    ik_tolerance: float
    damping_multiplier: float  # rho of Table 4.3 (the kd below already include it)
    gains: dict            # leg joint suffix -> (kp, kd) in swing
    stance_gains: dict     # leg joint suffix -> (kp, kd) in stance (Table 4.3's stance K_p, the same K_d)
    stance_toes_passive: bool
    alip_force: bool       # the stance leg pushes the ALIP ground force (Cassie's gravity feedforward)
    torso_gains: dict      # "pitch", "roll" -> (kp, kd): torso feedback on the stance hip
    swing_reaction: bool   # the stance hip pitch and roll also take minus the swing hip's torque
    swing_inertia: tuple   # (hip pitch, knee, hip pitch-knee, hip roll), kg m^2: the swing leg's inertial feedforward
    pelvis_height_min: float
    tilt_max: float
    # ---- linkage toes, sole feet, arms, Algorithm B.1 (Digit)
    toe_motors: tuple = ()
    toe_rods: tuple = ()
    foot_contacts: tuple = ()      # contact suffixes of a foot; the foot point is their centre
    foot_lines: dict = field(default_factory=dict)  # leg -> {"back", "front", "right", "left"}: contact suffixes
    arms: tuple = ()
    arm_joints: tuple = ()
    hand_body: str | None = None
    hand_point: tuple = ()
    arm_gains: dict = field(default_factory=dict)   # arm joint suffix -> (kp, kd)
    arm_iterations: int = 0
    arm_tolerance: float = 0.0
    toe_iterations: int = 0
    stance_knee_torque: float = 0.0   # N m, extending the stance knee (public Digit code)
    stance_knee_sign: tuple = ()      # per leg: the sign of an extending knee torque
    mu: float | None = None           # Table 4.1
    v_x_max: float | None = None
    v_y_max: float | None = None
    turn_rate_max: float | None = None
    toe_pitch_range: tuple = ()       # the toe map's regression box (rad)
    toe_roll_range: tuple = ()
    toe_fit_points: int = 0
    standing_knee_guess: float = 0.0  # the standing start's generator (experiments/digit_standing.py)
    standing_slopes_deg: tuple = ()
    standing_mu: float | None = None

    @property
    def n_outputs(self) -> int:
        """The number of outputs (3.22): the 8 common ones plus one per toe degree of freedom (direct: the toe
        pitch; linkage: the foot's pitch and roll)."""
        return 9 if self.toe_actuation == "direct" else 10


def load_walking_config(robot: str, path: Path | None = None) -> WalkingConfig:
    """The walking configuration of ``robot`` (``models/data/walking_<robot>.toml``), read through
    :class:`models.robot_file.Table`: a missing, malformed or unknown key or table raises ``RobotFileError`` naming
    the file, the table and the key."""
    from models.robot_file import RobotFileError, Table

    path = Path(path) if path is not None else DATA_DIR / f"walking_{robot}.toml"
    src = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise RobotFileError(f"{src}: cannot read the walking configuration ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{src}: not valid TOML: {exc}") from None
    required = ("robot", "reference", "ik", "gains", "feedforward", "fall")
    optional = ("swing_inertia", "torso", "table_4_1", "toe_map", "standing")
    extra = sorted(set(doc) - set(required) - set(optional))
    if extra:
        raise RobotFileError(f"{src}: unknown table(s) {extra}; valid: {sorted(required + optional)}")
    missing = [name for name in required if name not in doc]
    if missing:
        raise RobotFileError(f"{src}: missing table(s) {['[' + m + ']' for m in missing]}")
    t = {name: Table(doc[name], f"[{name}]", src) for name in required + optional if name in doc}
    pos = lambda v: v > 0  # noqa: E731
    nonneg = lambda v: v >= 0  # noqa: E731

    def names(tb, key, n=None):
        return tuple(tb.get(key, "list", check=lambda v: all(isinstance(s, str) and s for s in v) and
                            (n is None or len(v) == n), expected=f"a list of {n or 'the'} non-empty names"))

    def choice(tb, key, options):
        return tb.get(key, "str", check=lambda v: v in options, expected=" or ".join(repr(o) for o in options))

    r = t["robot"]
    r.get("name", "str", check=lambda v: v == robot, expected=repr(robot))
    legs = names(r, "legs", 2)
    toe_actuation = choice(r, "toe_actuation", ("direct", "linkage"))
    roles = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "tarsus") + \
        (("foot",) if toe_actuation == "direct" else ("shin", "toe_pitch", "toe_roll"))
    c = dict(robot=robot, legs=legs, joint={role: r.get(role, "str") for role in roles},
             chain_springs=names(r, "chain_springs"), tarsus_offset=math.radians(r.get("tarsus_offset_deg", "number")),
             pelvis=r.get("pelvis", "str"), toe_actuation=toe_actuation, clip_torques=r.get("clip_torques", "bool"),
             contact_radius=r.get("contact_radius", "number", check=nonneg, expected="a radius >= 0 (m)"))
    if toe_actuation == "direct":
        toe, heel = r.get("toe", "str"), r.get("heel", "str")
        c.update(foot_body=r.get("foot_body", "str"), toe=toe, heel=heel,
                 foot_point_fraction=foot_point_fraction(robot, r.get("foot_point", "str"), path.name, toe, heel))
    else:
        c.update(foot_body=None, toe=None, heel=None, foot_point_fraction=0.5,
                 toe_motors=names(r, "toe_motors", 2), toe_rods=names(r, "toe_rods", 2),
                 foot_contacts=names(r, "foot_contacts"))
        lines = {leg: {} for leg in legs}
        for side in ("back", "front", "right", "left"):
            tb = Table(r.get(f"foot_{side}", "table"), f"[robot] foot_{side}", src)
            for leg in legs:
                lines[leg][side] = names(tb, leg)
                if not set(lines[leg][side]) <= set(c["foot_contacts"]):
                    raise RobotFileError(f"{src}: [robot] foot_{side}: {leg}: {list(lines[leg][side])} are not "
                                         f"all in foot_contacts {list(c['foot_contacts'])}")
            tb.finish()
        c["foot_lines"] = lines
        if "arms" in r.data:
            c.update(arms=names(r, "arms", 2), arm_joints=names(r, "arm_joints"), hand_body=r.get("hand_body", "str"),
                     hand_point=tuple(float(x) for x in r.get("hand_point", "vec3")))

    f = t["reference"]
    bez = f.get("height_bezier", "list", check=lambda v: len(v) >= 2 and all(isinstance(x, (int, float)) for x in v)
                and v[-1] != 0, expected="at least 2 numbers, the last one non-zero")
    c.update(z_cl=f.get("z_cl", "number"),
             s_cl=f.get("s_cl", "number", check=lambda v: 0.0 < v < 1.0, expected="a phase in (0, 1)"),
             height_blend_s=f.get("height_blend_s", "number"), height_bezier=tuple(x / bez[-1] for x in bez),
             step_time_min=f.get("step_time_min", "number"), step_time_max=f.get("step_time_max", "number"),
             heading_gain=f.get("heading_gain", "number"),
             heading_correction_max=f.get("heading_correction_max", "number"),
             desired_heading_frame=choice(f, "heading_frame", ("desired", "pelvis")) == "desired")

    k = t["ik"]
    method = choice(k, "method", ("pinned_newton", "algorithm_b1"))
    c.update(ik_method=method, ik_iterations=k.get("iterations", "int", check=pos, expected="an integer >= 1"),
             ik_tolerance=k.get("tolerance", "number", check=pos, expected="a tolerance > 0"),
             ik_step_cap=k.get("step_cap", "number", check=pos, expected="a step cap > 0 (rad)")
             if method == "pinned_newton" else math.inf)
    if method == "algorithm_b1":
        c.update(arm_iterations=k.get("arm_iterations", "int", check=pos, expected="an integer >= 1"),
                 arm_tolerance=k.get("arm_tolerance", "number", check=pos, expected="a tolerance > 0 (m)"),
                 toe_iterations=k.get("toe_iterations", "int", check=pos, expected="an integer >= 1"))

    g = t["gains"]
    rho = g.get("damping_multiplier", "number", check=pos, expected="rho > 0")
    leg_keys = [c["joint"][role] for role in ("hip_roll", "hip_yaw", "hip_pitch", "knee")] + \
        [c["joint"]["foot"] if toe_actuation == "direct" else "toe"]
    swing, stance, arm = {}, {}, {}
    for key in leg_keys:
        kp_sw, kp_st, kd = g.get(key, "vec3", check=lambda v: all(v >= 0),
                                 expected="[kp swing, kp stance, kd before rho], each >= 0")
        swing[key], stance[key] = (float(kp_sw), rho * float(kd)), (float(kp_st), rho * float(kd))
    for key in c.get("arm_joints", ()):
        kp, kd = g.get(key, "vec2", check=lambda v: all(v >= 0), expected="[kp, kd before rho], each >= 0")
        arm[key] = (float(kp), rho * float(kd))
    c.update(damping_multiplier=rho, gains=swing, stance_gains=stance, arm_gains=arm,
             stance_toes_passive=g.get("stance_toes_passive", "bool"))

    ff = t["feedforward"]
    c["alip_force"] = ff.get("alip_force", "bool")
    if "stance_knee" in ff.data:
        c.update(stance_knee_torque=ff.get("stance_knee", "number", check=nonneg,
                                           expected="a torque magnitude >= 0 (N m)"),
                 stance_knee_sign=tuple(float(x) for x in ff.get("stance_knee_sign", "vec2",
                                                                check=lambda v: all(abs(v) == 1),
                                                                expected="[+-1, +-1] per leg")))
    if "swing_inertia" in t:
        c["swing_inertia"] = tuple(t["swing_inertia"].get(key, "number")
                                   for key in ("hip_pitch", "knee", "hip_pitch_knee", "hip_roll"))
    else:
        c["swing_inertia"] = ()
    c["torso_gains"], c["swing_reaction"] = {}, False
    if "torso" in t:
        tb = t["torso"]
        c["torso_gains"] = {a: tuple(float(x) for x in tb.get(a, "vec2", check=lambda v: all(v >= 0),
                                                               expected="[kp, kd] >= 0"))
                            for a in ("pitch", "roll") if a in tb.data}
        c["swing_reaction"] = tb.get("swing_reaction", "bool", False)
    if "table_4_1" in t:
        w = t["table_4_1"]
        c.update(mu=w.get("mu", "number", check=pos, expected="a friction coefficient > 0"),
                 v_x_max=w.get("v_x_max", "number", check=pos, expected="a speed > 0 (m/s)"),
                 v_y_max=w.get("v_y_max", "number", check=pos, expected="a speed > 0 (m/s)"),
                 turn_rate_max=w.get("turn_rate_max", "number", check=pos, expected="a rate > 0 (rad/s)"))
    if "toe_map" in t:
        tm = t["toe_map"]
        rng = lambda key: tuple(float(x) for x in tm.get(  # noqa: E731
            key, "vec2", check=lambda v: v[0] < v[1], expected="[lower, upper] with lower < upper (rad)"))
        c.update(toe_pitch_range=rng("pitch_range"), toe_roll_range=rng("roll_range"),
                 toe_fit_points=tm.get("fit_points", "int", check=lambda v: v >= 3, expected="an integer >= 3"))
    if "standing" in t:
        st = t["standing"]
        c.update(standing_knee_guess=st.get("knee_guess", "number", check=lambda v: abs(v) < math.pi,
                                            expected="an angle (rad)"),
                 standing_slopes_deg=tuple(float(x) for x in st.get(
                     "slopes_deg", "list", check=lambda v: all(isinstance(x, (int, float)) and abs(x) < 30 for x in v),
                     expected="a list of slopes in degrees (|slope| < 30)")),
                 standing_mu=st.get("mu", "number", check=pos, expected="a friction coefficient > 0"))
    fa = t["fall"]
    c.update(pelvis_height_min=fa.get("pelvis_height_min", "number"), tilt_max=fa.get("tilt_max", "number"))
    for tb in t.values():
        tb.finish()
    return WalkingConfig(alip=load_alip_params(robot), **c)


def foot_point_fraction(robot: str, rule: str, source: str, toe: str, heel: str) -> float:
    """The fraction ``f`` of a foot's heel->toe line (sphere centres) where the law's foot point sits
    (``heel + f (toe - heel)``): ``"midpoint"`` 0.5; ``"under_joint"`` the point of the line nearest to the foot
    joint's axis in the robot file (the foot body's joint; its axis passes through the body frame origin), the
    same on both feet (module docstring, "Foot point")."""
    if rule == "midpoint":
        return 0.5
    if rule != "under_joint":
        raise ParameterError(f"{source}: [robot] foot_point: expected 'under_joint' or 'midpoint', got {rule!r}")
    from models.robot_file import read_robot_file

    data = read_robot_file(robot)
    contacts = {c.name: c for c in data.contacts}
    fractions = []
    for name, c in contacts.items():
        if not name.endswith("-" + toe):
            continue
        h = contacts.get(name[: -len(toe)] + heel)
        if h is None or h.body != c.body:
            raise ParameterError(f"{source}: [robot] foot_point: contact {name!r} has no heel "
                                 f"{name[: -len(toe)] + heel!r} on its body {c.body!r} in the robot file")
        axis = data.body(c.body).axis
        e = np.asarray(c.pos, float) - np.asarray(h.pos, float)
        # closest point of the line heel + f e to the axis line through the origin: (heel + f e) . (I - a a^T)
        # is orthogonal to e in the plane normal to a
        P = np.eye(3) - np.outer(axis, axis)
        ee = e @ P @ e
        if ee < 1e-12 * (e @ e):
            raise ParameterError(f"{source}: [robot] foot_point: the toe-heel line of {c.body!r} is parallel to "
                                 f"its joint axis; 'under_joint' needs them crossed")
        fractions.append(float(-(np.asarray(h.pos, float) @ P @ e) / ee))
    if not fractions or max(fractions) - min(fractions) > 1e-9:
        raise ParameterError(f"{source}: [robot] foot_point 'under_joint': the feet give fractions {fractions}; "
                             "expected one value for all feet")
    return fractions[0]


# --------------------------------------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------------------------------------

def quat_matrix(qt) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = qt
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_zyx(R) -> tuple[float, float, float]:
    """(yaw, pitch, roll) of ``R = R_z(yaw) R_y(pitch) R_x(roll)``."""
    return (math.atan2(R[1, 0], R[0, 0]), math.asin(max(-1.0, min(1.0, -R[2, 0]))), math.atan2(R[2, 1], R[2, 2]))


def euler_rate_rows(yaw: float, pitch: float) -> np.ndarray:
    """Rows (pitch, roll) of the map from the world angular velocity to the Z-Y-X Euler rates."""
    cz, sz, cy, sy = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    # omega = roll_dot Rz Ry e_x + pitch_dot Rz e_y + yaw_dot e_z
    M = np.array([[cz * cy, -sz, 0.0], [sz * cy, cz, 0.0], [-sy, 0.0, 1.0]])
    Mi = np.linalg.inv(M)
    return np.vstack([Mi[1], Mi[0]])


def rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of ``R_z(yaw) R_y(pitch) R_x(roll)``."""
    cz, sz = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cy, sy = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cx, sx = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return np.array([cz * cy * cx + sz * sy * sx, cz * cy * sx - sz * sy * cx, cz * sy * cx + sz * cy * sx,
                     sz * cy * cx - cz * sy * sx])


def quat_mul(a, b) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_exp(w) -> np.ndarray:
    """Unit quaternion of the rotation vector ``w``."""
    a = float(np.linalg.norm(w))
    if a < 1e-12:
        return np.array([1.0, 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]]) / math.sqrt(1.0 + 0.25 * a * a)
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * w[0], s * w[1], s * w[2]])


# --------------------------------------------------------------------------------------------------------
# References (3.23)
# --------------------------------------------------------------------------------------------------------

def least_squares(A, b) -> np.ndarray:
    """``argmin |A x - b|`` for a full-column-rank ``A`` (the IK's 18 x 15 system): Householder QR,
    ``x = R^-1 Q^T b`` (the C law does the same)."""
    Q, R = np.linalg.qr(A)
    return np.linalg.solve(R, Q.T @ b)


def bezier(coefs, tau: float) -> tuple[float, float]:
    """Value and derivative (d/dtau) of the Bezier polynomial with ``coefs`` at ``tau`` in [0, 1] (clipped)."""
    tau = min(max(tau, 0.0), 1.0)
    n = len(coefs) - 1
    val = sum(c * math.comb(n, k) * tau ** k * (1 - tau) ** (n - k) for k, c in enumerate(coefs))
    der = sum(n * (coefs[k + 1] - coefs[k]) * math.comb(n - 1, k) * tau ** k * (1 - tau) ** (n - 1 - k)
              for k in range(n))
    return val, der


def height_reference(cfg: WalkingConfig, t: float, z_init: float) -> tuple[float, float]:
    """CoM height target (3.23, row 5) and its rate: z_H, reached from ``z_init`` by the start blend."""
    T = cfg.height_blend_s
    if T <= 0.0 or t >= T:
        return cfg.alip.z_H, 0.0
    b, db = bezier(cfg.height_bezier, t / T)
    return z_init + (cfg.alip.z_H - z_init) * b, (cfg.alip.z_H - z_init) * db / T


def references(cfg: WalkingConfig, t_in_step: float, t: float, h_init, u, k_x: float, k_y: float,
               dpsi: float, psi: float, z_init: float, accelerations: bool = False):
    """``(h_d, dh_d/dt)`` of (3.23) at ``t_in_step`` (phase ``s = t_in_step / T_s`` clipped to [0, 1]); with
    ``accelerations`` also ``d^2 h_d/dt^2`` of the swing rows 6-8 (the cosine blends and the parabola; the
    others 0), for the swing leg's inertial feedforward.

    ``h_init``: the outputs at the step start; ``u``: foot placement (heading frame); ``dpsi``: turn per step;
    ``psi``: heading (for the slope along it); ``z_init``: CoM height at t = 0 (start blend, ``t`` the time since
    the walk started).
    """
    T_s = cfg.alip.T_s
    s = min(max(t_in_step / T_s, 0.0), 1.0)
    ds = 1.0 / T_s if 0.0 < t_in_step / T_s < 1.0 else 0.0
    n_out = cfg.n_outputs
    hd, dhd = np.zeros(n_out), np.zeros(n_out)
    hd[2] = (1 - s) * h_init[2] - s * 0.5 * dpsi
    dhd[2] = (-h_init[2] - 0.5 * dpsi) * ds
    hd[3] = (1 - s) * h_init[3] + s * 0.5 * dpsi
    dhd[3] = (-h_init[3] + 0.5 * dpsi) * ds
    hd[4], dhd[4] = height_reference(cfg, t, z_init)
    c, sn = math.cos(math.pi * s), math.sin(math.pi * s)
    for i, target in ((5, u[0]), (6, u[1])):
        hd[i] = 0.5 * ((1 + c) * h_init[i] + (1 - c) * target)
        dhd[i] = 0.5 * math.pi * sn * (target - h_init[i]) * ds
    cp, sp = math.cos(psi), math.sin(psi)
    D = k_x * (cp * u[0] - sp * u[1]) + k_y * (sp * u[0] + cp * u[1])  # ground height at u (u: heading frame)
    b1, b2, b3 = swing_z_coefficients(h_init[7], D, cfg.z_cl, cfg.s_cl)
    hd[7] = b1 * s * s + b2 * s + b3
    dhd[7] = (2 * b1 * s + b2) * ds
    hd[8] = math.atan(k_x * math.cos(psi) + k_y * math.sin(psi))
    if n_out > 9:  # the foot's roll on the slope across the heading (linkage toes)
        hd[9] = math.atan(-k_x * math.sin(psi) + k_y * math.cos(psi))
    if not accelerations:
        return hd, dhd
    ddhd = np.zeros(n_out)
    for i, target in ((5, u[0]), (6, u[1])):
        ddhd[i] = 0.5 * math.pi * math.pi * c * (target - h_init[i]) * ds * ds
    ddhd[7] = 2 * b1 * ds * ds
    return hd, dhd, ddhd


# --------------------------------------------------------------------------------------------------------
# Kinematics: generated from the robot file (models/kinematics.py), evaluated numerically here, C in the FMU
# --------------------------------------------------------------------------------------------------------

def pin_point(toe_pos) -> np.ndarray:
    """The third pin point of a stance foot: 0.1 m from the toe sphere centre along the foot frame's z axis (off
    the toe-heel line, so that toe, heel and this point fix the foot's pose)."""
    return np.asarray(toe_pos, float) + np.array([0.0, 0.0, 0.1])


class WalkingKinematics:
    """The kinematics the walking law needs, as CasADi functions of the robot file (``models.kinematics``):
    ``points`` (name -> (body, point)): positions and Jacobians (3 x nu); the CoM and its Jacobian; the angular
    momentum about a point. :meth:`functions` are the ones generated to C for the FMU."""

    def __init__(self, robot: str, points: dict):
        from models.kinematics import Kinematics
        import casadi as ca

        k = Kinematics(robot)
        self.k, self.nu, self.points = k, k.nu, dict(points)
        self.index = {(b, tuple(np.round(np.asarray(p, float), 12))): n for n, (b, p) in self.points.items()}
        out = {}
        for n, (b, p) in self.points.items():
            out[f"p_{n}"] = k.position(b, p)
            out[f"J_{n}"] = k.point_jacobian(b, p)
        out["com"], out["J_com"] = k.com(), k.com_jacobian()
        out["R_pelvis"] = k.rotation(k.body_names[0])
        self.f_kin = k.function("walking_kinematics", out)
        about = ca.SX.sym("about", 3)
        self.f_L = k.function("walking_angular_momentum", {"L": k.angular_momentum(about)},
                              {"q": k.q, "u": k.u, "about": about})
        self._q, self._val = None, None

    def functions(self):
        return [self.f_kin, self.f_L]

    def _eval(self, q) -> dict:
        q = np.asarray(q, float)
        if self._q is None or not np.array_equal(q, self._q):
            self._val = {k: np.array(v) for k, v in self.f_kin(q=q).items()}
            self._q = q.copy()
        return self._val

    def _name(self, body, point) -> str:
        key = (body, tuple(np.round(np.asarray(point, float), 12)))
        if key not in self.index:
            raise KeyError(f"WalkingKinematics: point {point} of body '{body}' was not generated; points: "
                           f"{sorted(self.points)}")
        return self.index[key]

    def position(self, body: str, point, q) -> np.ndarray:
        return self._eval(q)[f"p_{self._name(body, point)}"].ravel()

    def point_jacobian(self, body: str, point, q) -> np.ndarray:
        return self._eval(q)[f"J_{self._name(body, point)}"]

    def com(self, q) -> np.ndarray:
        return self._eval(q)["com"].ravel()

    def com_jacobian(self, q, columns=None) -> np.ndarray:
        J = self._eval(q)["J_com"]
        return J if columns is None else J @ columns

    def angular_momentum(self, about, q, u) -> np.ndarray:
        return np.array(self.f_L(q=np.asarray(q, float), u=np.asarray(u, float),
                                 about=np.asarray(about, float))["L"]).ravel()


def walking_points(robot_data, cfg) -> dict:
    """The points the law evaluates: every foot's toe and heel contact sphere centres and the pin point (direct
    toe), or every foot's sole contacts (linkage toes)."""
    pts = {}
    contacts = {c.name: c for c in robot_data.contacts}
    if cfg.toe_actuation == "linkage":
        for leg in cfg.legs:
            for role in cfg.foot_contacts:
                name = f"{leg}-{role}"
                if name not in contacts:
                    raise ParameterError(f"walking_{cfg.robot}.toml: contact '{name}' is not in the robot file; "
                                         f"contacts: {sorted(contacts)}")
                pts[name] = (contacts[name].body, np.asarray(contacts[name].pos, float))
        return pts
    for leg in cfg.legs:
        for role in (cfg.toe, cfg.heel):
            name = f"{leg}-{role}"
            if name not in contacts:
                raise ParameterError(f"walking_{cfg.robot}.toml: contact '{name}' is not in the robot file; contacts: "
                                     f"{sorted(contacts)}")
            pts[name] = (contacts[name].body, np.asarray(contacts[name].pos, float))
        toe = contacts[f"{leg}-{cfg.toe}"]
        pts[f"{leg}-pin"] = (toe.body, pin_point(toe.pos))
    return pts


# --------------------------------------------------------------------------------------------------------
# The controller
# --------------------------------------------------------------------------------------------------------

@dataclass
class WalkingOutput:
    tau: np.ndarray              # motor torques, in the order of ``motor_joints``
    stance: int
    t_in_step: float
    alip: np.ndarray             # x_c, y_c, L_x, L_y (heading frame, about the stance point)
    errors: np.ndarray           # h - h_d of (3.22) at the measured state
    ik_residual: float           # largest |h(q_d) - h_d| (and pin rows) after the IK's last step
    step_ended: bool             # this call started a new step
    step_end_by_guard: bool      # ... because the maximum duration passed (no touchdown seen)
    h: np.ndarray = field(default_factory=lambda: np.zeros(N_OUT))
    h_d: np.ndarray = field(default_factory=lambda: np.zeros(N_OUT))
    ik_converged: bool = True    # the IK met its tolerance (Algorithm B.1: every task error <= tolerance)


class WalkingController:
    """The walking law (module docstring) for a robot with coordinate and speed names as the plant's."""

    def __init__(self, cfg: WalkingConfig, kin, coordinate_names, speed_names, total_mass: float):
        self.cfg, self.kin = cfg, kin
        self.qn, self.un = list(coordinate_names), list(speed_names)
        self.nu = len(self.un)
        self.mass = float(total_mass)
        J = cfg.joint
        self.iq = {n: self.qn.index(n) for n in self.qn}
        self.iu = {n: self.un.index(n) for n in self.un}
        if cfg.toe_actuation == "direct":
            self.motor_roles = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "foot")
            self.motor_joints = [f"{leg}-{J[r]}" for leg in cfg.legs for r in self.motor_roles]
            self.kp = np.array([cfg.gains[J[r]][0] for _ in cfg.legs for r in self.motor_roles])
            self.kd = np.array([cfg.gains[J[r]][1] for _ in cfg.legs for r in self.motor_roles])
        else:
            self._init_linkage()
        self.iquat, self.ipos, self.iw = self.qn.index("qw"), self.qn.index("x"), self.un.index("wx")
        self.stance, self.t_start, self.t0 = 1, 0.0, 0.0
        self.q_d = None
        self.steps, self.guard_steps = 0, 0
        self.u_fp = np.zeros(2)
        self.yaw_sign = 1.0  # set from the kinematics by :meth:`set_contact_points` (:meth:`hip_yaw_sign`)

    def gains(self, sigma: int) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) over the motors in stance ``sigma``: the swing gains, the stance gains on the stance leg."""
        if self.cfg.toe_actuation == "linkage":
            return self._gains_linkage(sigma)
        kp, kd = self.kp.copy(), self.kd.copy()
        st = self.leg(sigma)
        for suffix, (p_, d_) in self.cfg.stance_gains.items():
            k = self.motor_joints.index(f"{st}-{suffix}")
            kp[k], kd[k] = p_, d_
        return kp, kd

    # ---------------------------------------------------------------- names and points
    def leg(self, sigma: int) -> str:
        return self.cfg.legs[0] if sigma > 0 else self.cfg.legs[1]

    def jname(self, leg: str, role: str) -> str:
        return f"{leg}-{self.cfg.joint[role]}"

    def contact_names(self, sigma: int) -> tuple:
        leg = self.leg(sigma)
        if self.cfg.toe_actuation == "linkage":
            return tuple(f"{leg}-{c}" for c in self.cfg.foot_contacts)
        return f"{leg}-{self.cfg.toe}", f"{leg}-{self.cfg.heel}"

    def set_contact_points(self, points: dict) -> None:
        """Contact point positions in their foot bodies: ``{name: (body, pos)}`` (from the robot file)."""
        self.points = points
        self.yaw_sign = self.hip_yaw_sign()

    def foot_yaw(self, q, sigma: int) -> float:
        """The yaw (world) of the foot of ``sigma``: of its heel->toe line (direct toe) or back->front line."""
        if self.cfg.toe_actuation == "linkage":
            d = self.sole_centre(self.foot_line_names(sigma, "front"), q) - \
                self.sole_centre(self.foot_line_names(sigma, "back"), q)
        else:
            toe, heel = self.foot_points(sigma, q)
            d = toe - heel
        return math.atan2(d[1], d[0])

    def hip_yaw_sign(self) -> float:
        """+1 when a positive hip yaw joint angle turns the foot to the left relative to the pelvis (Cassie), -1
        when to the right (Digit's hip yaw axes point down): the sign of d(foot yaw)/d(q_hip_yaw) at the robot
        file's reference pose, the same for both legs (else ParameterError). The hip-yaw references of (3.23) are
        written for +1 (the stance hip to -dpsi/2 turns the pelvis by +dpsi/2 over the stance foot); with -1 the
        law turns them by ``-dpsi``."""
        q = np.zeros(len(self.qn))
        for i, n in enumerate(self.qn):
            if n == "qw" or n.endswith(":qw"):
                q[i] = 1.0
        signs = []
        for sigma in (1, -1):
            q1 = q.copy()
            q1[self.iq[self.jname(self.leg(sigma), "hip_yaw")]] += 1e-3
            d = self.foot_yaw(q1, sigma) - self.foot_yaw(q, sigma)
            signs.append(1.0 if d > 0 else -1.0)
        if signs[0] != signs[1]:
            raise ParameterError(f"walking_{self.cfg.robot}.toml: the hip yaw joints turn the feet in opposite senses "
                                 f"({signs}); the law expects mirrored legs with the same sense")
        return signs[0]

    def foot_points(self, sigma: int, q):
        """(toe, heel) sphere centres of the foot of ``sigma`` (world)."""
        return tuple(self.kin.position(*self.points[c], q) for c in self.contact_names(sigma))

    def foot_point(self, toe, heel):
        """The foot point ``heel + f (toe - heel)`` of a foot's toe and heel (positions or Jacobians: the point is
        fixed in the foot, so its Jacobian is the same combination)."""
        f = self.cfg.foot_point_fraction
        return f * toe + (1.0 - f) * heel

    def stance_point(self, q, sigma: int, k_x: float, k_y: float) -> np.ndarray:
        """The stance foot point moved one radius onto the ground (the ALIP pivot)."""
        if self.cfg.toe_actuation == "linkage":
            return self.sole_centre(self.contact_names(sigma), q)
        toe, heel = self.foot_points(sigma, q)
        n = np.array([-k_x, -k_y, 1.0]) / math.sqrt(1 + k_x * k_x + k_y * k_y)
        return self.foot_point(toe, heel) - self.cfg.contact_radius * n

    def heading(self, q) -> float:
        return euler_zyx(quat_matrix(q[self.iquat:self.iquat + 4]))[0]

    # ---------------------------------------------------------------- free columns of the IK
    def _columns(self, sigma: int) -> tuple[np.ndarray, list[str]]:
        """The nu x 15 map from the IK unknowns to plant speeds: base (6), stance hip roll/yaw/pitch/knee, swing
        hip roll/yaw/pitch/knee/toe; a knee column moves the tarsus by minus the same (closed-chain rule)."""
        st, sw = self.leg(sigma), self.leg(-sigma)
        names = [self.jname(st, r) for r in ("hip_roll", "hip_yaw", "hip_pitch", "knee")] + \
                [self.jname(sw, r) for r in self.motor_roles]
        S = np.zeros((self.nu, 6 + len(names)))
        for k in range(6):
            S[self.iw + k, k] = 1.0
        for k, n in enumerate(names):
            S[self.iu[n], 6 + k] = 1.0
            if n.endswith("-" + self.cfg.joint["knee"]):
                S[self.iu[n.replace(self.cfg.joint["knee"], self.cfg.joint["tarsus"])], 6 + k] = -1.0
        return S, names

    def _apply(self, q, dz, names) -> np.ndarray:
        q = q.copy()
        i = self.iquat
        qt = quat_mul(quat_exp(dz[0:3]), q[i:i + 4])
        q[i:i + 4] = qt / np.linalg.norm(qt)
        q[self.ipos:self.ipos + 3] += dz[3:6]
        for k, n in enumerate(names):
            q[self.iq[n]] += dz[6 + k]
            if n.endswith("-" + self.cfg.joint["knee"]):
                q[self.iq[n.replace(self.cfg.joint["knee"], self.cfg.joint["tarsus"])]] -= dz[6 + k]
        return q

    def chain_from_measured(self, q, q_meas) -> np.ndarray:
        """Set each tarsus of ``q`` by the closed chain's slope from the measured state:
        ``q_tarsus = q_tarsus,meas - (q_knee - q_knee,meas)`` (module docstring, "Inverse kinematics")."""
        q = q.copy()
        for leg in self.cfg.legs:
            t, k = self.iq[self.jname(leg, "tarsus")], self.iq[self.jname(leg, "knee")]
            q[t] = q_meas[t] - (q[k] - q_meas[k])
        return q

    def enforce_chain(self, q) -> np.ndarray:
        """Set each tarsus by the closed-chain rule's absolute form from its knee and the measured springs (the
        public rule; the IK uses :meth:`chain_from_measured`)."""
        q = q.copy()
        for leg in self.cfg.legs:
            springs = sum(q[self.iq[f"{leg}-{s}"]] for s in self.cfg.chain_springs)
            q[self.iq[self.jname(leg, "tarsus")]] = -q[self.iq[self.jname(leg, "knee")]] - springs + \
                self.cfg.tarsus_offset
        return q

    # ---------------------------------------------------------------- outputs (3.22) and their Jacobian
    def outputs(self, q, sigma: int, k_x: float, k_y: float, psi: float, S=None):
        """h(q) (9) and, with the column map ``S``, its Jacobian (9 x S.shape[1]); linkage toes:
        :meth:`outputs_sole` (10)."""
        if self.cfg.toe_actuation == "linkage":
            return self.outputs_sole(q, sigma, k_x, k_y, psi, S)
        R = quat_matrix(q[self.iquat:self.iquat + 4])
        yaw, pitch, roll = euler_zyx(R)
        Rh = rot_z(psi).T
        st, sw = self.leg(sigma), self.leg(-sigma)
        c_st, c_sw = self.contact_names(sigma), self.contact_names(-sigma)
        p_st = self.stance_point(q, sigma, k_x, k_y)
        toe_sw, heel_sw = (self.kin.position(*self.points[c], q) for c in c_sw)
        p_sw = self.foot_point(toe_sw, heel_sw)
        p_st_c = p_st + self.cfg.contact_radius * np.array([-k_x, -k_y, 1.0]) / math.sqrt(1 + k_x**2 + k_y**2)
        com = self.kin.com(q)
        rel = com - p_st
        d = Rh @ (toe_sw - heel_sw)
        h = np.array([pitch, roll, q[self.iq[self.jname(st, "hip_yaw")]], q[self.iq[self.jname(sw, "hip_yaw")]],
                      rel[2] - k_x * rel[0] - k_y * rel[1], *(Rh @ (p_sw - p_st_c)),
                      math.atan2(d[2], d[0])])
        if S is None:
            return h, None
        J = np.zeros((N_OUT, S.shape[1]))
        er = euler_rate_rows(yaw, pitch)
        J[0:2] = er @ S[self.iw:self.iw + 3]
        J[2] = S[self.iu[self.jname(st, "hip_yaw")]]
        J[3] = S[self.iu[self.jname(sw, "hip_yaw")]]
        Jst = self.foot_point(*(self.kin.point_jacobian(*self.points[c], q) for c in c_st)) @ S
        Jtoe, Jheel = (self.kin.point_jacobian(*self.points[c], q) @ S for c in c_sw)
        Jcom = self.kin.com_jacobian(q, S)
        J[4] = np.array([-k_x, -k_y, 1.0]) @ (Jcom - Jst)
        J[5:8] = Rh @ (self.foot_point(Jtoe, Jheel) - Jst)
        dd = Rh @ (Jtoe - Jheel)
        # pitch = atan2(d_z, d_x), d the heel->toe line in the heading frame: d pitch = (d_x dd_z - d_z dd_x)/(d_x^2 + d_z^2)
        J[8] = (d[0] * dd[2] - d[2] * dd[0]) / (d[0] * d[0] + d[2] * d[2])
        return h, J

    def _pins(self, q, sigma, S=None):
        """Stance foot pin rows: toe, heel and a point 0.1 m along the foot's z axis (positions, world)."""
        body, toe = self.points[self.contact_names(sigma)[0]]
        _, heel = self.points[self.contact_names(sigma)[1]]
        pts = [toe, heel, pin_point(toe)]
        pos = np.concatenate([self.kin.position(body, pt, q) for pt in pts])
        if S is None:
            return pos, None
        return pos, np.vstack([self.kin.point_jacobian(body, pt, q) @ S for pt in pts])

    # ---------------------------------------------------------------- IK
    def inverse_kinematics(self, q_meas, q_warm, hd, dhd, sigma, k_x, k_y, psi, ddhd=None):
        """(q_d, qd_d over the motors, residual). Newton with pseudo-inverse, capped steps, fixed iterations.
        ``ddhd``: the references' accelerations; their joint image ``J^+ [d^2 h_d/dt^2; 0]`` (the velocity-product
        term of the output acceleration left out) is kept in ``self.qdd_d``."""
        S, names = self._columns(sigma)
        q = q_meas.copy()
        st = self.leg(sigma)
        if q_warm is not None:  # warm start: the previous motor targets (not the stance toe)
            for n in names:
                if n != self.jname(st, "foot"):
                    q[self.iq[n]] = q_warm[self.iq[n]]
        q = self.chain_from_measured(q, q_meas)
        pin_target, _ = self._pins(q_meas, sigma)
        cap = self.cfg.ik_step_cap
        for _ in range(self.cfg.ik_iterations):
            h, Jh = self.outputs(q, sigma, k_x, k_y, psi, S)
            pins, Jp = self._pins(q, sigma, S)
            r = np.concatenate([hd - h, pin_target - pins])
            J = np.vstack([Jh, Jp])
            dz = least_squares(J, r)
            dz = np.clip(dz, -cap, cap)
            q = self._apply(q, dz, names)
        h, Jh = self.outputs(q, sigma, k_x, k_y, psi, S)
        pins, Jp = self._pins(q, sigma, S)
        res = float(max(np.max(np.abs(hd - h)), np.max(np.abs(pin_target - pins))))
        J = np.vstack([Jh, Jp])
        rhs = np.zeros((J.shape[0], 4))
        rhs[:N_OUT, 0] = dhd
        rhs[0, 1] = rhs[1, 2] = 1.0
        if ddhd is not None:
            rhs[:N_OUT, 3] = ddhd
        sol = least_squares(J, rhs)
        qd = S @ sol[:, 0]
        self.qdd_d = S @ sol[:, 3]
        self.torso_sensitivity = (S @ sol[:, 1], S @ sol[:, 2])  # joint motion per unit torso pitch, roll
        return q, qd, res

    # ---------------------------------------------------------------- linkage toes, sole feet, arms (Digit)
    def _init_linkage(self) -> None:
        """Motors, gains, torque limits, IK and toe map of a robot with linkage toes (Digit): the motors in the
        robot file's actuator order (the plant's), each given its role's gains; Algorithm B.1 (``LegIK``), the
        arms' IK (``ArmIK``) and the toe map (``ToeLinkage``) on the law's own kinematics."""
        from controllers.digit_ik import ArmIK, LegIK
        from models.toe_linkage import ToeLinkage

        cfg, k = self.cfg, self.kin.k
        J = cfg.joint
        self.motor_joints = [a.joint for a in k.data.actuators]
        self.torque_limit = np.array([a.torque_limit if a.torque_limit else np.inf for a in k.data.actuators])
        role_of = {}
        for leg in cfg.legs:
            for r in ("hip_roll", "hip_yaw", "hip_pitch", "knee"):
                role_of[f"{leg}-{J[r]}"] = ("leg", J[r])
            for m in cfg.toe_motors:
                role_of[f"{leg}-{m}"] = ("leg", "toe")
        for arm in cfg.arms:
            for j in cfg.arm_joints:
                role_of[f"{arm}-{j}"] = ("arm", j)
        unknown = [n for n in self.motor_joints if n not in role_of]
        if unknown:
            raise ParameterError(f"walking_{cfg.robot}.toml: the robot file's motors {unknown} have no role in the "
                                 "walking law ([robot] joints, toe_motors, arm_joints)")
        self.motor_role = [role_of[n] for n in self.motor_joints]
        self.motor_leg = [next((leg for leg in cfg.legs if n.startswith(leg + "-")), None) for n in self.motor_joints]
        self.leg_ik = LegIK(k, cfg)
        self.arm_ik = ArmIK(k, cfg) if cfg.arms else None
        self.toe_map = ToeLinkage(k, legs=cfg.legs, tarsus=J["tarsus"], pitch=J["toe_pitch"], roll=J["toe_roll"],
                                  motors=cfg.toe_motors, rods=cfg.toe_rods)
        self.hand_targets = None

    def _gains_linkage(self, sigma: int) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) over the motors: Table 4.3's stance gains on the stance leg, its swing gains on the other,
        the arm gains on the arms."""
        st = self.leg(sigma)
        kp, kd = np.zeros(len(self.motor_joints)), np.zeros(len(self.motor_joints))
        for i, ((kind, key), leg) in enumerate(zip(self.motor_role, self.motor_leg)):
            if kind == "arm":
                kp[i], kd[i] = self.cfg.arm_gains[key]
            else:
                kp[i], kd[i] = (self.cfg.stance_gains if leg == st else self.cfg.gains)[key]
        return kp, kd

    def sole_centre(self, names, q, jacobian: bool = False):
        """The centre of the contact points ``names`` (world) or, with ``jacobian``, its Jacobian (3 x nu)."""
        f = self.kin.point_jacobian if jacobian else self.kin.position
        return sum(f(*self.points[c], q) for c in names) / len(names)

    def foot_line_names(self, sigma: int, side: str) -> list:
        leg = self.leg(sigma)
        return [f"{leg}-{c}" for c in self.cfg.foot_lines[leg][side]]

    def outputs_sole(self, q, sigma: int, k_x: float, k_y: float, psi: float, S=None):
        """h(q) (10) of a sole foot: rows 1-8 as :meth:`outputs` with the foot point the centre of the sole
        contacts; 9. the swing foot's pitch, the angle of its back->front line above the horizontal along the
        heading, 10. its roll, the angle of its right->left line above the horizontal across the heading. With
        the column map ``S`` also the Jacobian (10 x S.shape[1])."""
        R = quat_matrix(q[self.iquat:self.iquat + 4])
        yaw, pitch, roll = euler_zyx(R)
        Rh = rot_z(psi).T
        st, sw = self.leg(sigma), self.leg(-sigma)
        p_st = self.sole_centre(self.contact_names(sigma), q)
        p_sw = self.sole_centre(self.contact_names(-sigma), q)
        rel = self.kin.com(q) - p_st
        lines = {s: self.sole_centre(self.foot_line_names(-sigma, s), q) for s in ("back", "front", "right", "left")}
        d, e = Rh @ (lines["front"] - lines["back"]), Rh @ (lines["left"] - lines["right"])
        h = np.array([pitch, roll, q[self.iq[self.jname(st, "hip_yaw")]], q[self.iq[self.jname(sw, "hip_yaw")]],
                      rel[2] - k_x * rel[0] - k_y * rel[1], *(Rh @ (p_sw - p_st)),
                      math.atan2(d[2], d[0]), math.atan2(e[2], e[1])])
        if S is None:
            return h, None
        J = np.zeros((10, S.shape[1]))
        J[0:2] = euler_rate_rows(yaw, pitch) @ S[self.iw:self.iw + 3]
        J[2] = S[self.iu[self.jname(st, "hip_yaw")]]
        J[3] = S[self.iu[self.jname(sw, "hip_yaw")]]
        Jst = self.sole_centre(self.contact_names(sigma), q, True) @ S
        Jsw = self.sole_centre(self.contact_names(-sigma), q, True) @ S
        J[4] = np.array([-k_x, -k_y, 1.0]) @ (self.kin.com_jacobian(q, S) - Jst)
        J[5:8] = Rh @ (Jsw - Jst)
        Jl = {s: Rh @ (self.sole_centre(self.foot_line_names(-sigma, s), q, True) @ S)
              for s in ("back", "front", "right", "left")}
        dd, de = Jl["front"] - Jl["back"], Jl["left"] - Jl["right"]
        # angle = atan2(v_z, v_a): d angle = (v_a dv_z - v_z dv_a) / (v_a^2 + v_z^2)
        J[8] = (d[0] * dd[2] - d[2] * dd[0]) / (d[0] * d[0] + d[2] * d[2])
        J[9] = (e[1] * de[2] - e[2] * de[1]) / (e[1] * e[1] + e[2] * e[2])
        return h, J

    def _joint_columns(self, names) -> np.ndarray:
        """nu x len(names): unit columns of the named joints."""
        S = np.zeros((self.nu, len(names)))
        for k, n in enumerate(names):
            S[self.iu[n], k] = 1.0
        return S

    def inverse_kinematics_b1(self, q_meas, u_meas, hd, dhd, sigma, k_x, k_y, psi):
        """Digit's IK (thesis Appendix B.2, Sect. 4.4): ``(q_d, qd_d (over the speeds), residual, converged)``.

        1. Direct joint tasks: the pelvis orientation set to the torso targets (outputs 1, 2, the measured yaw),
           the hip yaws to outputs 3, 4 (joint values already).
        2. Algorithm B.1 (``LegIK``, world frame) at that orientation for the CoM-from-foot tasks: from the stance
           foot, the measured horizontal CoM offset with the height of output 5 above the inclined ground; from
           the swing foot, that minus the swing target of outputs 6-8 (heading frame turned to world). Task rates:
           the measured horizontal CoM velocity relative to the stance foot, the height rate of output 5, and
           minus the swing target's rate.
        3. The swing toe pitch and roll: one Newton step on outputs 9, 10 over the two toe joints after each B.1
           solve, at most ``[ik] toe_iterations`` rounds (the toe moves the sole centre, so the two alternate),
           kept in the toe map's box. The stance toe is held (passive). Rates: the hip yaws' from their
           references; B.1's six joints and the two toe joints together from the task rates and the rates of
           outputs 9, 10, less the hip yaws' share (one 8 x 8 solve).
        4. The arms: ``ArmIK`` to the hand positions of the walk's start (torso frame), rates 0.
        The residual is the largest error of outputs 5-10 (m, rad) and of the arms' tasks; converged when B.1 and
        the arms met their tolerances and the residual is at most ``[ik] tolerance``."""
        cfg = self.cfg
        q = np.array(q_meas, float)
        yaw = euler_zyx(quat_matrix(q[self.iquat:self.iquat + 4]))[0]
        q[self.iquat:self.iquat + 4] = quat_zyx(yaw, hd[0], hd[1])
        st, sw = self.leg(sigma), self.leg(-sigma)
        q[self.iq[self.jname(st, "hip_yaw")]], q[self.iq[self.jname(sw, "hip_yaw")]] = hd[2], hd[3]
        # (B.1) tasks: the CoM from each foot (world)
        p_st = self.sole_centre(self.contact_names(sigma), q_meas)
        rel = self.kin.com(q_meas) - p_st
        v_rel = (self.kin.com_jacobian(q_meas) - self.sole_centre(self.contact_names(sigma), q_meas, True)) @ u_meas
        Rw = rot_z(psi)
        x_st = np.array([rel[0], rel[1], hd[4] + k_x * rel[0] + k_y * rel[1]])
        xd_st = np.array([v_rel[0], v_rel[1], dhd[4] + k_x * v_rel[0] + k_y * v_rel[1]])
        x_sw, xd_sw = x_st - Rw @ hd[5:8], xd_st - Rw @ dhd[5:8]
        left_stance = sigma > 0
        x_des = np.concatenate([x_st, x_sw] if left_stance else [x_sw, x_st])
        xd_des = np.concatenate([xd_st, xd_sw] if left_stance else [xd_sw, xd_st])
        toes = [self.jname(sw, "toe_pitch"), self.jname(sw, "toe_roll")]
        St = self._joint_columns(toes)
        box = (cfg.toe_pitch_range, cfg.toe_roll_range)
        rows = slice(4, 10)
        for _ in range(cfg.toe_iterations):
            # B.1 on the legs; then one Newton step of the swing toe on outputs 9, 10 (its pitch and roll move the
            # sole centre, so the two alternate)
            legs = self.leg_ik.solve(q, x_des)
            q = legs.q
            h, Jt = self.outputs_sole(q, sigma, k_x, k_y, psi, St)
            step = np.linalg.solve(Jt[8:10], hd[8:10] - h[8:10])
            for j, n in enumerate(toes):  # kept in the toe map's box (walking_digit.toml [toe_map])
                q[self.iq[n]] = min(max(q[self.iq[n]] + step[j], box[j][0]), box[j][1])
            h, _ = self.outputs_sole(q, sigma, k_x, k_y, psi)
            if np.max(np.abs(hd[rows] - h[rows])) <= cfg.ik_tolerance:
                break
        h, Jfull = self.outputs_sole(q, sigma, k_x, k_y, psi, np.eye(self.nu))
        res = float(np.max(np.abs(hd[rows] - h[rows])))
        # rates: the hip yaws' (direct), then the six B.1 joints' and the swing toe's together from the B.1 task
        # rates and the foot orientation rates less the yaws' share (the square 8 x 8 system of (B.4) and rows 9, 10)
        qd = np.zeros(self.nu)
        qd[self.iu[self.jname(st, "hip_yaw")]], qd[self.iu[self.jname(sw, "hip_yaw")]] = dhd[2], dhd[3]
        J_task = np.vstack([self.kin.com_jacobian(q) - self.sole_centre(self.contact_names(s), q, True)
                            for s in (1, -1)])  # left, then right (LegIK's order)
        C = np.hstack([self.leg_ik.S, St])
        A = np.vstack([J_task @ C, Jfull[8:10] @ C])
        b = np.concatenate([xd_des - J_task @ qd, dhd[8:10] - Jfull[8:10] @ qd])
        qd += C @ np.linalg.solve(A, b)
        ok = legs.converged and res <= cfg.ik_tolerance
        if self.arm_ik is not None:
            if self.hand_targets is None:
                self.hand_targets = self.arm_ik.task(q_meas)[0]
            arms = self.arm_ik.solve(q, self.hand_targets)
            q = arms.q
            res, ok = max(res, arms.residual), ok and arms.converged
        self.leg_ik_result = legs
        return q, qd, res, ok

    # ---------------------------------------------------------------- ALIP state
    def solve_ik(self, q_meas, u_meas, hd, dhd, ddhd, sigma, k_x, k_y, psi):
        """The IK the configuration names (``[ik] method``): ``(q_d, qd_d (over the speeds), residual,
        converged)``: Cassie's pinned-foot Newton (:meth:`inverse_kinematics`, warm-started from the last call) or
        Algorithm B.1 with the direct joint tasks and the arms (:meth:`inverse_kinematics_b1`)."""
        if self.cfg.ik_method == "algorithm_b1":
            return self.inverse_kinematics_b1(q_meas, u_meas, hd, dhd, sigma, k_x, k_y, psi)
        q_d, qd_d, res = self.inverse_kinematics(q_meas, self.q_d, hd, dhd, sigma, k_x, k_y, psi, ddhd)
        return q_d, qd_d, res, res <= self.cfg.ik_tolerance

    def alip_state(self, q, u, sigma, k_x, k_y, psi=None) -> np.ndarray:
        """``[x_c, y_c, L_x, L_y]`` about the stance point in the heading frame of yaw ``psi`` (default: the
        pelvis yaw of ``q``)."""
        p_st = self.stance_point(q, sigma, k_x, k_y)
        Rh = rot_z(self.heading(q) if psi is None else psi).T
        rel = Rh @ (self.kin.com(q) - p_st)
        L = Rh @ self.kin.angular_momentum(p_st, q, u)
        return np.array([rel[0], rel[1], L[0], L[1]])

    # ---------------------------------------------------------------- gravity feedforward
    def gravity_torques(self, q, sigma, k_x, k_y) -> np.ndarray:
        """Stance leg motor torques that push the ALIP's ground force through the stance foot point: the force
        along the line from the stance point to the CoM with vertical part m g (the point-mass force of (3.18)),
        ``tau = -J_leg^T F`` (module docstring)."""
        st = self.leg(sigma)
        tau = np.zeros(len(self.motor_joints))
        if self.cfg.toe_actuation == "linkage":
            Jst = self.sole_centre(self.contact_names(sigma), q, True)
        else:
            Jst = self.foot_point(*(self.kin.point_jacobian(*self.points[c], q) for c in self.contact_names(sigma)))
        rel = self.kin.com(q) - self.stance_point(q, sigma, k_x, k_y)
        F = self.mass * self.cfg.alip.g * rel / rel[2]
        for r in ("hip_roll", "hip_yaw", "hip_pitch", "knee"):
            n = self.jname(st, r)
            col = Jst[:, self.iu[n]].copy()
            if r == "knee":
                col -= Jst[:, self.iu[self.jname(st, "tarsus")]]
            tau[self.motor_joints.index(n)] = -col @ F
        return tau

    def swing_inertia_torques(self, sigma) -> np.ndarray:
        """The swing leg's inertial feedforward ``M_sw qdd_d`` on its hip pitch and knee (the 2 x 2 sagittal block
        of the joint-space inertia, with the knee's tarsus coupling) and hip roll (its diagonal entry), constants of
        the data file at the standing pose; ``qdd_d`` the IK's joint image of the references' accelerations. The
        joint PD alone, fed the reference velocity only, let the swing hip pitch overshoot its target by 0.05 rad
        at touchdown at 0.5 m/s (the cosine blend's deceleration, docs/walking.md)."""
        i_hp, i_kn, i_hk, i_hr = self.cfg.swing_inertia
        sw = self.leg(-sigma)
        a_hp, a_kn, a_hr = (self.qdd_d[self.iu[self.jname(sw, r)]] for r in ("hip_pitch", "knee", "hip_roll"))
        tau = np.zeros(len(self.motor_joints))
        tau[self.motor_joints.index(self.jname(sw, "hip_pitch"))] = i_hp * a_hp + i_hk * a_kn
        tau[self.motor_joints.index(self.jname(sw, "knee"))] = i_hk * a_hp + i_kn * a_kn
        tau[self.motor_joints.index(self.jname(sw, "hip_roll"))] = i_hr * a_hr
        return tau

    def torso_torques(self, q, u, sigma, psi) -> np.ndarray:
        """Torso feedback on the stance hip: ``-(kp e + kd e_dot)`` for pitch and roll (targets 0), on the stance
        hip joint that moves the torso (its sign from the IK's sensitivity dq/d(pitch), dq/d(roll) with the stance
        foot pinned)."""
        tau = np.zeros(len(self.motor_joints))
        if not self.cfg.torso_gains:
            return tau
        R = quat_matrix(q[self.iquat:self.iquat + 4])
        yaw, pitch, roll = euler_zyx(R)
        rates = euler_rate_rows(yaw, pitch) @ u[self.iw:self.iw + 3]
        st = self.leg(sigma)
        for k, (name, angle, joint) in enumerate((("pitch", pitch, "hip_pitch"), ("roll", roll, "hip_roll"))):
            if name not in self.cfg.torso_gains:
                continue
            kp, kd = self.cfg.torso_gains[name]
            n = self.jname(st, joint)
            c = self.torso_sensitivity[k][self.iu[n]]
            tau[self.motor_joints.index(n)] += -math.copysign(1.0, c) * (kp * angle + kd * rates[k])
        return tau

    # ---------------------------------------------------------------- one control call
    def start(self, t: float, q, stance: int = 1, k_x: float = 0.0, k_y: float = 0.0) -> None:
        """Begin walking at time ``t`` from the measured ``q`` (both feet down) with ``stance`` on the ground of
        slopes ``k_x, k_y`` (the start blend's initial CoM height is measured above that inclined ground)."""
        self.t0 = t
        self.stance = int(stance)
        self.z_init = None
        self.psi_des = self.heading(q)
        self.dpsi = None  # the first step's turn is set by the first control call (it needs the turn rate)
        self._new_step(t, q, k_x, k_y)
        self.q_d = None
        self.steps, self.guard_steps = 0, 0
        if self.cfg.arms:  # the hands are held where they are at the start (torso frame)
            self.hand_targets = self.arm_ik.task(q)[0]

    def frame_heading(self, q, t_in: float, turn_rate: float) -> float:
        """The yaw of the law's heading frame (module docstring, "Heading frame"): the desired heading
        ``psi_des + turn_rate t_in`` or the pelvis yaw."""
        return self.psi_des + turn_rate * t_in if self.cfg.desired_heading_frame else self.heading(q)

    def _new_step(self, t, q, k_x, k_y):
        self.t_start = t
        self.h_init, _ = self.outputs(q, self.stance, k_x, k_y, self.frame_heading(q, 0.0, 0.0))
        if self.z_init is None:
            self.z_init = self.h_init[4]

    def step_turn(self, q, turn_rate: float) -> float:
        """The turn of a step that starts at the measured ``q``: ``turn_rate T_s`` plus the clipped heading
        feedback ``g_psi (psi_des - psi)`` (module docstring, "Turning")."""
        cfg = self.cfg
        psi = self.heading(q)
        e = math.atan2(math.sin(self.psi_des - psi), math.cos(self.psi_des - psi))
        c = cfg.heading_correction_max
        return turn_rate * cfg.alip.T_s + min(max(cfg.heading_gain * e, -c), c)

    def step(self, t: float, q, u, in_contact: dict, u_fp, k_x: float = 0.0, k_y: float = 0.0,
             turn_rate: float = 0.0) -> WalkingOutput:
        """Torques and step bookkeeping at time ``t`` for the measured ``(q, u)``; ``in_contact`` maps contact
        names to True when the point is not free; ``u_fp`` is the MPC's foot placement (heading frame)."""
        cfg = self.cfg
        T_s = cfg.alip.T_s
        q, u = np.asarray(q, float), np.asarray(u, float)
        ended = guard = False
        t_in = t - self.t_start
        touched = any(in_contact.get(c, False) for c in self.contact_names(-self.stance))
        if (touched and t_in >= cfg.step_time_min * T_s) or t_in >= cfg.step_time_max * T_s:
            guard = not touched
            self.psi_des += turn_rate * t_in  # the desired heading advances over the step that ends
            self.dpsi = None
            self.stance = -self.stance
            self.steps += 1
            self.guard_steps += int(guard)
            self._new_step(t, q, k_x, k_y)
            ended = True
            t_in = 0.0
        if self.dpsi is None:
            self.dpsi = self.step_turn(q, turn_rate)
        sigma = self.stance
        psi = self.frame_heading(q, t_in, turn_rate)
        hd, dhd, ddhd = references(cfg, t_in, t - self.t0, self.h_init, u_fp, k_x, k_y, self.yaw_sign * self.dpsi, psi,
                                   self.z_init,
                                   accelerations=True)
        h, _ = self.outputs(q, sigma, k_x, k_y, psi)
        q_d, qd_d, res, converged = self.solve_ik(q, u, hd, dhd, ddhd, sigma, k_x, k_y, psi)
        self.q_d = q_d
        tau = self.low_level(q, u, q_d, qd_d, sigma, k_x, k_y, psi)
        return WalkingOutput(tau=tau, stance=sigma, t_in_step=t_in, alip=self.alip_state(q, u, sigma, k_x, k_y, psi),
                             errors=h - hd, ik_residual=res, step_ended=ended, step_end_by_guard=guard, h=h, h_d=hd,
                             ik_converged=bool(converged))

    def low_level(self, q, u, q_d, qd_d, sigma, k_x, k_y, psi) -> np.ndarray:
        """Motor torques (module docstring, "Joint PD"): joint PD on the motors with the stance/swing gains
        (:meth:`motor_targets`: linkage toe targets through the toe map), plus the feed-forward terms the
        configuration names: the ALIP ground force, the torso feedback, the swing inertia and the swing reaction
        (Cassie), the stance-knee torque (Digit); the stance toe motors passive; clipped to the torque limits when
        configured."""
        cfg = self.cfg
        qm_d, um_d = self.motor_targets(q, q_d, qd_d, sigma)
        iqm = [self.iq[n] for n in self.motor_joints]
        ium = [self.iu[n] for n in self.motor_joints]
        kp, kd = self.gains(sigma)
        tau = kp * (qm_d - q[iqm]) + kd * (um_d - u[ium])
        if cfg.alip_force:
            tau = tau + self.gravity_torques(q, sigma, k_x, k_y)
        if cfg.torso_gains:
            tau += self.torso_torques(q, u, sigma, psi)
        if cfg.swing_inertia:
            tau += self.swing_inertia_torques(sigma)
        if cfg.swing_reaction:  # the hips' reactions on the pelvis add up (same joint frames on both sides)
            for r in ("hip_pitch", "hip_roll"):
                tau[self.motor_joints.index(self.jname(self.leg(sigma), r))] -= \
                    tau[self.motor_joints.index(self.jname(self.leg(-sigma), r))]
        if cfg.stance_knee_torque:  # extends the stance knee (public Digit code)
            st = self.leg(sigma)
            tau[self.motor_joints.index(self.jname(st, "knee"))] += \
                cfg.stance_knee_sign[cfg.legs.index(st)] * cfg.stance_knee_torque
        if cfg.stance_toes_passive:
            for n in self.toe_motor_names(sigma):
                tau[self.motor_joints.index(n)] = 0.0
        if cfg.clip_torques:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return tau

    def toe_motor_names(self, sigma: int) -> list:
        """The toe motor(s) of the leg of ``sigma``: the foot motor (direct) or the two linkage motors."""
        leg = self.leg(sigma)
        if self.cfg.toe_actuation == "direct":
            return [self.jname(leg, "foot")]
        return [f"{leg}-{m}" for m in self.cfg.toe_motors]

    def motor_targets(self, q, q_d, qd_d, sigma):
        """Position and rate targets over ``motor_joints``: the IK's joint targets; linkage toes: the swing toe's
        pitch and roll targets mapped to its two motors (:class:`models.toe_linkage.ToeLinkage`, rates through
        its motor Jacobian), the stance toe motors at their measured positions (they are passive)."""
        iqm = [self.iq[n] for n in self.motor_joints]
        ium = [self.iu[n] for n in self.motor_joints]
        if self.cfg.toe_actuation == "direct":
            return q_d[iqm], qd_d[ium]
        qm, um = q_d[iqm].copy(), qd_d[ium].copy()
        for sgn in (sigma, -sigma):
            leg = self.leg(sgn)
            km = [self.motor_joints.index(n) for n in self.toe_motor_names(sgn)]
            m_meas = q[[self.iq[self.motor_joints[k]] for k in km]]
            if sgn == sigma:
                qm[km], um[km] = m_meas, 0.0
                continue
            pitch, roll = (q_d[self.iq[self.jname(leg, r)]] for r in ("toe_pitch", "toe_roll"))
            rates = np.array([qd_d[self.iu[self.jname(leg, r)]] for r in ("toe_pitch", "toe_roll")])
            m = self.toe_map.motors(leg, pitch, roll, guess=tuple(m_meas))
            qm[km] = m
            um[km] = self.toe_map.motor_jacobian(leg, pitch, roll, *m) @ rates
        return qm, um


def walking_controller(robot: str = "cassie") -> WalkingController:
    """The walking law of ``robot`` on kinematics generated from its robot file."""
    from models.robot_file import read_robot_file

    cfg = load_walking_config(robot)
    data = read_robot_file(robot)
    pts = walking_points(data, cfg)
    kin = WalkingKinematics(robot, pts)
    ctl = WalkingController(cfg, kin, kin.k.coordinate_names, kin.k.speed_names, kin.k.total_mass)
    ctl.set_contact_points({n: pts[n] for n in pts if not n.endswith("-pin")})
    return ctl
