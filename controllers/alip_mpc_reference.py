"""Python reference implementation of ALIP-MPC (3.16)/(4.6) on the literal sampled form (3.14).

Independent of the C solver in ``controllers/qp``: the prediction is built by simulating
``models.alip.sampled_trajectory`` (3.14) at every ``dt`` sample (plus the post-impact sample), the terminal
cost by python-control's DARE, and the QP is solved by DAQP (a maintained dual active-set solver) and then
polished by one exact KKT solve on DAQP's active set. The problem is defined in :mod:`controllers.alip_mpc`.
"""
from __future__ import annotations

import numpy as np

from models import alip

from .alip_mpc import (STATUS_FALLBACK, STATUS_SLACK, STATUS_SOLVED, AlipMpcConfig, MpcInput, MpcResult,
                       desired_sequence, impact_matrices, terminal_cost, validate_input)


class QPData:
    """``min 1/2 z^T H z + f^T z + c  s.t.  lo <= A z <= hi`` with ``z = [u_0..u_{N-1}, slacks]``."""

    def __init__(self, H, f, c, A, lo, hi, n_u):
        self.H, self.f, self.c, self.A, self.lo, self.hi, self.n_u = H, f, c, A, lo, hi, n_u

    def objective(self, z) -> float:
        return float(0.5 * z @ self.H @ z + self.f @ z + self.c)

    def violation(self, z) -> float:
        Az = self.A @ z
        return float(max(0.0, np.max(Az - self.hi), np.max(self.lo - Az)))


class AlipMpcReference:
    """ALIP-MPC solved in Python (the reference of ``alip_mpc.fmu``).

    Parameters
    ----------
    cfg : AlipMpcConfig

    Examples
    --------
    >>> from controllers.alip_mpc import load_config, MpcInput
    >>> mpc = AlipMpcReference(load_config("cassie"))
    >>> r = mpc.solve(MpcInput(x=[0.05, -0.1, 0.0, 5.0], t_in_step=0.1, stance=1, v_x_des=0.3))
    """

    def __init__(self, cfg: AlipMpcConfig):
        self.cfg = cfg
        self.P = terminal_cost(cfg)
        self.A_dt, self.n_dt = alip.sampled_step_matrices(cfg.p, cfg.dt)

    # -- problem construction ----------------------------------------------------------------------------
    def _prediction(self, x0, Bs):
        """Affine maps ``pre[j] = c + M u`` of the pre-impact states j = 0..N (cost) and of the constraint samples
        of each step (post-impact, then every dt of (3.14) up to the next impact)."""
        N, nd = self.cfg.N_s, self.n_dt

        Abar = alip.transition(self.cfg.p, self.cfg.p.T_s)

        def run(U):
            X = alip.sampled_trajectory(self.cfg.p, x0, U, self.cfg.dt, np.array(Bs))
            # pre-impact states for the cost by the exact step map (equal to X[::nd] up to the rounding that
            # N_dt products of A_dt accumulate, which the terminal weight would amplify)
            pre = [np.asarray(x0, dtype=float)]
            for j in range(N):
                pre.append(Abar @ (pre[-1] + Bs[j] @ U[j]))
            pre = np.array(pre)                                             # (N+1, 4)
            samples = np.stack([np.vstack([X[j * nd] + Bs[j] @ U[j], X[j * nd + 1:(j + 1) * nd + 1]])
                                for j in range(N)])                         # (N, nd+1, 4)
            return pre, samples

        pre0, smp0 = run(np.zeros((N, 2)))
        Mpre = np.zeros((N + 1, 4, 2 * N))
        Msmp = np.zeros(smp0.shape + (2 * N,))
        for k in range(2 * N):
            U = np.zeros(2 * N)
            U[k] = 1.0
            pre, smp = run(U.reshape(N, 2))
            Mpre[..., k] = pre - pre0
            Msmp[..., k] = smp - smp0
        return pre0, Mpre, smp0, Msmp

    def build(self, inp: MpcInput, soft: bool, endpoints_only: bool = False) -> tuple[QPData, dict]:
        """The QP of one solve. ``endpoints_only`` keeps only the post-impact and pre-impact samples of each
        step (the C core's exact reduction; used to show that it leaves the solution unchanged)."""
        cfg, N = self.cfg, self.cfg.N_s
        terrain = validate_input(cfg, inp)
        x0 = alip.predict_end_of_step(cfg.p, inp.x, max(cfg.p.T_s - inp.t_in_step, 0.0))  # (3.13)
        xdes, uper = desired_sequence(cfg, inp.stance, inp.v_x_des, inp.v_y_des)    # (3.21)
        Bs = impact_matrices(cfg, inp, x0, terrain, xdes)                           # (3.12)/(4.12)
        pre0, Mpre, smp0, Msmp = self._prediction(x0, Bs)
        nu, ns = 2 * N, (5 * N if soft else 0)
        n = nu + ns
        H = np.zeros((n, n))
        f = np.zeros(n)
        c = 0.0
        for j in range(1, N + 1):                                    # state cost at step transitions
            W = cfg.Q if j < N else self.P
            e0 = pre0[j] - xdes[j]
            M = Mpre[j]
            H[:nu, :nu] += 2.0 * M.T @ W @ M
            f[:nu] += 2.0 * M.T @ W @ e0
            c += float(e0 @ W @ e0)
        if cfg.form == "digit":                                      # (4.6): R on u_j - u_j^per
            for j in range(N):
                sl = slice(2 * j, 2 * j + 2)
                H[sl, sl] += 2.0 * cfg.R
                f[sl] += -2.0 * cfg.R @ uper[j]
                c += float(uper[j] @ cfg.R @ uper[j])
        for j in range(N):                                           # (4.13) slack penalties
            for k in range(5 if soft else 0):
                H[nu + 5 * j + k, nu + 5 * j + k] = 2.0 * cfg.S[k]
        rows, lo, hi = [], [], []

        def add(coef_u, const, lower, upper, slack=None):
            row = np.zeros(n)
            row[:nu] = coef_u
            l, h = lower - const, upper - const
            if slack is None:
                rows.append(row), lo.append(l), hi.append(h)
                return
            # a <= g + ... with a shared slack: g - lam <= upper and g + lam >= lower
            r1 = row.copy()
            r1[slack] = -1.0
            rows.append(r1), lo.append(-np.inf), hi.append(h)
            r2 = row.copy()
            r2[slack] = 1.0
            rows.append(r2), lo.append(l), hi.append(np.inf)

        sides = np.array([-inp.stance * (-1) ** j for j in range(N)])  # (4.14): side of the swing foot at impact j
        for j in range(N):
            kx, ky, mu = terrain[j]
            sx = alip.slip_bounds(mu, kx, cfg.p.z_H)
            sy = alip.slip_bounds(mu, ky, cfg.p.z_H)
            sl = (lambda k: nu + 5 * j + k) if soft else (lambda k: None)
            for i in ((0, smp0.shape[1] - 1) if endpoints_only else range(smp0.shape[1])):
                gx, gy = Msmp[j, i, 0], Msmp[j, i, 1]
                cx, cy = smp0[j, i, 0], smp0[j, i, 1]
                if soft:
                    add(gx, cx, cfg.x_com_min, cfg.x_com_max, sl(0))
                    add(gx, cx, sx[0], sx[1], sl(1))
                else:
                    add(gx, cx, max(cfg.x_com_min, sx[0]), min(cfg.x_com_max, sx[1]))
                add(gy, cy, sy[0], sy[1], sl(2))
            ex = np.zeros(nu)
            ex[2 * j] = 1.0
            add(ex, 0.0, cfg.u_x_min, cfg.u_x_max, sl(3))
            ey = np.zeros(nu)
            ey[2 * j + 1] = sides[j]
            add(ey, 0.0, cfg.u_y_min, cfg.u_y_max, sl(4))
        for j in range(N):                                           # slack limits (lambda >= 0 is implied)
            for k in range(5 if soft else 0):
                row = np.zeros(n)
                row[nu + 5 * j + k] = 1.0
                rows.append(row), lo.append(-np.inf), hi.append(cfg.slack_max[k])
        qp = QPData(H, f, c, np.array(rows), np.array(lo), np.array(hi), nu)
        P = self.P

        def objective(z):
            # (3.16)/(4.6) as a sum of squares: accurate also where the optimum is near zero
            z = np.asarray(z, dtype=float)
            u = z[:nu]
            val = 0.0
            for j in range(1, N + 1):
                e = pre0[j] + Mpre[j] @ u - xdes[j]
                val += float(e @ (cfg.Q if j < N else P) @ e)
            if cfg.form == "digit":
                du = u.reshape(N, 2) - uper
                val += float(np.einsum("ja,ab,jb->", du, cfg.R, du))
            if soft:
                val += float(np.sum(np.tile(cfg.S, N) * z[nu:] ** 2))
            return val

        qp.objective = objective
        return qp, dict(x0=x0, xdes=xdes, uper=uper, B=Bs, sides=sides, terrain=terrain)

    # -- solving -----------------------------------------------------------------------------------------
    @staticmethod
    def solve_qp(qp: QPData):
        """DAQP, then an exact KKT solve on its active set. Returns ``(z, ok, iterations, multipliers)``."""
        import daqp

        big = 1e30
        hi = np.where(np.isfinite(qp.hi), qp.hi, big)
        lo = np.where(np.isfinite(qp.lo), qp.lo, -big)
        z, _, flag, info = daqp.solve(qp.H, qp.f, qp.A, hi, lo, np.zeros(len(hi), dtype=np.int32),
                                      primal_tol=1e-10, dual_tol=1e-12, iter_limit=5000)
        if flag not in (1, 2):
            return None, False, int(info.get("iterations", 0)), None
        lam = np.asarray(info["lam"], dtype=float)
        z = np.asarray(z, dtype=float)
        act = np.flatnonzero(lam != 0.0)
        if act.size:
            Az = qp.A[act] @ z
            b = np.where(np.abs(Az - hi[act]) < np.abs(Az - lo[act]), hi[act], lo[act])
            zp = AlipMpcReference._equality_qp(qp.H, qp.f, qp.A[act], b)
            if zp is not None and qp.violation(zp) <= 1e-11 and qp.objective(zp) <= qp.objective(z):
                z = zp
        else:
            z = np.linalg.solve(qp.H, -qp.f)
        return z, True, int(info.get("iterations", 0)), lam

    @staticmethod
    def _equality_qp(H, f, A, b):
        """Minimiser of ``1/2 z'Hz + f'z`` on ``A z = b`` by the null-space method (QR of ``A'``), with two
        steps of iterative refinement: better conditioned than one solve with the full KKT matrix when the
        slack penalties make ``H`` span eight orders of magnitude."""
        k, n = A.shape
        Qf, Rf = np.linalg.qr(A.T, mode="complete")
        if k and np.min(np.abs(np.diag(Rf[:k, :k]))) <= 1e-12 * np.max(np.abs(Rf)):
            return None
        Q1, Q2 = Qf[:, :k], Qf[:, k:]
        zp = Q1 @ np.linalg.solve(Rf[:k, :k].T, b)
        Hr = Q2.T @ H @ Q2
        z = zp.copy()
        for _ in range(3):
            g = H @ z + f
            if Q2.shape[1]:
                z = z - Q2 @ np.linalg.solve(Hr, Q2.T @ g)
            z = z + Q1 @ np.linalg.solve(Rf[:k, :k].T, b - A @ z)
        return z

    def solve(self, inp: MpcInput) -> MpcResult:
        """One MPC solve with the slack policy and status of :mod:`controllers.alip_mpc`."""
        cfg, N = self.cfg, self.cfg.N_s
        iters = 0
        if cfg.slack_policy == 0:
            qp, meta = self.build(inp, soft=False)
            z, ok, it, _ = self.solve_qp(qp)
            iters += it
            if ok:
                U = z[:2 * N].reshape(N, 2)
                return MpcResult(U[0].copy(), U, np.zeros((N, 5)), STATUS_SOLVED, qp.objective(z), iters)
        qps, meta = self.build(inp, soft=True)
        z, ok, it, _ = self.solve_qp(qps)
        iters += it
        if ok:
            U = z[:2 * N].reshape(N, 2)
            lam = np.maximum(z[2 * N:].reshape(N, 5), 0.0)
            status = STATUS_SLACK if (cfg.slack_policy == 0 or lam.max() > cfg.slack_tol) else STATUS_SOLVED
            return MpcResult(U[0].copy(), U, lam, status, qps.objective(z), iters)
        return self.fallback(inp, iters)

    def fallback(self, inp: MpcInput, iters: int = 0) -> MpcResult:
        """Status 2: the unconstrained minimiser clipped to the outer foot-placement box."""
        cfg, N = self.cfg, self.cfg.N_s
        qp, meta = self.build(inp, soft=False)
        z = np.linalg.solve(qp.H, -qp.f)
        U = z.reshape(N, 2).copy()
        U[:, 0] = np.clip(U[:, 0], cfg.u_x_min - cfg.slack_max[3], cfg.u_x_max + cfg.slack_max[3])
        s = meta["sides"]
        U[:, 1] = s * np.clip(s * U[:, 1], cfg.u_y_min - cfg.slack_max[4], cfg.u_y_max + cfg.slack_max[4])
        return MpcResult(U[0].copy(), U, np.zeros((N, 5)), STATUS_FALLBACK, qp.objective(U.ravel()), iters)

    def unconstrained(self, inp: MpcInput) -> np.ndarray:
        """Minimiser of the cost without constraints, (N_s, 2)."""
        qp, _ = self.build(inp, soft=False)
        return np.linalg.solve(qp.H, -qp.f).reshape(self.cfg.N_s, 2)
