"""Reference scenarios of the plant's verification: analytic models built with the same core.

Each function builds a :class:`plant.Plant` from a small robot file in ``models/robots/`` and returns measured
quantities; the analytic references are computed next to them, in the checks (cosim/verification/plant_checks.py).
"""
from __future__ import annotations

import math

import numpy as np

from . import Plant, load_robot

# ----------------------------------------------------------------------------------------------- rimless wheel


def rimless_wheel_fixed_point(inertia: float, mass: float = 1.0, l: float = 1.0, slope: float = 0.08,
                              g: float = 9.81, n_spokes: int = 8) -> float:
    """Analytic post-impact rolling rate of the rimless wheel (hub mass ``mass``, hub inertia ``inertia``).

    .. math::

        \\omega_+^2 = \\frac{c^2 K}{1 - c^2}, \\quad c = \\frac{I + m l^2 \\cos 2\\alpha}{I + m l^2}, \\quad
        K = \\frac{2 m g l\\,(\\cos(\\gamma - \\alpha) - \\cos(\\gamma + \\alpha))}{I + m l^2}

    with half inter-spoke angle :math:`\\alpha = \\pi / n`: the impact conserves the angular momentum about the
    new contact, the stance phase conserves energy. Tends to 1.095462840 rad/s as ``inertia`` -> 0 (8 spokes).
    """
    a = math.pi / n_spokes
    J = inertia + mass * l * l
    c = (inertia + mass * l * l * math.cos(2 * a)) / J
    K = 2 * mass * g * l * (math.cos(slope - a) - math.cos(slope + a)) / J
    return math.sqrt(c * c * K / (1 - c * c))


def rimless_wheel_run(steps: int = 40, omega0: float = 1.5, slope: float = 0.08, **options):
    """Roll the rimless wheel down the slope for ``steps`` impacts.

    Returns (post-impact rates (rad/s, positive = rolling downhill), contact positions (m, world), plant).
    """
    terrain = {"kind": "slope", "k_x": -math.tan(slope), "mu": 10.0}
    p = Plant("rimless_wheel", terrain=terrain, **options)
    a = math.pi / 8
    # Stance spoke 0 at the origin, at angle (slope - a) from the vertical: the state just after an impact.
    # Spoke 0 points along the hub's -z, so pitch phi puts the hub at (-sin phi, cos phi) from the foot (l = 1).
    phi = slope - a
    hub = np.array([-math.sin(phi), math.cos(phi)])
    q = np.array([hub[0], hub[1], phi])
    # Rolling about the foot with rate w about +y: v_hub = w y x r = (r_z w, -r_x w); w > 0 rolls downhill (+x).
    u = np.array([hub[1] * omega0, -hub[0] * omega0, omega0])
    p.set_state(q, u, modes={"spoke0": "stick"})
    rates, feet = [], [p.contact_position("spoke0")]
    for _ in range(steps):
        ev = p.advance(p.t + 5.0, stop_on=["impact"])
        if not ev or ev[-1].kind not in ("impact", "release", "liftoff", "disarm"):
            raise RuntimeError(f"rimless wheel: no impact within 5 s at t = {p.t}")
        rates.append(p.u[2])
        st = [n for n, m in p.modes().items() if m == "stick"]
        if len(st) != 1:
            raise RuntimeError(f"rimless wheel: expected one stance spoke after the impact, got {p.modes()}")
        feet.append(p.contact_position(st[0]))
    return np.array(rates), np.array(feet), p


# ----------------------------------------------------------------------------------------------- compass gait

def compass_gait_plant(slope: float = 0.0525, **options) -> Plant:
    return Plant("compass_gait", terrain={"kind": "slope", "k_x": -math.tan(slope), "mu": 10.0}, **options)


def compass_gait_state(s, slope: float = 0.0525):
    """Post-impact state of the compass gait from the section coordinates s = (alpha, w_stance, w_swing).

    alpha: half inter-leg angle (rad); both feet on the slope, symmetric about its normal, stance foot (leg a)
    ahead at the origin. w: absolute leg angle rates (rad/s, about +y).
    """
    alpha, w_st, w_sw = s
    # Leg angle a maps the leg's +z (hip -> foot) to (sin a, cos a); the slope normal pointing into the ground,
    # -(sin g, cos g), is the direction at angle pi + g.
    a_st = math.pi + slope - alpha  # stance foot ahead (+x): smaller angle than the normal's
    a_sw = math.pi + slope + alpha
    d_st = np.array([math.sin(a_st), math.cos(a_st)])
    hip = -d_st  # foot at the origin, l = 1
    # hip velocity: rotation of the stance leg about its foot: v = w x r, r = hip - foot = -d_st
    v_hip = np.array([hip[1] * w_st, -hip[0] * w_st])  # w about +y: v = (r_z w, -r_x w)
    q = np.array([hip[0], hip[1], a_st, a_sw - a_st])
    u = np.array([v_hip[0], v_hip[1], w_st, w_sw - w_st])
    return q, u


def compass_gait_step(p: Plant, s, slope: float = 0.0525, t_max: float = 3.0):
    """One step of the compass gait: the Poincare map P(s) and the step time (s)."""
    q, u = compass_gait_state(s, slope)
    p.set_state(q, u, modes={"foot_a": "stick"})
    p.set_armed("foot_b", False)  # the trailing foot, released into the slope by the impact (iv)
    ev = p.advance(t_max, stop_on=["impact"])
    if not any(e.kind == "impact" and e.contact == 1 for e in ev):
        raise RuntimeError(f"compass gait: no heel strike of the swing foot within {t_max} s (events: {ev[-5:]})")
    q, u = p.q, p.u
    a_a, a_b = q[2], q[2] + q[3]
    w_a, w_b = u[2], u[2] + u[3]
    alpha = 0.5 * (a_a - a_b)  # leg b is the new stance, ahead: smaller angle
    return np.array([alpha, w_b, w_a]), p.t


# ----------------------------------------------------------------------------------------------- RABBIT

def rabbit_random_states(n: int, seed: int = 0):
    """``n`` random RABBIT states (q, dq) around walking postures (legs below the hip), for model comparisons."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.5, 1.0), rng.uniform(-0.5, 0.5),
                      np.pi + rng.uniform(-0.8, 0.8), rng.uniform(-0.2, 1.2),
                      np.pi + rng.uniform(-0.8, 0.8), rng.uniform(-0.2, 1.2)])
        dq = rng.uniform(-2, 2, 7)
        out.append((q, dq))
    return out


def rabbit_pre_impact_states(p: Plant, n: int, seed: int = 1, stance: str = "left_foot",
                             swing: str = "right_foot"):
    """``n`` random RABBIT states at a heel strike of forward walking: both feet on flat ground (z = 0), the
    stance foot at rest, the swing foot ahead and moving down, the hip moving forward. Returns [(q, dq)]."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        d = rng.uniform(0.12, 0.4)            # half inter-leg angle
        pitch = rng.uniform(-0.25, 0.25)
        k_sw, k_st = rng.uniform(0.0, 0.5), rng.uniform(0.0, 0.3)
        # Joint angles giving each leg an absolute thigh angle; the knee bends the tibia.
        q = np.zeros(7)
        q[2] = pitch
        q[3], q[4] = np.pi - d - pitch - 0.5 * k_sw, k_sw       # right (swing) leg ahead
        q[5], q[6] = np.pi + d - pitch - 0.5 * k_st, k_st       # left (stance) leg behind
        if stance == "right_foot":
            q[3:5], q[5:7] = q[5:7].copy(), q[3:5].copy()
        # Place the hip so the stance foot is at the origin, then bend the swing knee until its foot is at z = 0.
        q[0:2] = 0.0
        pst = p.contact_position(stance, q)
        q[0] -= pst[0]
        q[1] -= pst[2]
        isw = 4 if swing == "right_foot" else 6
        for _ in range(50):  # Newton on the swing knee: swing foot height = 0
            z = p.contact_position(swing, q)[2]
            dz = (p.contact_position(swing, q + np.eye(7)[isw] * 1e-7)[2] - z) / 1e-7
            q[isw] -= z / dz
            if abs(z) < 1e-14:
                break
        if abs(p.contact_position(swing, q)[2]) > 1e-12 or p.contact_position(swing, q)[0] <= 0 or q[1] < 0.4:
            continue
        dq = rng.uniform(-1.5, 1.5, 7)
        Jst = p.contact_jacobian(stance, q)[[0, 2]]
        dq[:2] = np.linalg.solve(Jst[:, :2], -Jst[:, 2:] @ dq[2:])  # stance foot at rest
        v_sw = p.contact_jacobian(swing, q) @ dq
        if v_sw[2] > -0.05 or dq[0] < 0.05:  # must strike the ground, walking forward (hip moving +x)
            continue
        out.append((q, dq))
    return out
