"""Swing-foot references of the walking controller, (3.23)."""
from __future__ import annotations

import numpy as np

from .errors import ParameterError


def swing_z_coefficients(z0: float, D: float, z_cl: float, s_cl: float) -> tuple[float, float, float]:
    r"""Coefficients of the parabola :math:`z(s) = \beta_1 s^2 + \beta_2 s + \beta_3` of (3.23).

    Conditions: :math:`z(0) = z_0`, :math:`z(s_{cl}) = D + z_{cl}`, :math:`z(1) = D`, where
    :math:`D = k_x u_x + k_y u_y` is the height of the next contact on the slope. Solving,

    .. math::
        \beta_3 = z_0,\quad
        \beta_1 = -\frac{(1 - s_{cl})(D - z_0) + z_{cl}}{s_{cl}(1 - s_{cl})},\quad
        \beta_2 = D - z_0 - \beta_1 .
    """
    if not (0.0 < s_cl < 1.0):
        raise ParameterError(f"clearance phase s_cl must lie in (0, 1), got {s_cl!r}")
    b1 = -((1.0 - s_cl) * (D - z0) + z_cl) / (s_cl * (1.0 - s_cl))
    return b1, D - z0 - b1, z0


def swing_reference(s, p0, u, k_x: float = 0.0, k_y: float = 0.0, z_cl: float = 0.1,
                    s_cl: float = 0.5) -> np.ndarray:
    r"""Swing-foot position relative to the stance contact at phase ``s`` in [0, 1], (3.23).

    Phase ``s`` runs from 0 at the start of the step to 1 at the impact (the thesis prints
    :math:`s = (T_s - t)/T_s`, but (3.23) equals the initial outputs at ``s = 0``, so ``s = t/T_s`` is meant).

    .. math::
        p^{x,y}(s) = \tfrac12[(1 + \cos\pi s) p_0^{x,y} + (1 - \cos\pi s) u^{x,y}],\qquad
        p^z(s) = \beta_1 s^2 + \beta_2 s + \beta_3

    Parameters
    ----------
    s : float or array_like
        Phase.
    p0 : array_like, shape (3,)
        Swing-foot position at the start of the step, relative to the stance contact (m).
    u : array_like, shape (2,)
        Foot placement (m); the end height is ``D = k_x u_x + k_y u_y``.
    z_cl, s_cl : float
        Clearance above the end height (m) and its phase.

    Returns
    -------
    (..., 3) positions.
    """
    s = np.asarray(s, dtype=float)
    p0 = np.asarray(p0, dtype=float)
    u = np.asarray(u, dtype=float)
    D = k_x * u[0] + k_y * u[1]
    b1, b2, b3 = swing_z_coefficients(p0[2], D, z_cl, s_cl)
    c = np.cos(np.pi * s)
    x = 0.5 * ((1 + c) * p0[0] + (1 - c) * u[0])
    y = 0.5 * ((1 + c) * p0[1] + (1 - c) * u[1])
    z = b1 * s * s + b2 * s + b3
    return np.stack([x, y, z], axis=-1)
