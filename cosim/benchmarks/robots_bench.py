"""MuJoCo stepping the generated MJCF of Cassie and Digit, standing under PD: the side-by-side anchor for the
plant's ``plant.cassie_*`` / ``plant.digit_*`` benchmarks (same robot files, same 2 kHz step).

The robot starts in the standing pose of :func:`models.mjcf.standing_pose` (loops closed, soles flat, CoM over
the feet), 2 mm above flat ground, loops as MuJoCo equalities, armature on, and is held by a joint PD law on
every actuator (joint-side torques clipped to ``torque_limit``; gains and pose inputs in
``controllers/standing_pd.py``). Cassie needs two balance terms on top: its blade feet give no pitch support
through the leaf springs (the ankle stiffness seen by the pelvis is below m g h), so the foot motors get a
pelvis-pitch term; its legs are vertical springs too soft for the roll stiffness m g h on a 0.27 m stance, so
the knees get a differential pelvis-roll term. With them both robots
stand 10 s in MuJoCo (checked by tests/test_robots_mujoco.py over a shorter window). Only ``mujoco.mj_step``
is timed; the PD law runs in Python between steps.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controllers.standing_pd import STANDING, gain_for
from models import mjcf

from .registry import Samples, benchmark

@dataclass
class StandingSim:
    """A MuJoCo model of a robot file standing under joint PD (see the module docstring)."""

    model: object
    data: object
    robot: mjcf.RobotData
    qadr: np.ndarray      # qpos index of each actuated joint (n_act,)
    vadr: np.ndarray      # qvel index of each actuated joint (n_act,)
    target: np.ndarray    # PD targets (n_act,) rad
    kp: np.ndarray        # (n_act,) N m/rad
    kd: np.ndarray        # (n_act,) N m s/rad
    limit: np.ndarray     # (n_act,) N m
    foot_idx: np.ndarray  # actuators that receive the pelvis-pitch term
    pitch_gain: float     # N m/rad
    knee_idx: np.ndarray  # (left knee, right knee) actuators that receive the pelvis-roll term
    roll_gain: float      # N m/rad, + on the left knee, - on the right

    def control(self):
        """Set ``ctrl`` (joint torques, N m) from the PD law for the current state."""
        d = self.data
        u = self.kp * (self.target - d.qpos[self.qadr]) - self.kd * d.qvel[self.vadr]
        if self.pitch_gain:
            w, x, y, z = d.qpos[3:7]
            pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
            u[self.foot_idx] += self.pitch_gain * (pitch + 0.1 * d.qvel[4])
        if self.roll_gain:
            w, x, y, z = d.qpos[3:7]
            roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
            t = self.roll_gain * (roll + 0.1 * d.qvel[3])
            u[self.knee_idx] += (t, -t)
        d.ctrl[:] = np.clip(u, -self.limit, self.limit)

    def run(self, steps: int) -> float:
        """Advance ``steps`` steps with the PD law; returns the seconds spent inside ``mj_step`` only."""
        import mujoco

        spent = 0.0
        for _ in range(steps):
            self.control()
            t0 = time.perf_counter()
            mujoco.mj_step(self.model, self.data)
            spent += time.perf_counter() - t0
        return spent

    def base_height(self) -> float:
        return float(self.data.qpos[2])


def standing_sim(robot: str, drop: float = 0.002, **mjcf_options) -> StandingSim:
    """Build :class:`StandingSim` for ``robot`` (``"cassie"`` or ``"digit"``), ``drop`` m above the ground."""
    import mujoco

    cfg = STANDING[robot]
    data = mjcf.load_robot_data(robot)
    qj, qb, base, _ = mjcf.standing_pose(data, cfg["fixed"], cfg["solve"], cfg["feet"], cfg["mirror"],
                                         guess=cfg["guess"])
    m, _ = mjcf.load_mujoco(data, **mjcf_options)
    d = mujoco.MjData(m)
    qpos = mjcf.reference_qpos(data, qj, base + np.array([0.0, 0.0, drop]))
    for j, quat in qb.items():
        a = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
        qpos[a:a + 4] = quat
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, a.joint) for a in data.actuators]
    qadr = np.array([m.jnt_qposadr[i] for i in ids])
    vadr = np.array([m.jnt_dofadr[i] for i in ids])
    kp = np.array([gain_for(a.joint, cfg["kp"]) for a in data.actuators])
    kd = np.array([gain_for(a.joint, cfg["kd"]) for a in data.actuators])
    limit = np.array([a.torque_limit or np.inf for a in data.actuators])
    feet = np.array([k for k, a in enumerate(data.actuators) if a.joint.endswith("-foot")], dtype=int)
    knees = np.array([[a.joint for a in data.actuators].index(f"{s}-knee") for s in ("left", "right")])
    return StandingSim(m, d, data, qadr, vadr, d.qpos[qadr].copy(), kp, kd, limit, feet, cfg["pitch_gain"],
                       knees, cfg["roll_gain"])


def step_samples(robot: str, settle: int = 400, samples: int = 10, steps: int = 160) -> list[float]:
    sim = standing_sim(robot)
    sim.run(settle)
    out = [sim.run(steps) / steps * 1e6 for _ in range(samples)]
    h = sim.base_height()
    if not h > 0.7:  # a fallen robot steps at another cost; refuse to report it as standing
        raise RuntimeError(f"{robot} fell during the benchmark (base height {h:.3f} m)")
    return out


@benchmark("mujoco.cassie_step", unit="us")
def cassie_step():
    """One ``mj_step`` (0.5 ms) of the generated Cassie MJCF (4 loop equalities, 4 contact spheres) standing
    under PD, over 0.8 s after 0.2 s of settling."""
    return Samples(step_samples("cassie"))


@benchmark("mujoco.digit_step", unit="us")
def digit_step():
    """One ``mj_step`` (0.5 ms) of the generated Digit MJCF (6 loop equalities, 8 sole corners) standing under
    PD, over 0.8 s after 0.2 s of settling."""
    return Samples(step_samples("digit"))
