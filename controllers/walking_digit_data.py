"""The numbers of Digit's walking law: ``models/data/walking_digit.toml`` (thesis Tables 4.1 and 4.3, Algorithm B.1,
the public code's stance-knee feed-forward) and the ALIP constants of ``models/data/alip_digit.toml``.

One job: read and check the file. Every key goes through :class:`models.robot_file.Table` (the project's typed
reader of description files): a missing, malformed or unknown key raises ``RobotFileError`` (a ``ValueError``)
naming the file, the table and the key, what was expected and what was found.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from models.alip import AlipParams, load_alip_params
from models.robot_file import RobotFileError, Table

DATA_DIR = Path(__file__).resolve().parents[1] / "models" / "data"
LEG_GAINS = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "toe")
ARM_GAINS = ("shoulder-roll", "shoulder-pitch", "shoulder-yaw", "elbow")


@dataclass(frozen=True)
class DigitWalkingData:
    """Every constant of Digit's walking pieces (units SI, angles rad)."""

    alip: AlipParams           # m, z_H, T_s, W, g (Table 4.1, from alip_digit.toml)
    legs: tuple
    joint: dict                # role -> joint suffix: hip_roll, hip_yaw, hip_pitch, knee, shin, tarsus, toe_pitch, toe_roll
    chain_springs: tuple       # spring joints kept at their measured deflection in (B.3)
    toe_motors: tuple
    toe_rods: tuple
    foot_contacts: tuple
    arms: tuple
    arm_joints: tuple
    hand_body: str
    hand_point: tuple          # m, hand_body frame
    mu: float                  # Table 4.1
    clearance: float           # m, Table 4.1
    v_x_max: float
    v_y_max: float
    turn_rate_max: float       # rad/s
    damping_multiplier: float  # rho, Table 4.3
    swing_gains: dict          # joint suffix -> (kp, kd), legs in swing (toe: both toe motors)
    stance_gains: dict         # joint suffix -> (kp, kd), legs in stance
    arm_gains: dict            # joint suffix -> (kp, kd)
    stance_toes_passive: bool
    ik_iterations: int
    ik_tolerance: float        # m
    arm_iterations: int
    arm_tolerance: float       # m
    stance_knee_torque: float  # N m, extending the stance knee
    toe_pitch_range: tuple     # rad, the regression's box
    toe_roll_range: tuple
    toe_fit_points: int
    standing_knee_guess: float
    standing_slopes_deg: tuple
    standing_mu: float


def _range(t: Table, key: str) -> tuple:
    v = t.get(key, "vec2", check=lambda v: v[0] < v[1], expected="[lower, upper] with lower < upper (rad)")
    return float(v[0]), float(v[1])


def load_digit_walking(path: Path | str | None = None) -> DigitWalkingData:
    """Read ``models/data/walking_digit.toml`` (or ``path``) and the ALIP constants of Digit.

    Raises
    ------
    RobotFileError
        Naming the file, table and key of a missing, malformed or unknown entry.
    """
    path = Path(path) if path is not None else DATA_DIR / "walking_digit.toml"
    src = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise RobotFileError(f"{src}: cannot read the walking data ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{src}: not valid TOML: {exc}") from None
    tables = ("robot", "table_4_1", "gains", "ik", "feedforward", "toe_map", "standing")
    extra = sorted(set(doc) - set(tables))
    if extra:
        raise RobotFileError(f"{src}: unknown table(s) {extra}; valid: {list(tables)}")
    missing = [name for name in tables if name not in doc]
    if missing:
        raise RobotFileError(f"{src}: missing table(s) {['[' + m + ']' for m in missing]}")
    t = {name: Table(doc[name], f"[{name}]", src) for name in tables}
    pos = lambda v: v > 0  # noqa: E731
    nonneg = lambda v: v >= 0  # noqa: E731

    def names(tb, key, n=None):
        v = tb.get(key, "list", check=lambda v: all(isinstance(s, str) and s for s in v) and (n is None or len(v) == n),
                   expected=f"a list of {n or 'the'} non-empty names")
        return tuple(v)

    r = t["robot"]
    r.get("name", "str", check=lambda v: v == "digit", expected="'digit'")
    legs = names(r, "legs", 2)
    joint = {role: r.get(role, "str") for role in ("hip_roll", "hip_yaw", "hip_pitch", "knee", "shin", "tarsus",
                                                     "toe_pitch", "toe_roll")}
    data = dict(legs=legs, joint=joint, chain_springs=names(r, "chain_springs"), toe_motors=names(r, "toe_motors", 2),
                toe_rods=names(r, "toe_rods", 2), foot_contacts=names(r, "foot_contacts"), arms=names(r, "arms", 2),
                arm_joints=names(r, "arm_joints", 4), hand_body=r.get("hand_body", "str"),
                hand_point=tuple(float(x) for x in r.get("hand_point", "vec3")))

    w = t["table_4_1"]
    data.update(mu=w.get("mu", "number", check=pos, expected="a friction coefficient > 0"),
                clearance=w.get("clearance", "number", check=pos, expected="a height > 0 (m)"),
                v_x_max=w.get("v_x_max", "number", check=pos, expected="a speed > 0 (m/s)"),
                v_y_max=w.get("v_y_max", "number", check=pos, expected="a speed > 0 (m/s)"),
                turn_rate_max=w.get("turn_rate_max", "number", check=pos, expected="a rate > 0 (rad/s)"))

    g = t["gains"]
    rho = g.get("damping_multiplier", "number", check=pos, expected="rho > 0")
    swing, stance, arm = {}, {}, {}
    for k in LEG_GAINS:
        kp_sw, kp_st, kd = g.get(k, "vec3", check=lambda v: all(v >= 0),
                                 expected="[kp swing, kp stance, kd before rho], each >= 0")
        swing[k], stance[k] = (float(kp_sw), rho * float(kd)), (float(kp_st), rho * float(kd))
    for k in ARM_GAINS:
        kp, kd = g.get(k, "vec2", check=lambda v: all(v >= 0), expected="[kp, kd before rho], each >= 0")
        arm[k] = (float(kp), rho * float(kd))
    data.update(damping_multiplier=rho, swing_gains=swing, stance_gains=stance, arm_gains=arm,
                stance_toes_passive=g.get("stance_toes_passive", "bool"))

    ik = t["ik"]
    data.update(ik_iterations=ik.get("iterations", "int", check=pos, expected="an integer >= 1"),
                ik_tolerance=ik.get("tolerance", "number", check=pos, expected="a tolerance > 0 (m)"),
                arm_iterations=ik.get("arm_iterations", "int", check=pos, expected="an integer >= 1"),
                arm_tolerance=ik.get("arm_tolerance", "number", check=pos, expected="a tolerance > 0 (m)"))
    data["stance_knee_torque"] = t["feedforward"].get("stance_knee", "number", check=nonneg,
                                                      expected="a torque magnitude >= 0 (N m)")
    tm = t["toe_map"]
    data.update(toe_pitch_range=_range(tm, "pitch_range"), toe_roll_range=_range(tm, "roll_range"),
                toe_fit_points=tm.get("fit_points", "int", check=lambda v: v >= 3, expected="an integer >= 3"))
    st = t["standing"]
    data.update(standing_knee_guess=st.get("knee_guess", "number", check=lambda v: abs(v) < math.pi,
                                           expected="an angle (rad)"),
                standing_slopes_deg=tuple(float(x) for x in st.get(
                    "slopes_deg", "list", check=lambda v: all(isinstance(x, (int, float)) and abs(x) < 30 for x in v),
                    expected="a list of slopes in degrees (|slope| < 30)")),
                standing_mu=st.get("mu", "number", check=pos, expected="a friction coefficient > 0"))
    for tb in t.values():
        tb.finish()
    return DigitWalkingData(alip=load_alip_params("digit"), **data)


@dataclass(frozen=True)
class DigitStanding:
    """One static standing equilibrium of ``models/data/walking_digit_standing.toml`` (experiments/digit_standing.py)."""

    slope_deg: float
    mu: float
    q: dict                    # coordinate name -> value
    tau: dict                  # actuated joint -> torque (N m, joint side)
    residual: float            # the solver's worst hard-equation residual
    com: tuple                 # m, world


def load_digit_standing(case: str = "flat", path: Path | str | None = None) -> DigitStanding:
    """The standing equilibrium ``case`` (``"flat"``, ``"slope5"``) of ``walking_digit_standing.toml``.

    Raises
    ------
    RobotFileError
        Naming the file and the missing or malformed table or key.
    """
    path = Path(path) if path is not None else DATA_DIR / "walking_digit_standing.toml"
    src = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise RobotFileError(f"{src}: cannot read the standing data ({exc.strerror}); generate it with "
                             "python -m experiments.digit_standing") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{src}: not valid TOML: {exc}") from None
    cases = sorted(k for k in doc if k != "pose")
    if case not in doc or case == "pose":
        raise RobotFileError(f"{src}: no standing case [{case}]; cases: {cases}")
    t = Table(doc[case], f"[{case}]", src)

    def numbers(key):
        tb = Table(t.get(key, "table"), f"[{case}.{key}]", src)
        out = {n: tb.get(n, "number") for n in tb.data}
        tb.finish()
        return out

    st = DigitStanding(slope_deg=t.get("slope_deg", "number"), mu=t.get("mu", "number"), q=numbers("q"),
                       tau=numbers("tau"), residual=t.get("residual", "number"),
                       com=tuple(float(c) for c in t.get("com", "vec3")))
    t.get("iterations", "int")
    t.get("joint_deviation", "number")
    t.finish()
    return st
