"""Benchmarks of the hybrid plant: cost of one dynamics evaluation and the real-time factor of RABBIT.

Not timed tests: ``cosim bench`` reports medians of repeats. The side-by-side anchor is Pinocchio's ABA on a
7-DoF planar chain when ``pinocchio`` is importable (it is not a project dependency).
"""
from __future__ import annotations

import math
import time

import numpy as np

from cosim.benchmarks.registry import Samples, benchmark, time_call


def _pinocchio_aba_samples(repeats: int, inner: int):
    try:
        import pinocchio as pin
    except ImportError:
        return None, None
    model = pin.Model()
    parent = 0
    # planar floating base as three joints (x, z, pitch) then four revolute joints: a 7-DoF planar chain
    for k, j in enumerate([pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY(), pin.JointModelRY(),
                           pin.JointModelRY(), pin.JointModelRY(), pin.JointModelRY()]):
        parent = model.addJoint(parent, j, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.4 if k > 2 else 0.0])), f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.FromBox(3.0, 0.05, 0.05, 0.4), pin.SE3.Identity())
    data = model.createData()
    q, v, tau = np.full(7, 0.3), np.full(7, 0.2), np.zeros(7)
    return "pinocchio ABA, 7-DoF planar chain", time_call(lambda: [pin.aba(model, data, q, v, tau)
                                                                  for _ in range(inner)],
                                                          repeats, scale=1e6 / inner)


@benchmark("plant.rabbit_dynamics_eval", unit="us")
def rabbit_dynamics_eval():
    """One evaluation of RABBIT's constrained dynamics in single support (M, h, contact Jacobians, KKT solve),
    the CVODE right-hand side, in microseconds; median of 20 repeats of 2000 evaluations."""
    import plant
    p = plant.Plant("rabbit")
    q = np.array([0.0, 0.0, 0.05, math.pi - 0.25, 0.3, math.pi + 0.25, 0.1])
    q[:2] -= p.contact_position("left_foot", q)[[0, 2]]
    p.set_state(q, np.zeros(7), modes={"left_foot": "stick"})
    n = 2000
    values = time_call(lambda: p.core.eval_rhs(n), repeats=20, scale=1e6 / n)
    name, base = _pinocchio_aba_samples(20, n)
    return Samples(values, baseline=name, baseline_values=base)


def rabbit_walk(t_end: float = 3.0, dt: float = 1e-3, mu: float = 1.0, on_step=None, **options):
    """RABBIT dropped from 2 cm onto flat ground under a PD joint controller (torques held over dt): it lands
    (on its front foot), holds the posture for 0.5 s, then steps, lifting each foot in turn for 0.2 s (knee
    flexion) and putting it back for 0.2 s. Not a balancing gait: after about 1.5 s it falls. Returns the plant
    (plant ``options`` on top of the defaults; ``on_step(plant)`` after every input interval)."""
    import plant
    p = plant.Plant("rabbit", terrain={"kind": "flat", "mu": mu}, **options)
    stand = np.array([math.pi - 0.15, 0.3, math.pi + 0.25, 0.3])  # right hip, knee, left hip, knee
    q = np.concatenate([[0.0, 0.0, 0.0], stand])
    q[1] = -min(p.contact_position("left_foot", q)[2], p.contact_position("right_foot", q)[2]) + 0.02
    p.set_state(q, np.zeros(7))
    kp, kd = 400.0, 30.0
    n = int(round(t_end / dt))
    for k in range(n):
        t = k * dt
        target = stand.copy()
        if t > 0.5:
            phase = int((t - 0.5) / 0.2) % 4  # 0: lift right, 1: down, 2: lift left, 3: down
            if phase == 0:
                target[0:2] += [-0.3, 0.6]
            elif phase == 2:
                target[2:4] += [-0.3, 0.6]
        qq, uu = p.q, p.u
        # joint PD plus a torso term on the stance hips (keeps the pitch near 0)
        tau = kp * (target - qq[3:]) - kd * uu[3:]
        tau[[0, 2]] += 200.0 * qq[2] + 20.0 * uu[2]
        p.set_torques(np.clip(tau, -150.0, 150.0))
        p.advance((k + 1) * dt)
        if on_step is not None:
            on_step(p)
    return p


@benchmark("plant.rabbit_realtime_factor", unit="sim s / wall s")
def rabbit_realtime_factor():
    """Simulated seconds per wall-clock second of RABBIT falling, landing and stepping in place under a PD joint
    controller at 1 kHz (1.5 s simulated, impacts and contact switches included; the controller is not a
    balancing gait and the robot starts to fall at the end); median of 5 repeats."""
    vals = []
    for _ in range(5):
        t0 = time.perf_counter()
        p = rabbit_walk(1.5)
        vals.append(p.t / (time.perf_counter() - t0))
    return Samples(vals)
