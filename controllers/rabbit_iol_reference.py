r"""numpy reference of the RABBIT IO-L controller (A.8)-(A.11), independent of the CasADi formulation.

The stance dynamics are solved here from the KKT system of (A.1)-(A.2),

.. math::

    \begin{bmatrix} D & -J_c^T \\ J_c & 0 \end{bmatrix}\begin{bmatrix}\ddot q \\ \lambda\end{bmatrix} =
    \begin{bmatrix} B u - C\dot q - G \\ -\dot J_c \dot q \end{bmatrix},

with numpy (LU), from the model's D, C q̇, G, J and J̇ q̇ only; the decoupling matrix and drift of (A.9) are
formed column by column.  Used by the FMU reference checks (``fmus/io_l_rabbit``) and by the IO-NMPC tests.
"""
from __future__ import annotations

import numpy as np

from models.hzd import PHASE_ROW, bezier, bezier_ds, bezier_dds
from models.rabbit_symbolic import RabbitModel, LEGS

STANCE_JOINTS = {"right": [3, 4, 5, 6], "left": [5, 6, 3, 4]}


def _kkt(rabbit: RabbitModel, q, dq, stance: str):
    D = rabbit.mass_matrix(q)
    h = rabbit.coriolis_vector(q, dq) + rabbit.gravity_vector(q)
    J = rabbit.contact_jacobian(q, stance)
    Jd = rabbit.contact_jacobian_dot_times_dq(q, dq, stance)
    K = np.zeros((9, 9))
    K[:7, :7], K[:7, 7:], K[7:, :7] = D, -J.T, J
    return K, np.concatenate([-h, -Jd])


def stance_accelerations(rabbit: RabbitModel, q, dq, u, stance: str):
    """``(ddq, lam)`` of (A.1)-(A.2) from the KKT system (numpy).

    Parameters
    ----------
    rabbit : RabbitModel
    q, dq : array_like, shape (7,)
        Floating state.
    u : array_like, shape (4,)
        Joint torques, N m.
    stance : {"right", "left"}

    Returns
    -------
    ddq : numpy.ndarray, shape (7,)
    lam : numpy.ndarray, shape (2,)
        Stance force, N.
    """
    K, r0 = _kkt(rabbit, q, dq, stance)
    sol = np.linalg.solve(K, r0 + np.concatenate([rabbit.B @ np.asarray(u, float), np.zeros(2)]))
    return sol[:7], sol[7:]


def affine_stance_dynamics(rabbit: RabbitModel, q, dq, stance: str):
    """``ddq = a + b u``, ``lam = la + lb u``: the drift and the input matrices, from one KKT factorisation.

    Parameters
    ----------
    rabbit : RabbitModel
    q, dq : array_like, shape (7,)
        Floating state.
    stance : {"right", "left"}

    Returns
    -------
    a : numpy.ndarray, shape (7,)
    b : numpy.ndarray, shape (7, 4)
    la : numpy.ndarray, shape (2,)
    lb : numpy.ndarray, shape (2, 4)
    """
    K, r0 = _kkt(rabbit, q, dq, stance)
    rhs = np.column_stack([r0, np.vstack([rabbit.B, np.zeros((2, 4))])])
    sol = np.linalg.solve(K, rhs)
    return sol[:7, 0], sol[:7, 1:], sol[7:, 0], sol[7:, 1:]


def iol_reference(rabbit: RabbitModel, q, dq, stance: str, alpha, theta_begin: float, theta_end: float,
                  Kp: float, Kd: float) -> dict:
    r"""IO-L torques (A.10) with :math:`v^L = -K_d\dot y - K_p y` (A.11).

    Parameters
    ----------
    rabbit : RabbitModel
    q, dq : array_like, shape (7,)
    stance : {"right", "left"}
    alpha : array_like, shape (4, M+1)
        Bezier coefficients, stance-relative rows.
    theta_begin, theta_end : float
        (A.7) constants, rad.
    Kp, Kd : float

    Returns
    -------
    dict
        ``u`` (4,) N m, ``y``, ``dy`` (4,), ``s``, ``lam`` (2,) N (stance force under ``u``), ``LgLfh`` (4, 4),
        ``Lf2h`` (4,).
    """
    if stance not in LEGS:
        raise ValueError(f"Invalid stance {stance!r}. Valid names: {list(LEGS)}")
    q, dq, alpha = np.asarray(q, float), np.asarray(dq, float), np.asarray(alpha, float)
    idx = STANCE_JOINTS[stance]
    H = np.zeros((4, 7))
    H[range(4), idx] = 1.0
    c = np.zeros(7)
    c[[2] + idx] = PHASE_ROW
    dth = theta_end - theta_begin
    s = (c @ q - theta_begin) / dth
    sdot = c @ dq / dth
    hd, dhd, ddhd = bezier(alpha, s), bezier_ds(alpha, s), bezier_dds(alpha, s)
    y = H @ q - hd
    dy = H @ dq - dhd * sdot
    Jy = H - np.outer(dhd, c) / dth
    a, b, la, lb = affine_stance_dynamics(rabbit, q, dq, stance)
    LgLf = Jy @ b
    Lf2 = Jy @ a - ddhd * sdot ** 2
    u = np.linalg.solve(LgLf, -Kd * dy - Kp * y - Lf2)
    lam = la + lb @ u
    return {"u": u, "y": y, "dy": dy, "s": float(s), "lam": lam, "LgLfh": LgLf, "Lf2h": Lf2}
