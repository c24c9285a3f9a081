r"""Input-output NMPC (IO-NMPC) of RABBIT, thesis (A.12)-(A.18): formulation, SQP solver, IPOPT reference.

Problem (A.12), for the current stance leg, horizon ``N`` (shrunk near impact, A.5.2), step ``dt``:

.. math::

    \min_{u_0..u_{N-1}} \sum_{k=0}^{N-1}\Big[\eta_k^T Q\,\eta_k + u_k^T R\,u_k + \lVert\ddot y_k - v^L_k\rVert^2\Big]
        + \eta_N^T Q_{term}\,\eta_N, \qquad \eta_k = [y_k; \dot y_k]

    x_{k+1} = x_k + \Delta T\, f(x_k, \tau_k) \;(+\, w \text{ at } k = k_{t_d},\ \text{(A.16)}), \qquad
    \tau_k = (L_gL_fh)^{-1}\big[u_k + v^L_k - L_f^2h\big] \;\;\text{(the } v_k \text{ of (A.12))}

    \lambda_k = \lambda(x_k, \tau_k) \;\text{(A.12)}, \qquad |\lambda^x_k| \le \mu\,\lambda^z_k \;\text{(A.17.1)}, \qquad
    |\tau_k| \le u_{max} \;\text{(A.17.2)}, \qquad z_{sw}(x_k) \ge z_{min} \text{ if } s_k \in [0.45, 0.6] \;\text{(A.18)}

Choices where the thesis leaves freedom (documented in ``docs/rabbit_control.md``):

* ``x = (q, dq)`` floating (14), the stance foot held by (A.2); ``f`` is (A.1)-(A.2) solved for
  :math:`\ddot q`.  ``u_k`` is the correction of the output acceleration: by (A.9),
  :math:`\ddot y_k = v^L_k + u_k`, so ``u = 0`` is IO-L and the term :math:`\lVert\ddot y_k - v^L_k\rVert^2` is
  computed from (A.9) at the node.
* The reference :math:`\hat x_k` is the point of the gait surface with the phase and phase rate of
  :math:`x_k`, so :math:`x_k - \hat x_k` reduces to the output errors :math:`\eta_k`; ``Q`` (8x8) weighs them.
* :math:`Q_{term}` solves the CARE of the output dynamics :math:`\ddot y = w` with
  :math:`Q_\eta = \mathrm{diag}(K_p^2, K_d^2 - 2K_p)\otimes I_4`, ``R = I``: the weights for which the LQR gain
  *is* the PD pair of (A.11).  It is scaled by ``w_term``.
* Shrinking horizon: ``N_eff = min(N, max(1, floor((1 - s_0) / (sdot_0 dt))))`` (time to the impact at the
  current phase rate; at least one node, so the constraints on node 0 hold up to the impact); a non-positive
  phase rate (``N_eff = 0``) returns IO-L.
* (A.17.1) is imposed twice per node: on :math:`\lambda(x_k, \tau_k)` and on :math:`\lambda(x^e_k, \tau_k)`, the
  force at the end of the zero-order hold of :math:`\tau_k` (the FMU holds its torque until the next sample),
  :math:`x^e_k = x_k + \tfrac{\Delta T}{2}[f(x_k, \tau_k) + f(x_{k+1}, \tau_k)]` (Heun; the dynamics stay
  forward Euler).  Near touchdown the stance force changes within a few ms; with the cone at the nodes only, the
  plant's demand between samples reached 1.37 (1 kHz) to 1.87 (5 ms) on the R9 run; with the hold end imposed
  (Euler) 0.905, (Heun) 0.90005 at ``dt`` = 1 ms.  The hold-end rows assume the FMU's communication step is ``dt``.
* The (A.18) flags ``s_k in [0.45, 0.6]`` are fixed before the solve from the IO-L prediction (``u = 0``),
  so the NLP is smooth and the same for every solver.

Solvers: :class:`IONMPC` is a Gauss-Newton SQP on the condensed problem (single shooting: the dynamics are
eliminated by forward simulation; the QP is dense, 4N variables) with a dual active-set QP
(:func:`qp_dual_active_set`, Goldfarb-Idnani, mirrored in C in ``fmus/io_nmpc_rabbit``); :func:`ipopt_reference`
solves the same NLP by multiple shooting with CasADi + IPOPT, for the tests; :func:`qp_interior_point` is an
independent QP solver (primal-dual interior point) for the tests of the QP.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from controllers.rabbit_iol import N_GAIT, STANCE_JOINTS, _phase_terms, gait_parameters
from models.rabbit_symbolic import RabbitModel, NQ, NU, LEGS

__all__ = ["NMPCSettings", "stage_functions", "IONMPC", "qp_dual_active_set", "qp_interior_point", "ipopt_reference",
           "terminal_weight", "NX", "NC_STAGE"]

NX = 2 * NQ
"""State dimension (q, dq)."""
NC_STAGE = 12
"""Inequalities per stage: friction 2 (A.17.1) at t_k, torque 8 (A.17.2), friction 2 at the end of the hold
(the predicted x_{k+1} under tau_k); plus 1 swing-height row (A.18) when flagged."""
N_PRM = 4
"""Stage parameter vector: [dt, mu, u_max, z_min]."""


@dataclass
class NMPCSettings:
    """Weights, limits and solver options of (A.12).

    Attributes
    ----------
    N : int
        Horizon (before shrinking).
    dt : float
        Forward-Euler step, s.
    mu : float
        Friction coefficient of (A.17.1).
    u_max : float
        Torque limit of (A.17.2), N m.
    z_min : float
        Swing-foot height bound of (A.18), m above the stance foot; applied where ``s_lo <= s_k <= s_hi``.
    s_lo, s_hi : float
        Phase window of (A.18).
    swing_constraint : bool
        Enable (A.18).
    q_y, q_dy : float
        Diagonal of ``Q`` on ``y`` and ``dy``.
    r : float
        Diagonal of ``R``.
    w_term : float
        Scale of ``Q_term`` (0 disables the terminal cost).
    max_iter : int
        SQP iterations (1 = real-time iteration).
    tol : float
        SQP stop: max |step| in u.
    """

    N: int = 10
    dt: float = 5e-3
    mu: float = 10.0
    u_max: float = 1e4
    z_min: float = 0.08
    s_lo: float = 0.45
    s_hi: float = 0.6
    swing_constraint: bool = False
    q_y: float = 0.0
    q_dy: float = 0.0
    r: float = 1e-2
    w_term: float = 1.0
    max_iter: int = 20
    tol: float = 1e-8


def terminal_weight(Kp: float, Kd: float) -> np.ndarray:
    r"""CARE solution :math:`Q_{term}` (8x8, ordering ``[y (4); dy (4)]``) of the output dynamics under (A.11).

    .. math::

        A = \begin{bmatrix}0&1\\0&0\end{bmatrix},\; B = \begin{bmatrix}0\\1\end{bmatrix},\;
        Q_\eta = \mathrm{diag}(K_p^2, K_d^2 - 2K_p),\; R = 1 \;\Rightarrow\; K_{LQR} = [K_p, K_d]

    The solution is closed-form, :math:`P = \begin{bmatrix}K_pK_d & K_p\\ K_p & K_d\end{bmatrix}` (the (1,1),
    (1,2) and (2,2) entries of the CARE give :math:`p_{12} = K_p`, :math:`p_{22} = K_d`, :math:`p_{11} =
    p_{12}p_{22}`); ``tests/test_rabbit_ionmpc.py`` checks it against scipy's CARE solver.

    Parameters
    ----------
    Kp, Kd : float
        PD gains of (A.11); ``Kd^2 >= 2 Kp``.

    Returns
    -------
    numpy.ndarray, shape (8, 8)
    """
    q2 = Kd * Kd - 2 * Kp
    if q2 < 0:
        raise ValueError(f"Kd^2 - 2 Kp = {q2} < 0: the PD pair is not LQR-optimal for any Q (damping < 1/sqrt 2)")
    P = np.array([[Kp * Kd, Kp], [Kp, Kd]])
    return np.kron(P, np.eye(4))


def stage_functions(rabbit: RabbitModel | None = None) -> dict:
    """CasADi Functions of one stage (and the terminal node) for each stance leg.

    Parameters
    ----------
    rabbit : RabbitModel, optional

    Returns
    -------
    dict
        ``stage[leg](x, u, gait, gains, prm) -> (xn, A, B, c, Cx, Cu, eta, Eta_x, e, Ex, Eu, z, Zx, s, tau)`` and
        ``term[leg](x, gait) -> (eta, Eta_x, s, sdot)``, with ``prm = [dt, mu, u_max, z_min]``.
    """
    rabbit = rabbit or RabbitModel.from_toml()
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    gp = ca.SX.sym("gait", N_GAIT)
    gains = ca.SX.sym("gains", 2)
    prm = ca.SX.sym("prm", N_PRM)
    dt, mu, umax, zmin = prm[0], prm[1], prm[2], prm[3]
    q, dq = x[:NQ], x[NQ:]
    tau_sym = ca.SX.sym("tau", NU)
    out = {"stage": {}, "term": {}}
    for leg in LEGS:
        swing = LEGS[1 - LEGS.index(leg)]
        idx = [2] + STANCE_JOINTS[leg]
        H = np.zeros((5, NQ))
        H[range(5), idx] = 1.0
        ddq_t, lam_t = rabbit.stance_dynamics_fun[leg](q, dq, tau_sym)
        a = ca.substitute(ddq_t, tau_sym, ca.DM.zeros(NU))
        b = ca.jacobian(ddq_t, tau_sym)
        s, sdot, hd, dhd, ddhd, c, dth = _phase_terms(gp, ca.mtimes(H, q), ca.mtimes(H, dq))
        Hj = ca.DM(H[1:])
        y = ca.mtimes(Hj, q) - hd
        dy = ca.mtimes(Hj, dq) - dhd * sdot
        Jy = Hj - ca.mtimes(dhd, ca.mtimes(c, ca.DM(H))) / dth
        LgLf = ca.mtimes(Jy, b)
        Lf2 = ca.mtimes(Jy, a) - ddhd * sdot ** 2
        vL = -gains[1] * dy - gains[0] * y                        # (A.11)
        tau = ca.solve(LgLf, u + vL - Lf2)                        # v_k of (A.12)
        ddq, lam = rabbit.stance_dynamics_fun[leg](q, dq, tau)    # (A.1)-(A.2), lambda of (A.12)
        ydd = Lf2 + ca.mtimes(LgLf, tau)                          # (A.9)
        e = ydd - vL                                              # ||ydd - vL||^2 term of (A.12)
        xn = x + dt * ca.vertcat(dq, ddq)                         # forward Euler
        # (A.17.1) also at the end of the hold: the FMU holds tau_k (zero-order hold) until the next sample, while
        # the stance force keeps changing with the state; lam_end is the force at the end of the hold under the
        # same tau_k, the state predicted by Heun's rule (exact timing when the FMU's communication step is dt)
        ddq_e, _ = rabbit.stance_dynamics_fun[leg](xn[:NQ], xn[NQ:], tau)
        x_end = x + 0.5 * dt * (ca.vertcat(dq, ddq) + ca.vertcat(xn[NQ:], ddq_e))   # Heun: second order in dt
        _, lam_end = rabbit.stance_dynamics_fun[leg](x_end[:NQ], x_end[NQ:], tau)
        cons = ca.vertcat(lam[0] - mu * lam[1], -lam[0] - mu * lam[1], tau - umax, -tau - umax,
                          lam_end[0] - mu * lam_end[1], -lam_end[0] - mu * lam_end[1])
        eta = ca.vertcat(y, dy)
        z = rabbit.foot_position_fun[swing](q)[1] - rabbit.foot_position_fun[leg](q)[1]
        ins = [x, u, gp, gains, prm]
        names = ["x", "u", "gait", "gains", "prm"]
        out["stage"][leg] = ca.Function(
            f"ionmpc_stage_{leg}", ins,
            [xn, ca.jacobian(xn, x), ca.jacobian(xn, u), cons, ca.jacobian(cons, x), ca.jacobian(cons, u),
             eta, ca.jacobian(eta, x), e, ca.jacobian(e, x), ca.jacobian(e, u), z, ca.jacobian(z, x), s, tau],
            names, ["xn", "A", "B", "c", "Cx", "Cu", "eta", "Eta_x", "e", "Ex", "Eu", "z", "Zx", "s", "tau"],
            {"cse": True})
        out["term"][leg] = ca.Function(f"ionmpc_term_{leg}", [x, gp], [eta, ca.jacobian(eta, x), s, sdot],
                                       ["x", "gait"], ["eta", "Eta_x", "s", "sdot"], {"cse": True})
        out["dynamics"] = out.get("dynamics", {})
        out["dynamics"][leg] = ca.Function(f"ionmpc_dyn_{leg}", ins, [xn, cons, eta, e, z, s, tau, lam], names,
                                           ["xn", "c", "eta", "e", "z", "s", "tau", "lam"], {"cse": True})
    return out


# ------------------------------------------------------------------------------------------------------------
# Dense QP: primal-dual interior point (Mehrotra predictor-corrector); the independent QP solver of the tests
# ------------------------------------------------------------------------------------------------------------
def _polish(H, g, G, h, d, z, t, scale):
    r"""Equality-constrained re-solve on the interior point's active set :math:`A = \{i: z_i > t_i\}`.

    .. math::

        S z_A = -G_A H^{-1} g - h_A, \quad S = G_A H^{-1} G_A^T, \qquad d = -H^{-1}(g + G_A^T z_A)

    accepted when :math:`z_A \ge 0` and :math:`G d \le h + 10^{-9}\,\mathrm{scale}`; it makes the solution
    exact to the conditioning of the KKT system instead of the interior point's stopping tolerance.
    """
    act = np.flatnonzero(z > t)
    Lh = np.linalg.cholesky(H)
    Hg = scipy.linalg.cho_solve((Lh, True), g)
    if act.size == 0:
        dp, zp = -Hg, np.zeros_like(z)
    else:
        GA = G[act]
        HGt = scipy.linalg.cho_solve((Lh, True), GA.T)
        S = GA @ HGt
        try:
            Ls = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:            # dependent active rows: keep the interior-point solution
            return d, z
        zA = scipy.linalg.cho_solve((Ls, True), -GA @ Hg - h[act])
        if zA.min() < 0.0:
            return d, z
        dp = -Hg - HGt @ zA
        zp = np.zeros_like(z)
        zp[act] = zA
    if (G @ dp - h).max() > 1e-9 * scale:
        return d, z
    return dp, zp


def qp_interior_point(H, g, G, h, tol: float = 1e-9, max_iter: int = 60):
    r"""Solve :math:`\min \tfrac12 d^THd + g^Td` s.t. :math:`Gd \le h` (H positive definite).

    Primal-dual interior point with slacks ``t = h - G d > 0`` and multipliers ``z > 0``; each iteration solves
    :math:`(H + G^T T^{-1} Z G)\Delta d = \dots` by Cholesky (Mehrotra predictor-corrector, step to 0.99 of the
    boundary), then :func:`_polish` on the active set.

    Parameters
    ----------
    H : numpy.ndarray, shape (n, n)
    g : numpy.ndarray, shape (n,)
    G : numpy.ndarray, shape (m, n)
    h : numpy.ndarray, shape (m,)
    tol : float
        Stop when residuals and mean complementarity are below ``tol (1 + max(|g|, |h|))``.
    max_iter : int

    Returns
    -------
    d, z : numpy.ndarray
        Primal solution and multipliers.
    iterations : int
    converged : bool
    """
    n, m = H.shape[0], G.shape[0]
    d = np.zeros(n)
    if m == 0:
        return np.linalg.solve(H, -g), np.zeros(0), 0, True
    t = np.maximum(h - G @ d, 1.0)
    z = np.ones(m)
    gn2 = np.sum(G * G, axis=1)
    hmax = float(np.max(np.diag(H)))
    for it in range(1, max_iter + 1):
        rd = H @ d + g + G.T @ z
        rp = G @ d + t - h
        mu = t @ z / m
        scale = 1.0 + max(np.max(np.abs(g)), np.max(np.abs(h)))
        if max(np.max(np.abs(rd)), np.max(np.abs(rp))) < tol * scale and mu < tol * scale:
            d, z = _polish(H, g, G, h, d, z, t, scale)
            return d, z, it - 1, True
        W = z / t
        if not np.all(np.isfinite(W)):         # slacks underflowed: (numerically) infeasible QP
            return d, z, it, False
        # inactive rows (z/t -> 0) below 1e-10 of H's diagonal are left out of the Newton matrix only (the
        # residuals stay exact; the polish makes the result exact); as in ionmpc_core.c
        Wk = np.where(W * gn2 < 1e-10 * hmax, 0.0, W)
        try:
            L = np.linalg.cholesky(H + G.T @ (Wk[:, None] * G))
        except np.linalg.LinAlgError:
            # ill-conditioned near the solution (z/t spans ~1e30): accept an iterate that is already accurate,
            # otherwise the multipliers diverge (numerically infeasible QP)
            ok = max(np.max(np.abs(rd)), np.max(np.abs(rp))) < 1e-9 * scale and mu < 1e-9 * scale
            if ok:
                d, z = _polish(H, g, G, h, d, z, t, scale)
            return d, z, it, ok

        def solve(rc):
            rhs = -rd - G.T @ ((z * rp - rc) / t)
            if not np.all(np.isfinite(rhs)):
                raise FloatingPointError
            dd = scipy.linalg.cho_solve((L, True), rhs)
            dt_ = -rp - G @ dd
            dz = (-rc - z * dt_) / t
            return dd, dt_, dz

        def max_step(v, dv):
            neg = dv < 0
            return min(1.0, np.min(-v[neg] / dv[neg])) if np.any(neg) else 1.0

        try:
            with np.errstate(all="ignore"):
                dd, dt_, dz = solve(t * z)
                a_aff = min(max_step(t, dt_), max_step(z, dz))
                mu_aff = (t + a_aff * dt_) @ (z + a_aff * dz) / m
                sigma = (mu_aff / mu) ** 3
                dd, dt_, dz = solve(t * z + dt_ * dz - sigma * mu)
        except FloatingPointError:              # (numerically) infeasible QP
            return d, z, it, False
        a = min(1.0, 0.99 * min(max_step(t, dt_), max_step(z, dz)))
        d, t, z = d + a * dd, t + a * dt_, z + a * dz
    return d, z, max_iter, False


# ------------------------------------------------------------------------------------------------------------
# Dense QP: dual active set (Goldfarb-Idnani), the QP of IONMPC and of the FMU
# ------------------------------------------------------------------------------------------------------------
QP_FEASIBILITY = 1e-11
"""Primal stop of :func:`qp_dual_active_set`: violation below ``QP_FEASIBILITY (1 + max(|g|, |h|))``."""
QP_DEPENDENCE = 1e-10
"""A violated row whose part outside the span of the active rows is at most ``QP_DEPENDENCE`` of its norm (in the
``J``-coordinates) is taken as dependent on them (``QP_DEP`` of fmus/qp/dense_qp.c)."""


def _givens(a: float, b: float):
    """``(c, s, r)`` with ``c a + s b = r``, ``c b - s a = 0``."""
    r = math.sqrt(a * a + b * b)
    return a / r, b / r, r


def qp_dual_active_set(H, g, G, h, max_changes: int | None = None):
    r"""Solve :math:`\min \tfrac12 d^THd + g^Td` s.t. :math:`Gd \le h` (H positive definite), Goldfarb-Idnani.

    Dual active-set method (Goldfarb & Idnani 1983, "A numerically stable dual method for solving strictly convex
    quadratic programs"): start at the unconstrained minimum :math:`-H^{-1}g`; add the most violated row
    :math:`a_p`, moving the primal along :math:`-J_2J_2^Ta_p` (which keeps the active rows) and the active
    multipliers along :math:`-R^{-1}J_1^Ta_p` while :math:`z_p` grows; if an active multiplier reaches zero first
    its row is dropped (partial step) and the step repeated.  :math:`H^{-1} = JJ^T` with :math:`J = L^{-T}Q`,
    :math:`J_1^TN_A = R` upper triangular, both updated by Givens rotations.  Every iterate is dual feasible; the
    first primal feasible one (violation below ``QP_FEASIBILITY (1 + max(|g|, |h|))``) is the solution, exact
    on its active set.  ``J`` is formed only once a row is violated.  The same algorithm, the same decisions
    (tolerances, dependence test, order of additions and removals) as the FMUs' shared C solver
    ``fmus/qp/dense_qp.c`` as ionmpc_core.c calls it; the rotations there are written differently, so the two
    agree to rounding.

    Parameters
    ----------
    H, g, G, h : numpy.ndarray
        The problem, as in :func:`qp_interior_point`.
    max_changes : int, optional
        Active-set changes (additions + removals) before giving up; default ``3 (n + m)``.

    Returns
    -------
    d, z : numpy.ndarray
        Primal solution and multipliers (shape (m,), zero off the active set).
    changes : int
        Active-set changes.
    ok : bool
        False if H is not positive definite, the QP is infeasible or ``max_changes`` did not suffice.
    """
    n, m = H.shape[0], G.shape[0]
    max_changes = 3 * (n + m) if max_changes is None else max_changes
    scale = 1.0 + max(float(np.max(np.abs(g))), float(np.max(np.abs(h))) if m else 0.0)
    z = np.zeros(m)
    try:
        L = np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return np.zeros(n), z, 0, False
    d = -scipy.linalg.cho_solve((L, True), g)
    J = None
    R = np.zeros((n, n))
    act: list[int] = []
    zA = np.zeros(n)
    active = np.zeros(m, bool)
    changes = 0
    while True:
        if m == 0:
            return d, z, changes, True
        v = G @ d - h
        v[active] = -np.inf
        p = int(np.argmax(v))
        if not v[p] > QP_FEASIBILITY * scale:
            z[act] = zA[:len(act)]
            return d, z, changes, True
        if J is None:
            J = scipy.linalg.solve_triangular(L, np.eye(n), lower=True).T      # L^-T
        ap, zp = G[p], 0.0
        while True:
            changes += 1
            if changes > max_changes:
                return d, z, changes, False
            q = len(act)
            dv = J.T @ ap
            n2, nd = float(dv[q:] @ dv[q:]), float(dv @ dv)
            pdir = J[:, q:] @ dv[q:]                                            # primal direction J2 J2' a_p
            r = scipy.linalg.solve_triangular(R[:q, :q], dv[:q]) if q else np.zeros(0)   # dual R^-1 J1' a_p
            t1, l = math.inf, -1
            for i in range(q):                        # partial step: the first multiplier to reach zero
                if r[i] > 0.0 and zA[i] / r[i] < t1:
                    t1, l = zA[i] / r[i], i
            independent = n2 > QP_DEPENDENCE ** 2 * nd                         # full step: a_p becomes active
            t2 = float(ap @ d - h[p]) / n2 if independent else math.inf
            t = min(t1, t2)
            if not math.isfinite(t):                  # a_p in the span of the active rows with r <= 0: infeasible
                return d, z, changes, False
            if math.isfinite(t2):
                d = d - t * pdir
            zA[:q] -= t * r
            zp += t
            if t2 <= t1:                              # add p: rotate dv[q:] onto dv[q], from the bottom
                for k in range(n - 1, q, -1):
                    if dv[k] == 0.0:
                        continue
                    c, s, dv[k - 1] = _givens(dv[k - 1], dv[k])
                    dv[k] = 0.0
                    J[:, k - 1], J[:, k] = c * J[:, k - 1] + s * J[:, k], c * J[:, k] - s * J[:, k - 1]
                R[:q + 1, q] = dv[:q + 1]
                act.append(p)
                zA[q] = zp
                active[p] = True
                break
            zA[l] = 0.0                               # drop l: delete column l of R, re-triangularize
            active[act.pop(l)] = False
            zA[l:q - 1] = zA[l + 1:q].copy()
            R[:, l:q - 1] = R[:, l + 1:q].copy()
            R[:, q - 1] = 0.0
            for j in range(l, q - 1):
                if R[j + 1, j] == 0.0:
                    continue
                c, s, _ = _givens(R[j, j], R[j + 1, j])
                R[j, j:q - 1], R[j + 1, j:q - 1] = (c * R[j, j:q - 1] + s * R[j + 1, j:q - 1],
                                                    c * R[j + 1, j:q - 1] - s * R[j, j:q - 1])
                R[j + 1, j] = 0.0
                J[:, j], J[:, j + 1] = c * J[:, j] + s * J[:, j + 1], c * J[:, j + 1] - s * J[:, j]


# ------------------------------------------------------------------------------------------------------------
# Gauss-Newton SQP on the condensed problem
# ------------------------------------------------------------------------------------------------------------
class IONMPC:
    r"""IO-NMPC (A.12) solved by Gauss-Newton SQP with a dense dual active-set QP (the algorithm of the FMU).

    Parameters
    ----------
    settings : NMPCSettings
    rabbit : RabbitModel, optional
    functions : dict, optional
        Output of :func:`stage_functions` (to share between instances).
    """

    def __init__(self, settings: NMPCSettings, rabbit: RabbitModel | None = None, functions: dict | None = None):
        self.settings = settings
        self.fun = functions or stage_functions(rabbit)
        self.u_warm = None

    def horizon(self, x0, leg, gp) -> int:
        """Shrinking horizon (A.5.2): steps left to the impact at the current phase rate.

        Parameters
        ----------
        x0 : array_like, shape (14,)
        leg : {"right", "left"}
            Stance leg.
        gp : array_like, shape (26,)
            Gait parameter vector.

        Returns
        -------
        int
            ``min(N, max(1, floor((1 - s0) / (sdot0 dt))))``, or 0 if the phase rate is not positive.
        """
        st = self.settings
        _, _, s, sdot = (np.asarray(v, float).ravel() for v in self.fun["term"][leg](x0, gp))
        if not sdot[0] > 0:
            return 0
        return int(min(st.N, max(1, math.floor((1.0 - s[0]) / (sdot[0] * st.dt)))))

    def _prm(self):
        st = self.settings
        return np.array([st.dt, st.mu, st.u_max, st.z_min])

    def swing_flags(self, x0, leg, gp, gains, N) -> np.ndarray:
        """(A.18) flags of the nodes k = 1..N from the IO-L prediction (u = 0).

        Parameters
        ----------
        x0 : array_like, shape (14,)
        leg : {"right", "left"}
        gp : array_like, shape (26,)
            Gait parameter vector.
        gains : array_like, shape (2,)
            ``[Kp, Kd]``.
        N : int
            Horizon.

        Returns
        -------
        numpy.ndarray of bool, shape (N + 1,)
        """
        st = self.settings
        flags = np.zeros(N + 1, dtype=bool)
        if not st.swing_constraint:
            return flags
        x = np.asarray(x0, float)
        prm = self._prm()
        for k in range(N):
            x = np.asarray(self.fun["dynamics"][leg](x, np.zeros(NU), gp, gains, prm)[0]).ravel()
            s = float(self.fun["term"][leg](x, gp)[2])
            flags[k + 1] = st.s_lo <= s <= st.s_hi
        return flags

    def solve(self, x0, leg: str, gait, Kp: float, Kd: float, u_init=None, preview=None) -> dict:
        """First torque of (A.12) at state ``x0`` = (q, dq) (14,).

        Parameters
        ----------
        x0 : array_like, shape (14,)
        leg : {"right", "left"}
            Stance leg.
        gait : Gait or array_like
            Gait or its parameter vector (:func:`controllers.rabbit_iol.gait_parameters`).
        Kp, Kd : float
        u_init : array_like, shape (N_eff, 4), optional
            Warm start (default: the shifted previous solution, else zeros).
        preview : tuple (k_td, w), optional
            (A.16): add ``w`` (14,) to the dynamics defect of node ``k_td``.

        Returns
        -------
        dict
            ``tau`` (4,), ``u`` (N_eff, 4), ``N`` (N_eff), ``iterations``, ``qp_iterations``, ``converged``,
            ``status`` (0 converged, 1 iteration limit, 2 QP failed and IO-L returned), ``X`` (N_eff+1, 14),
            ``flags``.
        """
        st = self.settings
        gp = gait_parameters(gait) if hasattr(gait, "alpha") else np.asarray(gait, float)
        gains = np.array([Kp, Kd])
        x0 = np.asarray(x0, float)
        N = self.horizon(x0, leg, gp)
        prm = self._prm()
        if N == 0:
            r = self.fun["dynamics"][leg](x0, np.zeros(NU), gp, gains, prm)
            return {"tau": np.asarray(r[6]).ravel(), "u": np.zeros((0, NU)), "N": 0, "iterations": 0,
                    "qp_iterations": 0, "converged": True, "status": 0, "X": x0[None, :], "flags": np.zeros(1, bool)}
        flags = self.swing_flags(x0, leg, gp, gains, N)
        if u_init is not None:
            U = np.array(u_init, float).reshape(-1, NU)[:N]
            U = np.vstack([U, np.zeros((N - U.shape[0], NU))])
        else:
            U = np.zeros((N, NU))
        L11 = math.sqrt(st.w_term * Kp * Kd)
        L21 = st.w_term * Kp / L11 if L11 > 0 else 0.0
        L22 = math.sqrt(max(st.w_term * Kd - L21 * L21, 0.0))
        Lp = np.kron(np.array([[L11, 0.0], [L21, L22]]), np.eye(4))     # chol of w_term * terminal_weight
        sq = np.sqrt(np.r_[np.full(4, st.q_y), np.full(4, st.q_dy)])
        nU = NU * N
        total_qp = 0
        converged = qp_failed = False
        for it in range(1, st.max_iter + 1):
            X = np.zeros((N + 1, NX))
            X[0] = x0
            Sx = np.zeros((NX, nU))               # dx_k / dU
            res, jac, Gc, hc = [], [], [], []
            for k in range(N):
                o = [np.asarray(v, float) for v in self.fun["stage"][leg](X[k], U[k], gp, gains, prm)]
                xn, A, B, c, Cx, Cu, eta, Ex_eta, e, Ex, Eu, z, Zx = (o[0].ravel(), o[1], o[2], o[3].ravel(),
                                                                      o[4], o[5], o[6].ravel(), o[7],
                                                                      o[8].ravel(), o[9], o[10], o[11], o[12])
                Ek = np.zeros((NU, nU))
                Ek[:, NU * k:NU * (k + 1)] = np.eye(NU)
                res += [sq * eta, e]                  # and sqrt(r) u_k, added to Hq and g below
                jac += [sq[:, None] * (Ex_eta @ Sx), Ex @ Sx + Eu @ Ek]
                Gc.append(Cx @ Sx + Cu @ Ek)
                hc.append(-c)
                if flags[k] and k > 0:
                    Gc.append(-(Zx @ Sx))
                    hc.append(np.array([np.asarray(z).item() - st.z_min]))
                X[k + 1] = xn
                if preview is not None and preview[0] == k + 1:
                    X[k + 1] = X[k + 1] + np.asarray(preview[1], float)
                Sx = A @ Sx + B @ Ek
            eta, Eta_x, _, _ = (np.asarray(v, float) for v in self.fun["term"][leg](X[N], gp))
            if flags[N]:
                o = self.fun["dynamics"][leg](X[N], np.zeros(NU), gp, gains, prm)
                Zx = np.asarray(self.fun["stage"][leg](X[N], np.zeros(NU), gp, gains, prm)[12])
                Gc.append(-(Zx @ Sx))
                hc.append(np.array([np.asarray(o[4]).item() - st.z_min]))
            res.append(Lp.T @ eta.ravel())
            jac.append(Lp.T @ (Eta_x @ Sx))
            r = np.concatenate(res)
            J = np.vstack(jac)
            Hq = J.T @ J + st.r * np.eye(nU)          # the residual sqrt(r) u_k: Jacobian sqrt(r) E_k
            g = J.T @ r + st.r * U.ravel()
            G = np.vstack(Gc)
            h = np.concatenate(hc)
            d, _, nqp, ok = qp_dual_active_set(Hq, g, G, h)
            total_qp += nqp
            if not ok:
                qp_failed = True
                break
            U = U + d.reshape(N, NU)
            if np.max(np.abs(d)) < st.tol * (1.0 + np.max(np.abs(U))):
                converged = True
                break
        if qp_failed:                         # fall back to IO-L (status 2)
            U = np.zeros((N, NU))
        o = self.fun["dynamics"][leg](x0, U[0], gp, gains, prm)
        self.u_warm = np.vstack([U[1:], U[-1:]])
        status = 2 if qp_failed else (0 if converged else 1)
        return {"tau": np.asarray(o[6]).ravel(), "u": U, "N": N, "iterations": it, "qp_iterations": total_qp,
                "converged": converged, "status": status, "X": X, "flags": flags}


# ------------------------------------------------------------------------------------------------------------
# CasADi + IPOPT reference: the same NLP by multiple shooting
# ------------------------------------------------------------------------------------------------------------
def ipopt_reference(fun: dict, settings: NMPCSettings, x0, leg: str, gp, Kp: float, Kd: float, N: int,
                    flags, preview=None, tol: float = 1e-12, _cache: dict = {}):
    """Solve (A.12) with IPOPT (multiple shooting: states and controls are variables, Euler defects are
    equality constraints).  The solver is cached per (leg, N, flags, weights).

    Parameters
    ----------
    fun : dict
        Output of :func:`stage_functions`.
    settings : NMPCSettings
    x0 : array_like, shape (14,)
    leg : {"right", "left"}
    gp : array_like, shape (26,)
        Gait parameter vector.
    Kp, Kd : float
    N : int
        Horizon (after shrinking).
    flags : array_like of bool, shape (N + 1,)
        (A.18) nodes.
    preview : tuple (k_td, w), optional
        (A.16).
    tol : float
        IPOPT tolerance.

    Returns
    -------
    U : numpy.ndarray, shape (N, 4)
    tau0 : numpy.ndarray, shape (4,)
        First torque, N m.
    stats : dict
        IPOPT statistics.
    """
    st = settings
    key = (leg, N, tuple(bool(f) for f in flags), st.q_y, st.q_dy, st.r, st.w_term, preview is not None)
    prm = np.array([st.dt, st.mu, st.u_max, st.z_min])
    if key not in _cache:
        X = ca.MX.sym("X", NX, N + 1)
        U = ca.MX.sym("U", NU, N)
        xin = ca.MX.sym("x0", NX)
        gpp = ca.MX.sym("gp", N_GAIT)
        gn = ca.MX.sym("gains", 2)
        pp = ca.MX.sym("prm", N_PRM)
        Pm = ca.MX.sym("P", 8, 8)
        w = ca.MX.sym("w", NX)
        dyn = fun["dynamics"][leg]
        J = 0
        g, lbg, ubg = [X[:, 0] - xin], [np.zeros(NX)], [np.zeros(NX)]
        Qd = ca.DM(np.r_[np.full(4, st.q_y), np.full(4, st.q_dy)])
        for k in range(N):
            xn, c, eta, e, z, s, tau, _ = dyn(X[:, k], U[:, k], gpp, gn, pp)
            J += ca.dot(Qd * eta, eta) + st.r * ca.sumsqr(U[:, k]) + ca.sumsqr(e)
            defect = X[:, k + 1] - xn
            if preview is not None and k + 1 == preview[0]:
                defect = defect - w                                # (A.16)
            g += [defect, c]
            lbg += [np.zeros(NX), np.full(NC_STAGE, -np.inf)]
            ubg += [np.zeros(NX), np.zeros(NC_STAGE)]
            if flags[k] and k > 0:
                g.append(z)
                lbg.append([st.z_min])
                ubg.append([np.inf])
        eta_N = fun["term"][leg](X[:, N], gpp)[0]
        J += ca.mtimes([eta_N.T, Pm, eta_N])
        if flags[N]:
            g.append(dyn(X[:, N], ca.DM.zeros(NU), gpp, gn, pp)[4])
            lbg.append([st.z_min])
            ubg.append([np.inf])
        nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "p": ca.vertcat(xin, gpp, gn, pp, ca.vec(Pm), w),
               "f": J, "g": ca.vertcat(*g)}
        solver = ca.nlpsol("ionmpc_ipopt", "ipopt", nlp, {"expand": True,
            "ipopt.tol": tol, "ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500,
            "ipopt.acceptable_iter": 0, "ipopt.hessian_approximation": "exact"})
        _cache[key] = (solver, np.concatenate([np.concatenate([np.ravel(v) for v in lbg])]),
                       np.concatenate([np.ravel(v) for v in ubg]))
    solver, lbg, ubg = _cache[key]
    P = st.w_term * terminal_weight(Kp, Kd)
    w = np.zeros(NX) if preview is None else np.asarray(preview[1], float)
    # initial guess: IO-L rollout
    x = np.asarray(x0, float)
    Xg = [x]
    for k in range(N):
        x = np.asarray(fun["dynamics"][leg](x, np.zeros(NU), gp, [Kp, Kd], prm)[0]).ravel()
        if preview is not None and k + 1 == preview[0]:
            x = x + w
        Xg.append(x)
    z0 = np.concatenate([np.concatenate(Xg), np.zeros(NU * N)])
    sol = solver(x0=z0, p=np.concatenate([x0, gp, [Kp, Kd], prm, P.ravel(order="F"), w]), lbg=lbg, ubg=ubg)
    zs = np.asarray(sol["x"]).ravel()
    U = zs[NX * (N + 1):].reshape(N, NU)
    tau = np.asarray(fun["dynamics"][leg](x0, U[0], gp, [Kp, Kd], prm)[6]).ravel()
    return U, tau, solver.stats()
