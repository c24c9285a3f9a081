r"""Sampled-data closed loop of the symbolic RABBIT model (A.1)-(A.4) on stairs, for any torque law.

The plant is the floating model with the stance foot held (A.1)-(A.2); the controller is sampled every
``period`` seconds and its torque held (zero-order hold), as in co-simulation with a controller FMU.  Touchdown
is the event ``z_sw - z_st - h = 0`` crossed downwards once the phase passes 0.5; the impact (A.3) follows and the
stance label switches.  Used for the R9/R10-type comparisons of IO-L and IO-NMPC before the Simbody plant FMU
exists (the scenarios themselves need ``plant_rabbit.fmu``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from models.hzd import Gait
from models.rabbit_symbolic import RabbitModel, LEGS

__all__ = ["simulate_sampled"]


def simulate_sampled(gait: Gait, control, n_steps: int, period: float, rabbit: RabbitModel | None = None,
                     x0=None, rtol: float = 1e-9, max_step_time: float = 3.0) -> dict:
    """Walk ``n_steps`` steps with the torque law ``control(x, stance) -> (tau (4,), info dict)``.

    Parameters
    ----------
    gait : Gait
        Provides the stair height and the default initial state (its periodic post-impact state).
    control : callable
        Called at every sample with the state ``x = (q, dq)`` (14,) and the stance leg name.
    n_steps : int
    period : float
        Sampling period of the controller, s.
    rabbit : RabbitModel, optional
    x0 : tuple (q, dq), optional
        Initial floating state in right stance (default: the gait's fixed point, stance foot at the origin).
    rtol : float
        Tolerance of the integration between samples (DOP853).
    max_step_time : float
        Failure if a step lasts longer, s.

    Returns
    -------
    dict
        ``t`` (samples), ``x`` (samples, 14), ``tau``, ``lam`` (stance force, N, at each sample under the held
        torque), ``friction_ratio`` (``|lam_x / lam_z|``), ``swing_height`` (above the stance foot, m), ``s``
        (phase), ``stance``, ``impact_times``, ``completed`` (steps), ``post_impact`` (stance-relative pinned
        states).
    """
    rabbit = rabbit or RabbitModel.from_toml()
    from controllers.rabbit_iol import IOLController, gait_parameters

    phase_fun = IOLController(rabbit).fun
    gp = gait_parameters(gait)
    if x0 is None:
        q5, dq5 = gait.post_impact_state()
        q, dq = rabbit.pinned("right").to_floating(q5, dq5, (0.0, 0.0))
    else:
        q, dq = (np.asarray(v, float) for v in x0)
    x = np.concatenate([q, dq])
    stance, t = "right", 0.0
    out = {k: [] for k in ("t", "x", "tau", "lam", "friction_ratio", "swing_height", "s", "stance", "info")}
    out.update(impact_times=[], completed=0, post_impact=[])
    h = gait.stair_height
    t_step0 = 0.0
    k = 0
    while out["completed"] < n_steps:
        swing = LEGS[1 - LEGS.index(stance)]
        dyn = rabbit.stance_dynamics_fun[stance]
        foot_sw = rabbit.foot_position_fun[swing]
        z_st = float(rabbit.foot_position(x[:7], stance)[1])
        tau, info = control(x, stance)
        tau = np.asarray(tau, float)
        _, lam = dyn(x[:7], x[7:], tau)
        lam = np.asarray(lam).ravel()
        s_now = float(phase_fun[stance](x[:7], x[7:], gp, [1.0, 1.0])[3])
        out["t"].append(t)
        out["x"].append(x.copy())
        out["tau"].append(tau)
        out["lam"].append(lam)
        out["friction_ratio"].append(abs(lam[0] / lam[1]) if lam[1] > 0 else math.inf)
        out["swing_height"].append(float(foot_sw(x[:7])[1]) - z_st)
        out["s"].append(s_now)
        out["stance"].append(stance)
        out["info"].append(info)

        def rhs(_, y):
            return np.concatenate([y[7:], np.asarray(dyn(y[:7], y[7:], tau)[0]).ravel()])

        def guard(_, y):
            s = float(phase_fun[stance](y[:7], y[7:], gp, [1.0, 1.0])[3])
            return float(foot_sw(y[:7])[1]) - z_st - h + 10.0 * max(0.0, 0.5 - s)

        guard.terminal, guard.direction = True, -1
        t_next = (k + 1) * period                       # sample times t0 + k*period, no accumulation
        sol = solve_ivp(rhs, (t, t_next), x, method="DOP853", rtol=rtol, atol=rtol, events=guard)
        if sol.status == 1:                              # touchdown inside this sample
            xe = sol.y_events[0][0]
            dq_plus, _ = rabbit.impact(xe[:7], xe[7:], swing)
            x = np.concatenate([xe[:7], dq_plus])
            t = float(sol.t_events[0][0])
            stance = swing
            q5, dq5, _ = rabbit.pinned(stance).from_floating(x[:7], x[7:])
            if stance == "left":
                q5, dq5 = q5[[0, 3, 4, 1, 2]], dq5[[0, 3, 4, 1, 2]]
            out["post_impact"].append(np.concatenate([q5, dq5]))
            out["impact_times"].append(t)
            out["completed"] += 1
            t_step0 = t
            # the held torque ends at the impact; the next sample starts at the impact time, the grid resumes
            # at the next multiple of the period
            k = int(math.floor(t / period))
            if (k + 1) * period - t < 1e-12:
                k += 1
            continue
        if sol.status != 0:
            break
        x, t, k = sol.y[:, -1], t_next, k + 1
        if t - t_step0 > max_step_time:
            break
    for key in ("t", "friction_ratio", "swing_height", "s"):
        out[key] = np.asarray(out[key])
    for key in ("x", "tau", "lam"):
        out[key] = np.asarray(out[key])
    return out
