"""The joint PD laws that hold Cassie and Digit standing, and their gains.

:data:`STANDING` holds, per robot, the inputs of the kinematic standing pose (:func:`models.mjcf.standing_pose`)
and the joint PD gains, shared by the MuJoCo benchmark (``cosim/benchmarks/robots_bench.py``) and the plant
checks (``cosim/verification/plant_3d_contact_checks.py``). Cassie needs two balance terms on top of the joint
PD law: its blade feet give no pitch support through the leaf springs, so the foot motors get a pelvis-pitch
term; its legs are vertical springs too soft for the roll stiffness m g h on a 0.27 m stance, so the knees get a
differential pelvis-roll term (``pitch_gain``, ``roll_gain``; on the plant: :data:`PLANT_BALANCE`).

:class:`StandingPD` is the benchmark's PD law about a pose, on the plant; :func:`standing_controller` builds the
:class:`controllers.standing.StandingController` about a static equilibrium with these gains.
"""
from __future__ import annotations

import numpy as np

from .standing import StandingController, pitch_roll, quat_matrix

#: s: the plant checks recompute the PD torques every control step and hold them over it
CONTROL_DT = 1e-3

#: Standing-pose inputs per robot: held joints (rad), joints to solve, mirrored pairs, first guesses, feet.
STANDING = {
    "cassie": dict(
        fixed={"left-knee": -1.2, "right-knee": -1.2},
        solve=[f"{s}-{j}" for s in ("left", "right")
               for j in ("hip-pitch", "tarsus", "foot-crank", "plantar-rod", "foot")],
        mirror=[("left-hip-pitch", "right-hip-pitch", 1.0)],
        guess={f"{s}-{j}": v for s in ("left", "right") for j, v in
               (("hip-pitch", 0.5), ("tarsus", 1.4), ("foot-crank", -1.5), ("plantar-rod", 1.5), ("foot", -1.6))},
        feet=[["left-toe", "left-heel"], ["right-toe", "right-heel"]],
        # joint PD gains (N m/rad, N m s/rad) by joint-name suffix; pelvis-pitch gain on the foot motors (N m/rad)
        kp={"hip-roll": 1200.0, "hip-yaw": 1200.0, "hip-pitch": 1200.0, "knee": 1200.0, "foot": 300.0},
        kd={"hip-roll": 17.0, "hip-yaw": 17.0, "hip-pitch": 17.0, "knee": 17.0, "foot": 7.0},
        pitch_gain=-1500.0, roll_gain=-1000.0),
    "digit": dict(
        # hip roll +-21.5 deg undoes the roll of the hip-roll frame (digit.toml: euler x 21.49994484 deg), so the
        # legs stand vertical, the feet under the hips; at 0 the feet are 0.45 m out and holding the splayed stance
        # needs 192 N m of hip roll torque (limit 113 N m) in the plant's static equilibrium.
        fixed={"left-knee": 0.4, "right-knee": -0.4, "left-hip-roll": 0.3752, "right-hip-roll": -0.3752},
        solve=[f"{s}-{j}" for s in ("left", "right")
               for j in ("hip-pitch", "tarsus", "toe-pitch", "toe-roll", "toe-a", "toe-b")],
        mirror=[(f"left-{j}", f"right-{j}", -1.0) for j in ("hip-pitch", "tarsus", "toe-pitch", "toe-roll")],
        guess={},
        feet=[[f"{s}-sole-{k}" for k in range(1, 5)] for s in ("left", "right")],
        kp={"hip-roll": 3000.0, "hip-yaw": 1000.0, "hip-pitch": 3000.0, "knee": 3000.0, "toe-a": 1500.0,
            "toe-b": 1500.0, "shoulder-roll": 200.0, "shoulder-pitch": 200.0, "shoulder-yaw": 100.0, "elbow": 100.0},
        kd={"hip-roll": 40.0, "hip-yaw": 15.0, "hip-pitch": 40.0, "knee": 40.0, "toe-a": 10.0, "toe-b": 10.0,
            "shoulder-roll": 4.0, "shoulder-pitch": 4.0, "shoulder-yaw": 2.0, "elbow": 2.0},
        pitch_gain=0.0, roll_gain=0.0),
}

#: The balance terms on the plant about the static equilibrium (N m/rad): Cassie keeps the pelvis-roll term only.
PLANT_BALANCE = {"cassie": dict(pitch_gain=0.0, roll_gain=-1000.0), "digit": dict(pitch_gain=0.0, roll_gain=0.0)}


def gain_for(joint: str, table: dict) -> float:
    """The gain of ``joint`` in a table of gains by joint-name suffix (``kp`` or ``kd`` of :data:`STANDING`)."""
    for k, v in table.items():
        if joint.endswith(k):
            return v
    raise KeyError(f"no gain for joint '{joint}'; gains are given for {sorted(table)}")


class StandingPD:
    """The joint PD law of the MuJoCo benchmark (``robots_bench.StandingSim``) on the plant ``p``:
    ``tau = kp (q_ref - q) - kd qdot`` on every actuated joint (clipped to ``torque_limit``), plus Cassie's
    pelvis-pitch term on the foot motors and differential pelvis-roll term on the knees."""

    def __init__(self, p, robot: str, q_ref):
        cfg = STANDING[robot]
        names, snames = p.core.coordinate_names, p.core.speed_names
        self.p = p
        self.iq = np.array([names.index(j) for j in p.actuated_joints])
        self.iu = np.array([snames.index(j) for j in p.actuated_joints])
        self.target = np.asarray(q_ref)[self.iq].copy()
        self.kp = np.array([gain_for(j, cfg["kp"]) for j in p.actuated_joints])
        self.kd = np.array([gain_for(j, cfg["kd"]) for j in p.actuated_joints])
        self.limit = np.array([a.torque_limit if a.torque_limit > 0 else np.inf for a in p.spec.actuators])
        self.feet = np.array([k for k, j in enumerate(p.actuated_joints) if j.endswith("-foot")], dtype=int)
        self.knees = np.array([p.actuated_joints.index(f"{s}-knee") for s in ("left", "right")])
        self.pitch_gain, self.roll_gain = cfg["pitch_gain"], cfg["roll_gain"]
        self.iquat = names.index("qw")
        self.iw = snames.index("wx")

    def torques(self, q, u):
        tau = self.kp * (self.target - q[self.iq]) - self.kd * u[self.iu]
        quat = q[self.iquat:self.iquat + 4]
        pitch, roll = pitch_roll(quat)
        wb = quat_matrix(quat).T @ u[self.iw:self.iw + 3]  # body-frame rate, as MuJoCo
        if self.pitch_gain:
            tau[self.feet] += self.pitch_gain * (pitch + 0.1 * wb[1])
        if self.roll_gain:
            t = self.roll_gain * (roll + 0.1 * wb[0])
            tau[self.knees] += (t, -t)
        return np.clip(tau, -self.limit, self.limit)

    def step(self, dt: float = CONTROL_DT):
        """Recompute the torques at the current state, hold them over ``dt``; returns the events."""
        p = self.p
        p.set_torques(self.torques(np.asarray(p.core.q), np.asarray(p.core.u)))
        return p.advance(p.t + dt)


def standing_controller(p, robot: str, eq, q_unloaded=None) -> StandingController:
    """The joint PD law of :data:`STANDING` (same gains and limits as the MuJoCo benchmark) about the equilibrium
    ``eq`` with its torques as feedforward, and the balance terms of :data:`PLANT_BALANCE`; with ``q_unloaded``
    the feedforward and the targets follow the share of the weight on the ground (a drop: PD about the free-fall
    pose in the air)."""
    cfg, bal = STANDING[robot], PLANT_BALANCE[robot]
    kp = [gain_for(j, cfg["kp"]) for j in p.actuated_joints]
    kd = [gain_for(j, cfg["kd"]) for j in p.actuated_joints]
    feet = [j for j in p.actuated_joints if j.endswith("-foot")]
    knees = ("left-knee", "right-knee") if bal["roll_gain"] else ()
    return StandingController(p, eq, kp, kd, bal["pitch_gain"], feet, bal["roll_gain"], knees,
                              load_scaled=q_unloaded is not None, q_unloaded=q_unloaded)


#: The toe (foot) motors per robot: Cassie's foot motor drives the toe through the plantar rod; Digit's toe-a and
#: toe-b motors drive the toe pitch and roll through their rods.
TOE_MOTORS = {"cassie": ("-foot",), "digit": ("-toe-a", "-toe-b")}

#: The joint PD laws the plain-PD drops of issue 18 compare (cosim/verification/plant_pd_drop.py):
#: ``load_scaled`` the standing law with q_unloaded = the free-fall pose (the issue's law: feedforward and targets
#: follow the share of the weight on the ground, which the law reads from the contact forces); ``full_feedforward``
#: the same gains about the equilibrium with its full feedforward from the start (reads no contact force);
#: ``passive_toes`` the issue's law with the toe motors passive (zero gains and feedforward, as the stance toe of
#: the thesis's walking laws, Table 4.3: stance toe K_p 0); ``no_toe_damping`` the issue's law without the damping
#: term on the toe motors.
DROP_LAWS = ("load_scaled", "full_feedforward", "passive_toes", "no_toe_damping")


def drop_controller(p, robot: str, eq, q_free, law: str = "load_scaled") -> StandingController:
    """The joint PD law ``law`` of :data:`DROP_LAWS` for a drop of ``robot`` from the free-fall pose ``q_free``
    onto its equilibrium ``eq``."""
    if law not in DROP_LAWS:
        raise ValueError(f"drop_controller: unknown law '{law}'; expected one of {DROP_LAWS}")
    ctl = standing_controller(p, robot, eq, q_unloaded=None if law == "full_feedforward" else q_free)
    toes = np.array([j.endswith(TOE_MOTORS[robot]) for j in p.actuated_joints])
    if law == "passive_toes":
        ctl.kp[toes] = ctl.kd[toes] = ctl.tau_ff[toes] = 0.0
    elif law == "no_toe_damping":
        ctl.kd[toes] = 0.0
    return ctl
