r"""ALIP-1step: the one-step-ahead deadbeat foot-placement controller of [8] (Gong and Grizzle), in CasADi.

This is the formulation generated to C for ``alip_1step.fmu``; :func:`models.alip.one_step_foot_placement`
is its numpy reference.

1. Predict the pre-impact state with (3.13): :math:`\hat x^- = \exp(A\,t_r)\,x(t)`,
   :math:`t_r = \max(T_s - t_{in\,step}, 0)` (a late impact uses the current state).
2. Targets for the end of the next step (stance :math:`-\sigma`) from (3.21) and the velocity command:
   :math:`L^{des} = [x^{des}_{L_x}(-\sigma), x^{des}_{L_y}]`.
3. Choose :math:`u` so the angular momentum at the end of the next step hits the target:

   .. math::
       C\,\exp(A T_s)\,(\hat x^- + B(k, \hat v)\,u) = L^{des},\qquad C = [0_{2\times2}\; I_2],

   a 2x2 linear system solved in closed form (Cramer). :math:`B` is the slope-aware impact map (4.12) with the
   ALIP velocity :math:`\hat v` of :func:`models.alip_casadi.alip_velocity` at :math:`\hat x^-`; for
   :math:`k_x = k_y = 0` it is exactly (3.12) and the solution reduces to the closed form of [8]
   (:func:`models.alip.one_step_foot_placement`). The thesis's 1-step baseline ignores the slope: wire
   ``k_x = k_y = 0``.

Position states are not regulated and no constraints are imposed, as in [8].
"""
from __future__ import annotations

import casadi as ca

from models import alip_casadi as ac


def foot_placement_expr(x, t_in_step, sigma, k_x, k_y, v_x_des, v_y_des, m, z_H, T_s, W, g):
    """Foot placement ``u`` (2x1 SX) of ALIP-1step; arguments as in :func:`foot_placement_function`."""
    t_r = ca.fmax(T_s - t_in_step, 0.0)
    xm = ca.mtimes(ac.transition(m, z_H, g, t_r), x)
    L_y_des, L_x_off = ac.desired_momenta(m, z_H, g, T_s, v_x_des, v_y_des)
    target = ac.desired_state(m, z_H, g, T_s, W, -sigma, L_y_des, L_x_off)
    v_x, v_y, v_z = ac.alip_velocity(m, z_H, k_x, k_y, xm)
    B = ac.impact_B_412(m, k_x, k_y, v_x, v_y, v_z)
    M = ac.transition(m, z_H, g, T_s)[2:4, :]
    MB = ca.mtimes(M, B)
    rhs = target[2:4] - ca.mtimes(M, xm)
    det = MB[0, 0] * MB[1, 1] - MB[0, 1] * MB[1, 0]
    u_x = (MB[1, 1] * rhs[0] - MB[0, 1] * rhs[1]) / det
    u_y = (MB[0, 0] * rhs[1] - MB[1, 0] * rhs[0]) / det
    return ca.vertcat(u_x, u_y)


def foot_placement_function(name: str = "foot_placement") -> ca.Function:
    """CasADi Function ``(x[4], t_in_step, sigma, k[2], v_des[2], p[5]) -> u[2]``, ``p = [m, z_H, T_s, W, g]``.

    Units: x (m, m, kg m^2/s, kg m^2/s), t_in_step (s), sigma (+1 left, -1 right), k (tan of the slope
    angles), v_des (m/s), p (kg, m, s, m, m/s^2); u (m).
    """
    x = ca.SX.sym("x", 4)
    t = ca.SX.sym("t_in_step")
    sigma = ca.SX.sym("sigma")
    k = ca.SX.sym("k", 2)
    v = ca.SX.sym("v_des", 2)
    p = ca.SX.sym("p", 5)
    u = foot_placement_expr(x, t, sigma, k[0], k[1], v[0], v[1], p[0], p[1], p[2], p[3], p[4])
    return ca.Function(name, [x, t, sigma, k, v, p], [u], ["x", "t_in_step", "sigma", "k", "v_des", "p"], ["u"])
