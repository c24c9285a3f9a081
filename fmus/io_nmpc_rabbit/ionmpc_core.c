/* IO-NMPC of RABBIT, (A.12)-(A.18): Gauss-Newton SQP, condensed dense QP, solved by the shared dual active-set
 * solver (Goldfarb-Idnani, fmus/qp/dense_qp.c). Same algorithm as controllers/rabbit_ionmpc.py (IONMPC.solve,
 * qp_dual_active_set).
 * No allocation, no globals: everything lives in IonmpcWork. */
#include <math.h>
#include <string.h>

#include "ionmpc_core.h"
#include "model_functions.h"

#define NX IONMPC_NX
#define NU IONMPC_NU

typedef int (*node_fn)(const double *const *arg, double *const *res);   /* a generated mf_stage_* / mf_dyn_* */

/* Call a generated node function (stage: the QP data of one node; dyn: its IO-L step) with
 * (x, u, gait, gains, [dt, mu, u_max, z_min]). */
static void node_call(node_fn f, const double *x, const double *u, const IonmpcConfig *c, const double *prm,
                      double **res) {
    const double gains[2] = {c->Kp, c->Kd};
    const double *arg[5];
    arg[0] = x; arg[1] = u; arg[2] = c->gait; arg[3] = gains; arg[4] = prm;
    f(arg, res);
}

static void term_call(int left, const double *x, const IonmpcConfig *c, double **res) {
    const double *arg[2];
    arg[0] = x; arg[1] = c->gait;
    if (left) mf_term_left(arg, res); else mf_term_right(arg, res);
}

/* See ionmpc_core.h. A row counts as violated above 1e-11 (1 + max(|g|, |h|)) (the rows mix N and N m). */
int ionmpc_qp(IonmpcWork *w, int n, int m, int *changes) {
    int i, n_active;
    double scale = 0.0;
    DenseQpStructure st;
    for (i = 0; i < n; ++i) if (fabs(w->g[i]) > scale) scale = fabs(w->g[i]);
    for (i = 0; i < m; ++i) if (fabs(w->h[i]) > scale) scale = fabs(w->h[i]);
    st.n_diag = 0;
    st.row_prefix = w->rowlen;
    st.row_extra = NULL;
    st.factor = NULL;
    st.tol = DENSE_QP_TOL * (1.0 + scale);
    st.warm_direct = 0;
    return dense_qp_solve(&w->qp, n, m, w->H, w->g, w->G, w->h, &st, w->d, NULL, 0, 3 * (n + m), w->qp_active,
                          &n_active, changes) == DENSE_QP_OPTIMAL;
}

/* y = M x for M (rows x NX, column-major); each y_i summed over the columns in order */
static void matvec(const double *M, int rows, const double *x, double *y) {
    int i, l;
    for (i = 0; i < rows; ++i) y[i] = 0.0;
    for (l = 0; l < NX; ++l) {
        const double *Ml = M + rows * l, xl = x[l];
        for (i = 0; i < rows; ++i) y[i] += Ml[i] * xl;
    }
}

/* H += J' J (upper triangle of H, row stride ld), g += J' r for a block J (rows x ncol), stored row by row:
 * J_ij = Jk[j + NV i]. */
static void accumulate(IonmpcWork *w, int rows, int ncol, int ld) {
    int i, j, k;
    for (k = 0; k < ncol; ++k) {
        double *restrict Hk = w->H + (size_t)k * ld;
        const double *restrict Jk = w->Jk;
        double a[12], gv = 0.0;
        for (i = 0; i < rows; ++i) {
            a[i] = Jk[(size_t)i * IONMPC_NV + k];
            gv += a[i] * w->rk[i];
        }
        w->g[k] += gv;
        for (j = k; j < ncol; ++j) {
            double v = 0.0;
            for (i = 0; i < rows; ++i) v += Jk[(size_t)i * IONMPC_NV + j] * a[i];
            Hk[j] += v;
        }
    }
}

int ionmpc_solve(IonmpcWork *w, const IonmpcConfig *c, const double *x0, int left, int preview_k,
                 const double *pw, const double *u_warm, int n_warm, IonmpcResult *res) {
    const double prm[4] = {c->dt, c->mu, c->u_max, c->z_min};
    const double zero_u[NU] = {0.0, 0.0, 0.0, 0.0};
    double eta[8], Eta_x[8 * NX], s, sdot, xn[NX], A[NX * NX], B[NX * NU], cc[IONMPC_NCS];
    double Cx[IONMPC_NCS * NX], Cu[IONMPC_NCS * NU], e[4], Ex[4 * NX], Eu[4 * NU], zsw, Zx[NX], sk, tau[4];
    double lam[2], sq[8], L11, L21, L22;
    double *rs[15];
    int N, nv, it, k, i, j, l, m, qp_failed = 0, converged = 0;
    const int q_zero = c->q_y == 0.0 && c->q_dy == 0.0;   /* Q = 0: no eta rows */
    memset(res, 0, sizeof *res);
    rs[0] = eta; rs[1] = Eta_x; rs[2] = &s; rs[3] = &sdot;
    term_call(left, x0, c, rs);
    res->s = s;
    /* shrinking horizon (A.5.2): steps left to the impact at the current phase rate */
    N = 0;
    if (sdot > 0.0) {
        double n_left = floor((1.0 - s) / (sdot * c->dt));
        N = n_left < 1.0 ? 1 : (n_left > c->N ? c->N : (int)n_left);
    }
    res->horizon = N;
    nv = NU * N;
    for (k = 0; k < nv; ++k) w->U[k] = (u_warm != NULL && k < NU * n_warm) ? u_warm[k] : 0.0;
    /* (A.18) flags from the IO-L prediction */
    for (k = 0; k <= N; ++k) w->flags[k] = 0;
    if (c->swing_constraint && N > 0) {
        double x[NX], cd[IONMPC_NCS], et[8], ed[4], zz, ss, tt[4], ll[2];
        double *rd_[8];
        memcpy(x, x0, sizeof x);
        rd_[0] = xn; rd_[1] = cd; rd_[2] = et; rd_[3] = ed; rd_[4] = &zz; rd_[5] = &ss; rd_[6] = tt; rd_[7] = ll;
        for (k = 0; k < N; ++k) {
            node_call(left ? mf_dyn_left : mf_dyn_right, x, zero_u, c, prm, rd_);
            memcpy(x, xn, sizeof x);
            rs[0] = eta; rs[1] = Eta_x; rs[2] = &s; rs[3] = &sdot;
            term_call(left, x, c, rs);
            w->flags[k + 1] = (c->s_lo <= s && s <= c->s_hi);
        }
    }
    for (i = 0; i < 4; ++i) { sq[i] = sqrt(c->q_y); sq[4 + i] = sqrt(c->q_dy); }
    /* chol of the CARE solution P = [[Kp Kd, Kp], [Kp, Kd]] (times w_term), per output */
    L11 = sqrt(c->w_term * c->Kp * c->Kd);
    L21 = L11 > 0.0 ? c->w_term * c->Kp / L11 : 0.0;
    L22 = sqrt(fmax(c->w_term * c->Kd - L21 * L21, 0.0));
    it = 0;
    if (N > 0) {
        for (it = 1; it <= c->max_iter; ++it) {
            int nqp = 0, ncol;
            double dmax = 0.0, umax = 0.0;
            /* dx_k/dU (14 x 4N) in Sx, its successor in Sn; only the columns of u_0..u_{k-1} are read */
            double *Sx = w->Sx, *Sn = w->Sn;
            memcpy(w->X, x0, NX * sizeof(double));
            memset(w->H, 0, sizeof(double) * nv * nv);
            memset(w->g, 0, sizeof(double) * nv);
            m = 0;
            for (k = 0; k < N; ++k) {
                const double *xk = w->X + NX * k;
                rs[0] = xn; rs[1] = A; rs[2] = B; rs[3] = cc; rs[4] = Cx; rs[5] = Cu; rs[6] = eta; rs[7] = Eta_x;
                rs[8] = e; rs[9] = Ex; rs[10] = Eu; rs[11] = &zsw; rs[12] = Zx; rs[13] = &sk; rs[14] = tau;
                node_call(left ? mf_stage_left : mf_stage_right, xk, w->U + NU * k, c, prm, rs);
                ncol = NU * (k + 1);                   /* causality: x_k depends on u_0..u_{k-1} only */
                /* Per column j of dx_k/dU (S_j = 0 for the columns of u_k, by causality):
                 *   residual rows [sq .* Eta_x S_j; Ex S_j + Eu E_k] (Q = 0: the e rows only); the residual
                 *   sqrt(r) u_k has the Jacobian sqrt(r) E_k and is added directly (H_jj += r, g_j += r u_j);
                 *   inequality rows Cx S_j + Cu E_k <= -c, and -Zx S_j <= z - z_min (A.18) where flagged;
                 *   S_j <- A S_j + B E_k. */
                {
                    const int ne = q_zero ? 0 : 8, rows = ne + 4, swing = w->flags[k] && k > 0;
                    double *G0 = w->G + (size_t)m * nv;
                    for (j = 0; j < ncol; ++j) {
                        const double *S = Sx + (size_t)NX * j;
                        double *Snj = Sn + (size_t)NX * j;
                        double J[12], gc[IONMPC_NCS], ex[8], zv = 0.0;
                        if (j < NU * k) {
                            if (ne) {
                                matvec(Eta_x, 8, S, ex);
                                for (i = 0; i < 8; ++i) J[i] = sq[i] * ex[i];
                            }
                            matvec(Ex, 4, S, J + ne);
                            matvec(Cx, IONMPC_NCS, S, gc);
                            matvec(A, NX, S, Snj);
                            if (swing) for (l = 0; l < NX; ++l) zv += Zx[l] * S[l];
                        } else {
                            const int ju = j - NU * k;
                            for (i = 0; i < ne; ++i) J[i] = 0.0;
                            for (i = 0; i < 4; ++i) J[ne + i] = Eu[i + 4 * ju];
                            for (i = 0; i < IONMPC_NCS; ++i) gc[i] = Cu[i + IONMPC_NCS * ju];
                            memcpy(Snj, B + NX * ju, NX * sizeof(double));
                        }
                        for (i = 0; i < rows; ++i) w->Jk[(size_t)i * IONMPC_NV + j] = J[i];
                        for (i = 0; i < IONMPC_NCS; ++i) G0[(size_t)i * nv + j] = gc[i];
                        if (swing) G0[(size_t)IONMPC_NCS * nv + j] = -zv;
                    }
                    for (i = 0; i < ne; ++i) w->rk[i] = sq[i] * eta[i];
                    for (i = 0; i < 4; ++i) w->rk[ne + i] = e[i];
                    accumulate(w, rows, ncol, nv);
                    for (i = 0; i < NU; ++i) {
                        j = NU * k + i;
                        w->H[j + j * nv] += c->r;
                        w->g[j] += c->r * w->U[j];
                    }
                    for (i = 0; i < IONMPC_NCS; ++i, ++m) { w->rowlen[m] = ncol; w->h[m] = -cc[i]; }
                    if (swing) { w->rowlen[m] = ncol; w->h[m++] = zsw - c->z_min; }
                }
                /* x_{k+1} = xn (+ w at the preview node, (A.16)) */
                memcpy(w->X + NX * (k + 1), xn, NX * sizeof(double));
                if (preview_k == k + 1 && pw != NULL)
                    for (l = 0; l < NX; ++l) w->X[NX * (k + 1) + l] += pw[l];
                { double *t = Sx; Sx = Sn; Sn = t; }
            }
            /* terminal node */
            rs[0] = eta; rs[1] = Eta_x; rs[2] = &s; rs[3] = &sdot;
            term_call(left, w->X + NX * N, c, rs);
            if (w->flags[N]) {
                double *Gi = w->G + (size_t)m * nv;
                rs[0] = xn; rs[1] = A; rs[2] = B; rs[3] = cc; rs[4] = Cx; rs[5] = Cu; rs[6] = e + 0; rs[7] = Ex;
                {   /* z and Zx at x_N (stage outputs 11, 12; the rest is scratch) */
                    double et2[8], Et2[8 * NX], e2[4], Ex2[4 * NX], Eu2[4 * NU];
                    rs[6] = et2; rs[7] = Et2; rs[8] = e2; rs[9] = Ex2; rs[10] = Eu2; rs[11] = &zsw; rs[12] = Zx;
                    rs[13] = &sk; rs[14] = tau;
                    node_call(left ? mf_stage_left : mf_stage_right, w->X + NX * N, zero_u, c, prm, rs);
                }
                for (j = 0; j < nv; ++j) {
                    double v = 0.0;
                    for (l = 0; l < NX; ++l) v += Zx[l] * Sx[(size_t)NX * j + l];
                    Gi[j] = -v;
                }
                w->rowlen[m] = nv;
                w->h[m++] = zsw - c->z_min;
            }
            /* terminal residual kron(L, I4)' eta: rows a_i = L11 y_i + L21 dy_i, b_i = L22 dy_i */
            for (j = 0; j < nv; ++j) {
                const double *S = Sx + (size_t)NX * j;
                double ev[8];
                matvec(Eta_x, 8, S, ev);
                for (i = 0; i < 4; ++i) {
                    w->Jk[(size_t)i * IONMPC_NV + j] = L11 * ev[i] + L21 * ev[4 + i];
                    w->Jk[(size_t)(4 + i) * IONMPC_NV + j] = L22 * ev[4 + i];
                }
            }
            for (i = 0; i < 4; ++i) { w->rk[i] = L11 * eta[i] + L21 * eta[4 + i]; w->rk[4 + i] = L22 * eta[4 + i]; }
            accumulate(w, 8, nv, nv);
            for (k = 0; k < nv; ++k)                   /* the solver reads the lower triangle */
                for (j = k + 1; j < nv; ++j) w->H[j * nv + k] = w->H[k * nv + j];
            if (!ionmpc_qp(w, nv, m, &nqp)) { res->qp_iterations += nqp; qp_failed = 1; break; }
            res->qp_iterations += nqp;
            for (j = 0; j < nv; ++j) {
                w->U[j] += w->d[j];
                if (fabs(w->d[j]) > dmax) dmax = fabs(w->d[j]);
                if (fabs(w->U[j]) > umax) umax = fabs(w->U[j]);
            }
            if (dmax < c->tol * (1.0 + umax)) { converged = 1; break; }
        }
        if (it > c->max_iter) it = c->max_iter;
    } else {
        converged = 1;
    }
    if (qp_failed) for (j = 0; j < nv; ++j) w->U[j] = 0.0;
    {
        double cd[IONMPC_NCS], et[8], ed[4], zz, ss;
        double *rd_[8];
        rd_[0] = xn; rd_[1] = cd; rd_[2] = et; rd_[3] = ed; rd_[4] = &zz; rd_[5] = &ss; rd_[6] = tau; rd_[7] = lam;
        node_call(left ? mf_dyn_left : mf_dyn_right, x0, N > 0 ? w->U : zero_u, c, prm, rd_);
    }
    memcpy(res->tau, tau, sizeof tau);
    memcpy(res->lam, lam, sizeof lam);
    res->iterations = it;
    res->status = qp_failed ? 2 : (converged ? 0 : 1);
    return N;
}
