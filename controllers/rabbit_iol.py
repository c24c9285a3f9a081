r"""Input-output linearising (IO-L) control of RABBIT, thesis (A.8)-(A.11), and closed-loop simulation.

With the stance contact (A.1)-(A.2) eliminated, the floating dynamics are affine in the torques,
:math:`\ddot q = a(x) + b(x)\,u` (the wrench :math:`\lambda` of (A.12) is substituted, as in (A.10)).  The
virtual constraints (A.5) in stance-relative order, :math:`y = H_{st} q - h^d(\alpha, s)`, with the phase
:math:`s = (c\,q - \bar q^{begin})/\Delta\bar q` of (A.7), have relative degree two:

.. math::

    \dot y = H_{st}\dot q - h^{d\prime}(s)\dot s, \qquad
    \ddot y = \underbrace{\big(H_{st} - h^{d\prime} c/\Delta\bar q\big)}_{J_y}(a + b u) - h^{d\prime\prime}\dot s^2
    = L_f^2 h + L_g L_f h\,u \quad \text{(A.9)},

    u = (L_g L_f h)^{-1}\big(v^L - L_f^2 h\big) \quad \text{(A.10)}, \qquad v^L = -K_d\dot y - K_p y \quad \text{(A.11)},

with :math:`L_gL_fh = J_y b` and :math:`L_f^2h = J_y a - h^{d\prime\prime}\dot s^2`.  The gains come from a
settling time and a damping ratio (:func:`pd_gains`).

The gait enters as parameters ``[alpha (4 x (M+1), column-major), theta_begin, theta_end]`` so one compiled
function (and one FMU) serves every gait of the library.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from models.hzd import PHASE_ROW, Gait, bezier, bezier_ds, bezier_dds
from models.rabbit_symbolic import RabbitModel, NQ, NU, LEGS

__all__ = ["pd_gains", "gait_parameters", "IOLController", "simulate_pinned_step", "pinned_poincare",
           "simulate_stairs", "STANCE_JOINTS"]

DEGREE = 5
"""Bezier degree of the gaits the generated controllers accept."""
N_GAIT = 4 * (DEGREE + 1) + 2
"""Length of the gait parameter vector ``[vec(alpha), theta_begin, theta_end]``."""
STANCE_JOINTS = {"right": [3, 4, 5, 6], "left": [5, 6, 3, 4]}
"""Floating-coordinate indices of ``[st_hip, st_knee, sw_hip, sw_knee]`` for each stance leg."""


def pd_gains(settling_time: float, damping: float = 1.0) -> tuple[float, float]:
    r"""PD gains of (A.11) from a 2 % settling time and a damping ratio.

    .. math::

        \omega_n = \frac{4}{\zeta t_s}, \qquad K_p = \omega_n^2, \qquad K_d = 2\zeta\omega_n

    Parameters
    ----------
    settling_time : float
        s, > 0.
    damping : float
        Damping ratio, > 0.

    Returns
    -------
    (Kp, Kd) : tuple of float
        1/s^2, 1/s.
    """
    if not settling_time > 0 or not damping > 0:
        raise ValueError(f"settling_time and damping must be > 0, got {settling_time}, {damping}")
    wn = 4.0 / (damping * settling_time)
    return wn * wn, 2.0 * damping * wn


def gait_parameters(gait: Gait) -> np.ndarray:
    """The gait's :meth:`models.hzd.Gait.parameter_vector` ``[vec(alpha) (column-major), theta_begin,
    theta_end]``, length :data:`N_GAIT`, for a gait of the degree the controllers take.

    Parameters
    ----------
    gait : Gait
        A gait of Bezier degree :data:`DEGREE`.

    Returns
    -------
    numpy.ndarray, shape (26,)
    """
    if gait.degree != DEGREE:
        raise ValueError(f"gait {gait.name!r} has Bezier degree {gait.degree}; the controllers use {DEGREE}")
    return gait.parameter_vector()


def _unpack(gp):
    alpha = ca.reshape(gp[:4 * (DEGREE + 1)], 4, DEGREE + 1)
    return alpha, gp[4 * (DEGREE + 1)], gp[4 * (DEGREE + 1) + 1]


def _phase_terms(gp, q_st, dq_st):
    """s, sdot, hd, hd', hd'' and the phase row, from stance-relative coordinates [pitch, st_hip, ...]."""
    alpha, th_b, th_e = _unpack(gp)
    dth = th_e - th_b
    c = ca.DM(PHASE_ROW).T
    s = (ca.mtimes(c, q_st) - th_b) / dth
    sdot = ca.mtimes(c, dq_st) / dth
    return s, sdot, bezier(alpha, s), bezier_ds(alpha, s), bezier_dds(alpha, s), c, dth


class IOLController:
    r"""IO-L controller (A.10)-(A.11) as CasADi Functions for both stance legs.

    Attributes
    ----------
    fun : dict of casadi.Function
        Keyed by stance leg: ``(u, y, dy, s, lam)(q, dq, gait, gains)`` with ``gait`` of length
        :data:`N_GAIT` and ``gains = [Kp, Kd]``; ``u`` (4,) N m in the order of the model inputs, ``lam`` (2,) the
        stance force that results, N.
    decoupling_fun : dict of casadi.Function
        ``(LgLfh (4x4), Lf2h (4), a (7), b (7x4), Jy (4x7), y, dy, s)(q, dq, gait)``: the pieces of (A.9), used
        by the IO-NMPC.
    """

    def __init__(self, rabbit: RabbitModel | None = None):
        self.rabbit = rabbit or RabbitModel.from_toml()
        q = ca.SX.sym("q", NQ)
        dq = ca.SX.sym("dq", NQ)
        u = ca.SX.sym("u", NU)
        gp = ca.SX.sym("gait", N_GAIT)
        gains = ca.SX.sym("gains", 2)
        self.fun, self.decoupling_fun = {}, {}
        for leg in LEGS:
            idx = [2] + STANCE_JOINTS[leg]
            H = np.zeros((5, NQ))
            H[range(5), idx] = 1.0
            ddq, lam = self.rabbit.stance_dynamics_fun[leg](q, dq, u)
            a = ca.substitute(ddq, u, ca.DM.zeros(NU))
            b = ca.jacobian(ddq, u)                         # exact: ddq is affine in u
            q_st, dq_st = ca.mtimes(H, q), ca.mtimes(H, dq)
            s, sdot, hd, dhd, ddhd, c, dth = _phase_terms(gp, q_st, dq_st)
            Hj = ca.DM(H[1:])
            y = ca.mtimes(Hj, q) - hd                      # (A.5)
            dy = ca.mtimes(Hj, dq) - dhd * sdot
            Jy = Hj - ca.mtimes(dhd, ca.mtimes(c, ca.DM(H))) / dth
            LgLf = ca.mtimes(Jy, b)                         # decoupling matrix of (A.9)
            Lf2 = ca.mtimes(Jy, a) - ddhd * sdot ** 2
            vL = -gains[1] * dy - gains[0] * y              # (A.11)
            u_iol = ca.solve(LgLf, vL - Lf2)                # (A.10)
            _, lam_iol = self.rabbit.stance_dynamics_fun[leg](q, dq, u_iol)
            self.fun[leg] = ca.Function(f"rabbit_iol_{leg}", [q, dq, gp, gains], [u_iol, y, dy, s, lam_iol],
                                        ["q", "dq", "gait", "gains"], ["u", "y", "dy", "s", "lam"], {"cse": True})
            self.decoupling_fun[leg] = ca.Function(
                f"rabbit_iol_terms_{leg}", [q, dq, gp], [LgLf, Lf2, a, b, Jy, y, dy, s],
                ["q", "dq", "gait"], ["LgLfh", "Lf2h", "a", "b", "Jy", "y", "dy", "s"], {"cse": True})

    def control(self, q, dq, stance: str, gait: Gait, Kp: float, Kd: float) -> dict:
        """IO-L torques at one state (numpy).

        Parameters
        ----------
        q, dq : array_like, shape (7,)
            Floating state (m, rad; m/s, rad/s).
        stance : {"right", "left"}
        gait : Gait
        Kp, Kd : float
            PD gains of (A.11), 1/s^2 and 1/s.

        Returns
        -------
        dict
            ``u`` (4,) N m, ``y``, ``dy`` (4,), ``s``, ``lam`` (2,) N.
        """
        if stance not in LEGS:
            raise ValueError(f"Invalid stance {stance!r}. Valid names: {list(LEGS)}")
        out = self.fun[stance](np.asarray(q, float), np.asarray(dq, float), gait_parameters(gait), [Kp, Kd])
        u, y, dy, s, lam = (np.asarray(o, float).ravel() for o in out)
        return {"u": u, "y": y, "dy": dy, "s": float(s[0]), "lam": lam}


# ------------------------------------------------------------------------------------------------------------
# Pinned closed loop in the phase domain: exact-guard Poincare map for the gait checks
# ------------------------------------------------------------------------------------------------------------
def _pinned_closed_loop_ode(rabbit: RabbitModel, gait: Gait, Kp: float, Kd: float):
    """dx/ds of the pinned (right-stance) closed loop, x = (q5, dq5): (dq5, ddq5) / sdot."""
    pinned = rabbit.pinned("right")
    x = ca.SX.sym("x", 10)
    s_var = ca.SX.sym("s")
    q5, dq5 = x[:5], x[5:]
    gp = ca.DM(gait_parameters(gait))
    s, sdot, hd, dhd, ddhd, c, dth = _phase_terms(gp, q5, dq5)
    D, Cdq, G = pinned.D_fun(q5), pinned.Cdq_fun(q5, dq5), pinned.G_fun(q5)
    B = ca.DM(pinned.B)
    a = ca.solve(D, -Cdq - G)
    b = ca.solve(D, B)
    Hj = ca.DM(np.eye(5)[1:])
    y = ca.mtimes(Hj, q5) - hd
    dy = ca.mtimes(Hj, dq5) - dhd * sdot
    Jy = Hj - ca.mtimes(dhd, c) / dth
    u = ca.solve(ca.mtimes(Jy, b), -Kd * dy - Kp * y - ca.mtimes(Jy, a) + ddhd * sdot ** 2)
    ddq5 = a + ca.mtimes(b, u)
    return x, s_var, ca.vertcat(dq5, ddq5) / sdot, pinned


def simulate_pinned_step(gait: Gait, x0, Kp: float = 1600.0, Kd: float = 80.0, rabbit: RabbitModel | None = None,
                         tol: float = 1e-12, _cache: dict = {}) -> np.ndarray:
    r"""One step of the pinned IO-L closed loop, integrated in the phase from ``s = 0`` to the guard ``s = 1``,
    followed by the impact and relabelling :math:`\Delta` ((A.3)-(A.4)).

    Integrating in ``s`` (``dx/ds = f_{cl}(x)/\dot s``, valid while :math:`\dot s > 0`) puts the guard at a
    fixed value of the independent variable, so no event location error enters the Poincare map.  ``x0`` must
    lie on the section ``s = 0``; the guard ``s = 1`` is the touchdown of the gait.

    Parameters
    ----------
    gait : Gait
    x0 : array_like, shape (10,)
        ``(q5, dq5)`` stance-relative pinned state.
    Kp, Kd : float
    rabbit : RabbitModel, optional
    tol : float
        cvodes tolerances.

    Returns
    -------
    numpy.ndarray, shape (10,)
        Post-impact state.
    """
    key = (id(gait), Kp, Kd, tol)
    if key not in _cache:
        rabbit = rabbit or RabbitModel.from_toml()
        x, s_var, rhs, pinned = _pinned_closed_loop_ode(rabbit, gait, Kp, Kd)
        integ = ca.integrator("cl", "cvodes", {"x": x, "t": s_var, "ode": rhs}, 0.0, 1.0,
                              {"abstol": tol, "reltol": tol, "max_num_steps": 100000})
        _cache.clear()
        _cache[key] = (integ, pinned, gait)
    integ, pinned, _ = _cache[key]
    xf = np.asarray(integ(x0=np.asarray(x0, float))["xf"]).ravel()
    q5p, dq5p, _ = pinned.impact_reset_fun(xf[:5], xf[5:])
    return np.concatenate([np.asarray(q5p).ravel(), np.asarray(dq5p).ravel()])


def pinned_poincare(gait: Gait, Kp: float = 1600.0, Kd: float = 80.0, eps: float = 1e-6):
    """Fixed-point residual and the full-order Poincare eigenvalues of the pinned IO-L closed loop.

    The section is ``s = 0``; it is parametrised by the 9 coordinates obtained by dropping the pitch (which
    follows from (A.7) at ``s = 0``).  Central differences with step ``eps``.

    Parameters
    ----------
    gait : Gait
    Kp, Kd : float
        PD gains of (A.11), 1/s^2 and 1/s.
    eps : float
        Finite-difference step on the section coordinates.

    Returns
    -------
    residual : float
        ``max |P(x*) - x*|`` on the stored periodic orbit.
    eigenvalues : numpy.ndarray, shape (9,)
        Eigenvalues of the 9x9 Jacobian of the Poincare map, sorted by modulus (descending).
    """
    q0, dq0 = gait.post_impact_state()
    x0 = np.concatenate([q0, dq0])
    x1 = simulate_pinned_step(gait, x0, Kp, Kd)
    residual = float(np.max(np.abs(x1 - x0)))

    def lift(z):
        q = np.empty(5)
        q[1:] = z[:4]
        q[0] = gait.theta_begin - PHASE_ROW[1:] @ z[:4]      # s = 0 on the section
        return np.concatenate([q, z[4:]])

    def drop(x):
        return np.concatenate([x[1:5], x[5:]])

    z0 = drop(x0)
    J = np.empty((9, 9))
    for i in range(9):
        dz = np.zeros(9)
        dz[i] = eps
        J[:, i] = (drop(simulate_pinned_step(gait, lift(z0 + dz), Kp, Kd))
                   - drop(simulate_pinned_step(gait, lift(z0 - dz), Kp, Kd))) / (2 * eps)
    ev = np.linalg.eigvals(J)
    return residual, ev[np.argsort(-np.abs(ev))]


# ------------------------------------------------------------------------------------------------------------
# Floating-base hybrid closed loop on stairs, in time (scipy event location)
# ------------------------------------------------------------------------------------------------------------
def simulate_stairs(gait: Gait, n_steps: int = 10, Kp: float = 1600.0, Kd: float = 80.0,
                    controller: IOLController | None = None, x0=None, rtol: float = 1e-10,
                    max_step_time: float = 3.0, sample_dt: float | None = None) -> dict:
    r"""Closed-loop IO-L walking of the floating model (A.1)-(A.4) on the gait's stairs.

    Each step integrates (A.1)-(A.2) with the stance foot fixed until the swing foot reaches the next tread
    height (guard ``z_sw - z_st - h = 0`` crossed downwards, armed once ``s > 0.5``), then applies the impact
    (A.3); the stance label switches (the floating model needs no relabelling, the controller picks the stance
    leg).

    Parameters
    ----------
    gait : Gait
    n_steps : int
    Kp, Kd : float
    controller : IOLController, optional
    x0 : tuple of arrays, optional
        Initial floating ``(q, dq)`` in right stance; default the gait's periodic post-impact state with the
        stance foot at the origin.
    rtol : float
        Relative and absolute tolerance of ``solve_ivp`` (DOP853).
    max_step_time : float
        A step that does not reach the guard within this time is a failure, s.
    sample_dt : float, optional
        If given, also return samples of the trajectory at this spacing (for plots).

    Returns
    -------
    dict
        ``post_impact`` (list of stance-relative pinned states, (10,)), ``impact_times``, ``stance_feet``
        (positions), ``max_abs_u``, ``max_friction_ratio``, ``min_fz``, ``completed`` (steps), and ``samples``.
    """
    from scipy.integrate import solve_ivp

    ctrl = controller or IOLController()
    rabbit = ctrl.rabbit
    gp = gait_parameters(gait)
    gains = [Kp, Kd]
    if x0 is None:
        q5, dq5 = gait.post_impact_state()
        q, dq = rabbit.pinned("right").to_floating(q5, dq5, (0.0, 0.0))
    else:
        q, dq = (np.asarray(v, float) for v in x0)
    stance = "right"
    t0 = 0.0
    out = {"post_impact": [], "impact_times": [], "stance_feet": [], "max_abs_u": 0.0,
           "max_friction_ratio": 0.0, "min_fz": math.inf, "completed": 0, "samples": []}
    h = gait.stair_height
    for _ in range(n_steps):
        swing = LEGS[1 - LEGS.index(stance)]
        fun = ctrl.fun[stance]
        foot_sw = rabbit.foot_position_fun[swing]
        z_st = float(rabbit.foot_position(q, stance)[1])
        dyn = rabbit.stance_dynamics_fun[stance]
        stats = out

        def rhs(t, x):
            u = np.asarray(fun(x[:7], x[7:], gp, gains)[0]).ravel()
            ddq = np.asarray(dyn(x[:7], x[7:], u)[0]).ravel()
            return np.concatenate([x[7:], ddq])

        def guard(t, x):
            s = float(fun(x[:7], x[7:], gp, gains)[3])
            return float(foot_sw(x[:7])[1]) - z_st - h + 10.0 * max(0.0, 0.5 - s)

        guard.terminal, guard.direction = True, -1
        sol = solve_ivp(rhs, (t0, t0 + max_step_time), np.concatenate([q, dq]), method="DOP853", rtol=rtol,
                        atol=rtol, events=guard, dense_output=sample_dt is not None)
        if sol.status != 1:
            break
        t_imp = float(sol.t_events[0][0])
        xe = sol.y_events[0][0]
        # stance force and torque statistics on a grid of the step
        grid = sol.sol(np.linspace(t0, t_imp, 80)).T if sample_dt is not None else sol.y.T
        for xk in grid:
            u, y, dy, s, lam = (np.asarray(o).ravel() for o in fun(xk[:7], xk[7:], gp, gains))
            stats["max_abs_u"] = max(stats["max_abs_u"], float(np.max(np.abs(u))))
            stats["max_friction_ratio"] = max(stats["max_friction_ratio"], abs(lam[0] / lam[1]))
            stats["min_fz"] = min(stats["min_fz"], float(lam[1]))
        if sample_dt is not None:
            for tk in np.arange(t0, t_imp, sample_dt):
                xk = sol.sol(tk)
                u, y, dy, s, lam = (np.asarray(o).ravel() for o in fun(xk[:7], xk[7:], gp, gains))
                out["samples"].append({"t": float(tk), "q": xk[:7].copy(), "dq": xk[7:].copy(), "u": u,
                                       "lam": lam, "s": float(s[0]), "stance": stance})
        q, dqm = xe[:7], xe[7:]
        dq, _ = rabbit.impact(q, dqm, swing)
        stance = swing
        t0 = t_imp
        q5, dq5, p_st = rabbit.pinned(stance).from_floating(q, dq)
        if stance == "left":                     # to stance-relative order
            q5 = q5[[0, 3, 4, 1, 2]]
            dq5 = dq5[[0, 3, 4, 1, 2]]
        out["post_impact"].append(np.concatenate([q5, dq5]))
        out["impact_times"].append(t_imp)
        out["stance_feet"].append(p_st)
        out["completed"] += 1
    return out
