r"""CasADi (SX) formulation of the 3D-ALIP maps, the symbolic twin of :mod:`models.alip`.

These expressions are what the ALIP FMUs (``alip_model``, ``impact_map``, ``alip_1step``) generate to C; the
tests compare the generated C with the numpy reference :mod:`models.alip` to 1e-12.

State ``x = [x_c, y_c, L_x, L_y]`` (m, m, kg m^2/s, kg m^2/s), foot placement ``u = [u_x, u_y]`` (m).
"""
from __future__ import annotations

import casadi as ca


def transition(m, z_H, g, t):
    r"""Closed-form :math:`\exp(A t)` of (3.10), :math:`\ell = \sqrt{g/z_H}`, :math:`k = m z_H \ell`.

    .. math::
        \exp(At) = \begin{bmatrix} c&0&0&s/k\\ 0&c&-s/k&0\\ 0&-k s&c&0\\ k s&0&0&c \end{bmatrix},\quad
        c = \cosh(\ell t),\ s = \sinh(\ell t)

    Returns a 4x4 SX.
    """
    ell = ca.sqrt(g / z_H)
    c, s = ca.cosh(ell * t), ca.sinh(ell * t)
    k = m * z_H * ell
    z = ca.SX(0)
    return ca.vertcat(ca.horzcat(c, z, z, s / k),
                      ca.horzcat(z, c, -s / k, z),
                      ca.horzcat(z, -k * s, c, z),
                      ca.horzcat(k * s, z, z, c))


def impact_B_312():
    r"""(3.12): :math:`B = [-I_2; 0_{2\times 2}]` (4x2)."""
    return ca.SX(ca.DM([[-1.0, 0.0], [0.0, -1.0], [0.0, 0.0], [0.0, 0.0]]))


def impact_B_412(m, k_x, k_y, v_x, v_y, v_z):
    r"""Dimensionally consistent (4.12), as :func:`models.alip.impact_B_412`.

    .. math::
        B = \begin{bmatrix} -1&0\\ 0&-1\\ m k_x v_y & m(k_y v_y - v_z)\\ m(v_z - k_x v_x) & -m k_y v_x\end{bmatrix}
    """
    return ca.vertcat(ca.horzcat(-1.0, 0.0),
                      ca.horzcat(0.0, -1.0),
                      ca.horzcat(m * k_x * v_y, m * (k_y * v_y - v_z)),
                      ca.horzcat(m * (v_z - k_x * v_x), -m * k_y * v_x))


def alip_velocity(m, z_H, k_x, k_y, x):
    r"""CoM velocity implied by the ALIP state on the slope plane (3.7), (3.10).

    .. math:: v_x = \frac{L_y}{m z_H},\quad v_y = -\frac{L_x}{m z_H},\quad v_z = k_x v_x + k_y v_y

    This is the end-of-step velocity ``v_eos`` the ALIP FMUs use in (4.12) when it is not measured.
    Returns ``(v_x, v_y, v_z)``.
    """
    v_x = x[3] / (m * z_H)
    v_y = -x[2] / (m * z_H)
    return v_x, v_y, k_x * v_x + k_y * v_y


def desired_momenta(m, z_H, g, T_s, v_x_des, v_y_des):
    r"""As :func:`models.alip.desired_momenta`:
    :math:`L^{y,des} = \frac{m z_H \ell T_s}{2\tanh(\ell T_s/2)} v_x^{des}`, :math:`L^{x,offset} = -(\dots) v_y^{des}`.
    """
    ell = ca.sqrt(g / z_H)
    gain = m * z_H * ell * T_s / (2.0 * ca.tanh(ell * T_s / 2.0))
    return gain * v_x_des, -gain * v_y_des


def desired_state(m, z_H, g, T_s, W, sigma, L_y_des, L_x_offset):
    r"""Desired pre-impact state (3.21) with the lateral shift of :func:`models.alip.desired_state` (4x1 SX)."""
    ell = ca.sqrt(g / z_H)
    th = ca.tanh(ell * T_s / 2.0)
    k = m * z_H * ell
    return ca.vertcat(th / k * L_y_des,
                      -0.5 * sigma * W - th / k * L_x_offset,
                      0.5 * sigma * k * W * th + L_x_offset,
                      L_y_des)
