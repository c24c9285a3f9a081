"""Terminal costs of ALIP-MPC: DAREs of the 1-step and N-step periodic ALIP systems, (4.9)-(4.11).

The DARE is the cost-to-go of the *error dynamics* about the periodic orbit: with
``e_k = x_k - x_k^des`` and ``du_k = u_k - u_k^periodic`` the error obeys ``e_{k+1} = A_ip e_k + B_ip du_k``,
so ``R`` penalises the deviation of each foot placement from the orbit's periodic footstep, not the raw step.
"""
from __future__ import annotations

import numpy as np

from .errors import DareError


def _check(A, B, Q, R):
    A, B, Q, R = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R))
    n, m = B.shape
    for name, M, shape in (("A_ip", A, (n, n)), ("Q", Q, (n, n)), ("R", R, (m, m))):
        if M.shape != shape:
            raise ValueError(f"incompatible dimensions of {name}: expected {shape}, found {M.shape}")
    for name, M in (("Q", Q), ("R", R)):
        if not np.allclose(M, M.T, rtol=0, atol=1e-12 * max(1.0, np.abs(M).max())):
            raise ValueError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise DareError(f"R must be positive definite; its smallest eigenvalue is {np.linalg.eigvalsh(R).min():g}")
    return A, B, Q, R


def riccati_residual(P, A, B, Q, R) -> float:
    r"""Relative residual of (4.11), normalised by the size of its terms:

    .. math::
        \frac{\| A^T P A - A^T P B (R + B^T P B)^{-1} B^T P A + Q - P \|_F}
             {\|A^T P A\|_F + \|A^T P B (R + B^T P B)^{-1} B^T P A\|_F + \|Q\|_F + \|P\|_F}

    Normalising by the terms (not by ``P`` alone) makes the measure independent of how much the two large
    terms cancel: for the N-step lifted ALIP with a cheap input, ``A^T P A`` is ~1e8 times ``P``, and a
    residual relative to ``P`` alone would only measure floating-point cancellation.
    """
    A, B, Q, R = _check(A, B, Q, R)
    P = np.asarray(P, dtype=float)
    APB = A.T @ P @ B
    APA = A.T @ P @ A
    corr = APB @ np.linalg.solve(R + B.T @ P @ B, APB.T)
    res = APA - corr + Q - P
    scale = sum(np.linalg.norm(M) for M in (APA, corr, Q, P))
    return float(np.linalg.norm(res) / scale)


def lqr_gain(P, A, B, R) -> np.ndarray:
    r"""Optimal gain :math:`K = (R + B^T P B)^{-1} B^T P A` (the control is ``du = -K e``)."""
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def dare_control(A, B, Q, R) -> np.ndarray:
    """Stabilising solution of (4.11) by python-control's ``dare``.

    Raises
    ------
    DareError
        If (A_ip, B_ip) has no stabilising solution (e.g. an uncontrollable unstable mode).
    """
    import control

    A, B, Q, R = _check(A, B, Q, R)
    _require_stabilisable(A, B)
    try:
        P, _, _ = control.dare(A, B, Q, R)
    except Exception as exc:  # python-control raises several types for the same failure
        raise DareError(f"DARE (4.11) has no stabilising solution for the given A_ip, B_ip: {exc}") from None
    return _symmetrise(np.asarray(P))


def dare_doubling(A, B, Q, R, tol: float = 1e-15, max_iter: int = 200) -> np.ndarray:
    r"""Stabilising solution of (4.11) by the structured doubling algorithm (independent of python-control).

    Iterates :math:`A_{k+1} = A_k (I + G_k H_k)^{-1} A_k`,
    :math:`G_{k+1} = G_k + A_k (I + G_k H_k)^{-1} G_k A_k^T`,
    :math:`H_{k+1} = H_k + A_k^T H_k (I + G_k H_k)^{-1} A_k`, from :math:`A_0 = A`, :math:`G_0 = B R^{-1} B^T`,
    :math:`H_0 = Q`; :math:`H_k \to P` quadratically.
    """
    A, B, Q, R = _check(A, B, Q, R)
    _require_stabilisable(A, B)
    n = A.shape[0]
    Ak, G, H = A.copy(), B @ np.linalg.solve(R, B.T), Q.copy()
    I = np.eye(n)
    for _ in range(max_iter):
        W = np.linalg.inv(I + G @ H)
        A_next = Ak @ W @ Ak
        G_next = G + Ak @ W @ G @ Ak.T
        H_next = H + Ak.T @ H @ W @ Ak
        done = np.linalg.norm(H_next - H) <= tol * np.linalg.norm(H_next)
        Ak, G, H = A_next, _symmetrise(G_next), _symmetrise(H_next)
        if done:
            return H
    raise DareError(f"doubling iteration for (4.11) did not converge in {max_iter} iterations")


def _require_stabilisable(A, B) -> None:
    """PBH test: every eigenvalue with |lambda| >= 1 must be controllable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-12:
            M = np.hstack([A - lam * np.eye(n), B])
            if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.abs(M).max())) < n:
                raise DareError(f"DARE (4.11) has no stabilising solution: the mode with eigenvalue {lam:.6g} of "
                                f"A_ip is unstable and not controllable through B_ip")


def _symmetrise(P):
    return 0.5 * (P + P.T)


def periodic_terminal_cost(p, n_steps: int, Q, R, B=None, method: str = "control") -> np.ndarray:
    r"""Terminal cost :math:`Q_{term}` of ALIP-MPC for the ``n_steps``-periodic system, (4.9)-(4.11).

    Parameters
    ----------
    p : models.alip.AlipParams
    n_steps : int
        Period of the lifted system (1 for (4.9), 2 for (4.10), any N).
    Q : (4, 4) state penalty of (4.6).
    R : (2, 2) foot-placement penalty of (4.6), applied to each of the ``n_steps`` deviations.
    B : impact matrix or per-step list (default (3.12)).
    method : ``"control"`` (python-control) or ``"doubling"`` (independent).
    """
    from .alip import periodic_step_system

    A_ip, B_ip = periodic_step_system(p, n_steps, B)
    R_ip = np.kron(np.eye(n_steps), np.asarray(R, dtype=float))
    solver = {"control": dare_control, "doubling": dare_doubling}.get(method)
    if solver is None:
        raise ValueError(f"method must be 'control' or 'doubling', got {method!r}")
    return solver(A_ip, B_ip, Q, R_ip)


def unconstrained_mpc_first_move(A, B, Q, R, P, horizon: int, e0) -> np.ndarray:
    r"""First move of the finite-horizon unconstrained MPC with terminal cost ``P``, by batch least squares.

    .. math::
        \min_{u_0..u_{N-1}} \sum_{k=0}^{N-1} (e_k^T Q e_k + u_k^T R u_k) + e_N^T P e_N,\quad
        e_{k+1} = A e_k + B u_k

    solved by condensing (``e = S_x e_0 + S_u U``) and one linear solve, without any Riccati recursion, so
    that comparing it with the DARE gain is an independent test of Bellman's principle.
    """
    A, B, Q, R = _check(A, B, Q, R)
    n, m = B.shape
    N = int(horizon)
    Sx = np.zeros(((N + 1) * n, n))
    Su = np.zeros(((N + 1) * n, N * m))
    Ak = np.eye(n)
    for k in range(N + 1):
        Sx[k * n:(k + 1) * n] = Ak
        Ak = A @ Ak
    for k in range(1, N + 1):
        for j in range(k):
            Su[k * n:(k + 1) * n, j * m:(j + 1) * m] = np.linalg.matrix_power(A, k - 1 - j) @ B
    Qbar = np.kron(np.eye(N + 1), Q)
    Qbar[N * n:, N * n:] = P
    Rbar = np.kron(np.eye(N), R)
    # Least squares in square-root form: min || [Lq (Sx e0 + Su U); Lr U] ||, better conditioned than the
    # normal equations (Su holds powers of the unstable A up to A^(N-1)).
    Lq = np.linalg.cholesky(Qbar).T
    Lr = np.linalg.cholesky(Rbar).T
    M = np.vstack([Lq @ Su, Lr])
    rhs = -np.concatenate([Lq @ Sx @ np.asarray(e0, dtype=float), np.zeros(N * m)])
    U = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return U[:m]
