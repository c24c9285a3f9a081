/* IO-NMPC of RABBIT, (A.12)-(A.18): Gauss-Newton SQP, condensed dense QP, primal-dual interior point.
 * Same algorithm, same order of operations as controllers/rabbit_ionmpc.py (IONMPC.solve, qp_interior_point).
 * No allocation, no globals: everything lives in IonmpcWork. */
#include <math.h>
#include <string.h>

#include "ionmpc_core.h"
#include "model_functions.h"

#define NX IONMPC_NX
#define NU IONMPC_NU

typedef void (*stage_fn)(const double **arg, double **res);

static void stage_call(int left, const double *x, const double *u, const IonmpcConfig *c, const double *prm,
                       double **res) {
    const double gains[2] = {c->Kp, c->Kd};
    const double *arg[5];
    arg[0] = x; arg[1] = u; arg[2] = c->gait; arg[3] = gains; arg[4] = prm;
    if (left) mf_stage_left(arg, res); else mf_stage_right(arg, res);
}

static void dyn_call(int left, const double *x, const double *u, const IonmpcConfig *c, const double *prm,
                     double **res) {
    const double gains[2] = {c->Kp, c->Kd};
    const double *arg[5];
    arg[0] = x; arg[1] = u; arg[2] = c->gait; arg[3] = gains; arg[4] = prm;
    if (left) mf_dyn_left(arg, res); else mf_dyn_right(arg, res);
}

static void term_call(int left, const double *x, const IonmpcConfig *c, double **res) {
    const double *arg[2];
    arg[0] = x; arg[1] = c->gait;
    if (left) mf_term_left(arg, res); else mf_term_right(arg, res);
}

/* In-place Cholesky of the n x n (column-major) matrix A, lower factor; returns 0 if not positive definite. */
static int chol(double *A, int n) {
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double s = A[j + j * n];
        for (k = 0; k < j; ++k) s -= A[j + k * n] * A[j + k * n];
        if (!(s > 0.0) || !isfinite(s)) return 0;
        s = sqrt(s);
        A[j + j * n] = s;
        for (i = j + 1; i < n; ++i) {
            double v = A[i + j * n];
            for (k = 0; k < j; ++k) v -= A[i + k * n] * A[j + k * n];
            A[i + j * n] = v / s;
        }
    }
    return 1;
}

static void chol_solve(const double *L, int n, double *b) {
    int i, k;
    for (i = 0; i < n; ++i) {
        double v = b[i];
        for (k = 0; k < i; ++k) v -= L[i + k * n] * b[k];
        b[i] = v / L[i + i * n];
    }
    for (i = n - 1; i >= 0; --i) {
        double v = b[i];
        for (k = i + 1; k < n; ++k) v -= L[k + i * n] * b[k];
        b[i] = v / L[i + i * n];
    }
}

static double max_step(const double *v, const double *dv, int m) {
    double a = 1.0;
    int i;
    for (i = 0; i < m; ++i)
        if (dv[i] < 0.0 && -v[i] / dv[i] < a) a = -v[i] / dv[i];
    return a;
}

/* Newton direction of the primal-dual system for the complementarity right-hand side rc. */
static void ip_direction(IonmpcWork *w, int n, int m) {
    int i, j;
    for (j = 0; j < n; ++j) w->dd[j] = -w->rd[j];
    for (i = 0; i < m; ++i) {
        const double c = (w->z[i] * w->rp[i] - w->rc[i]) / w->t[i];
        const double *Gi = w->G + (size_t)i * IONMPC_NV;
        const int len = w->rowlen[i];
        for (j = 0; j < len; ++j) w->dd[j] -= Gi[j] * c;
    }
    chol_solve(w->K, n, w->dd);
    for (i = 0; i < m; ++i) {
        const double *Gi = w->G + (size_t)i * IONMPC_NV;
        const int len = w->rowlen[i];
        double gd = 0.0;
        for (j = 0; j < len; ++j) gd += Gi[j] * w->dd[j];
        w->dtt[i] = -w->rp[i] - gd;
        w->dz[i] = (-w->rc[i] - w->z[i] * w->dtt[i]) / w->t[i];
    }
}

/* Equality-constrained re-solve on the active set A = {i: z_i > t_i} (controllers/rabbit_ionmpc.py: _polish):
 * S z_A = -G_A H^-1 g - h_A, S = G_A H^-1 G_A', d = -H^-1 (g + G_A' z_A); kept if z_A >= 0 and G d <= h + 1e-9
 * scale. It makes the QP solution exact to the conditioning of the KKT system. */
static void polish(IonmpcWork *w, int n, int m, double scale) {
    int i, j, k, na = 0;
    for (i = 0; i < m; ++i) if (w->z[i] > w->t[i]) w->act[na++] = i;
    if (na > n) return;
    for (j = 0; j < n; ++j) for (k = 0; k < n; ++k) w->Lh[j + k * n] = w->H[j + k * IONMPC_NV];
    if (!chol(w->Lh, n)) return;
    for (j = 0; j < n; ++j) w->tmp[j] = w->g[j];
    chol_solve(w->Lh, n, w->tmp);                                  /* H^-1 g */
    for (k = 0; k < na; ++k) {                                     /* HGt(:, k) = H^-1 G_A(k, :)' */
        const double *Gi = w->G + (size_t)w->act[k] * IONMPC_NV;
        double *c = w->HGt + (size_t)k * n;
        for (j = 0; j < n; ++j) c[j] = j < w->rowlen[w->act[k]] ? Gi[j] : 0.0;
        chol_solve(w->Lh, n, c);
    }
    for (i = 0; i < na; ++i) {                                     /* S (na x na) in K, and its rhs */
        const double *Gi = w->G + (size_t)w->act[i] * IONMPC_NV;
        const int len = w->rowlen[w->act[i]];
        double r = -w->h[w->act[i]];
        for (j = 0; j < len; ++j) r -= Gi[j] * w->tmp[j];
        w->zA[i] = r;
        for (k = 0; k <= i; ++k) {
            const double *c = w->HGt + (size_t)k * n;
            double v = 0.0;
            for (j = 0; j < len; ++j) v += Gi[j] * c[j];
            w->K[i + k * na] = v;
        }
    }
    if (na > 0) {
        if (!chol(w->K, na)) return;
        chol_solve(w->K, na, w->zA);
        for (i = 0; i < na; ++i) if (w->zA[i] < 0.0) return;
    }
    for (j = 0; j < n; ++j) {
        double v = -w->tmp[j];
        for (k = 0; k < na; ++k) v -= w->HGt[j + (size_t)k * n] * w->zA[k];
        w->dp[j] = v;
    }
    for (i = 0; i < m; ++i) {
        const double *Gi = w->G + (size_t)i * IONMPC_NV;
        double v = -w->h[i];
        for (j = 0; j < w->rowlen[i]; ++j) v += Gi[j] * w->dp[j];
        if (v > 1e-9 * scale) return;
    }
    memcpy(w->d, w->dp, sizeof(double) * n);
    for (i = 0; i < m; ++i) w->z[i] = 0.0;
    for (k = 0; k < na; ++k) w->z[w->act[k]] = w->zA[k];
}

int ionmpc_qp(IonmpcWork *w, int n, int m, double tol, int max_iter, int *iterations) {
    int i, j, k, it;
    double scale = 0.0, hmax = 0.0;
    for (j = 0; j < n; ++j) { w->d[j] = 0.0; if (fabs(w->g[j]) > scale) scale = fabs(w->g[j]); }
    for (i = 0; i < m; ++i) if (fabs(w->h[i]) > scale) scale = fabs(w->h[i]);
    scale += 1.0;
    for (i = 0; i < m; ++i) { w->t[i] = w->h[i] > 1.0 ? w->h[i] : 1.0; w->z[i] = 1.0; }
    for (j = 0; j < n; ++j) if (w->H[j + j * IONMPC_NV] > hmax) hmax = w->H[j + j * IONMPC_NV];
    for (i = 0; i < m; ++i) {                         /* squared row norms of G */
        const double *Gi = w->G + (size_t)i * IONMPC_NV;
        double v = 0.0;
        for (j = 0; j < w->rowlen[i]; ++j) v += Gi[j] * Gi[j];
        w->tmpm[i] = v;
    }
    for (it = 1; it <= max_iter; ++it) {
        double res = 0.0, mu = 0.0, a_aff, mu_aff = 0.0, sigma, a;
        for (j = 0; j < n; ++j) {                     /* rd = H d + g + G' z */
            double v = w->g[j];
            for (k = 0; k < n; ++k) v += w->H[j + k * IONMPC_NV] * w->d[k];
            w->rd[j] = v;
        }
        for (i = 0; i < m; ++i) {
            const double *Gi = w->G + (size_t)i * IONMPC_NV;
            const int len = w->rowlen[i];
            double gd = 0.0;
            for (j = 0; j < len; ++j) { w->rd[j] += Gi[j] * w->z[i]; gd += Gi[j] * w->d[j]; }
            w->rp[i] = gd + w->t[i] - w->h[i];
            mu += w->t[i] * w->z[i];
        }
        mu /= m;
        for (j = 0; j < n; ++j) if (fabs(w->rd[j]) > res) res = fabs(w->rd[j]);
        for (i = 0; i < m; ++i) if (fabs(w->rp[i]) > res) res = fabs(w->rp[i]);
        if (res < tol * scale && mu < tol * scale) { polish(w, n, m, scale); *iterations = it - 1; return 1; }
        /* K = H + G' diag(z/t) G (lower triangle used) */
        for (j = 0; j < n; ++j) for (k = 0; k < n; ++k) w->K[j + k * n] = w->H[j + k * IONMPC_NV];
        /* rows come in runs of equal length (one run per node): add each run as one block G_r' W_r G_r, so
         * that K is swept once per node instead of once per row */
        for (i = 0; i < m;) {
            const int len = w->rowlen[i];
            int r0 = i, nr, q;
            double wr[16];
            const double *Gr[16];
            while (i < m && w->rowlen[i] == len && i - r0 < 16) ++i;
            nr = 0;
            for (q = r0; q < i; ++q) {
                const double wi = w->z[q] / w->t[q];
                /* an (inactive, z/t -> 0) row whose weight is below 1e-10 of K's diagonal is left out of the
                 * Newton matrix only (the residuals stay exact; the final polish makes the result exact) */
                if (wi * w->tmpm[q] < 1e-10 * hmax) continue;
                wr[nr] = wi;
                Gr[nr++] = w->G + (size_t)q * IONMPC_NV;
            }
            if (nr == 0) continue;
            for (k = 0; k < len; ++k) {
                double *Kk = w->K + (size_t)k * n;
                double gk[16];
                for (q = 0; q < nr; ++q) gk[q] = wr[q] * Gr[q][k];
                for (j = k; j < len; ++j) {
                    double v = 0.0;
                    for (q = 0; q < nr; ++q) v += Gr[q][j] * gk[q];
                    Kk[j] += v;
                }
            }
        }
        if (!chol(w->K, n)) {
            /* ill-conditioned near the solution (z/t spans ~1e30): accept an iterate that is already accurate,
             * otherwise the multipliers diverge (numerically infeasible QP) */
            *iterations = it;
            if (res < 1e-9 * scale && mu < 1e-9 * scale) { polish(w, n, m, scale); return 1; }
            return 0;
        }
        for (i = 0; i < m; ++i) w->rc[i] = w->t[i] * w->z[i];          /* predictor */
        ip_direction(w, n, m);
        a_aff = max_step(w->t, w->dtt, m);
        { double b = max_step(w->z, w->dz, m); if (b < a_aff) a_aff = b; }
        for (i = 0; i < m; ++i) mu_aff += (w->t[i] + a_aff * w->dtt[i]) * (w->z[i] + a_aff * w->dz[i]);
        mu_aff /= m;
        sigma = pow(mu_aff / mu, 3);
        for (i = 0; i < m; ++i) w->rc[i] = w->t[i] * w->z[i] + w->dtt[i] * w->dz[i] - sigma * mu;   /* corrector */
        ip_direction(w, n, m);
        a = max_step(w->t, w->dtt, m);
        { double b = max_step(w->z, w->dz, m); if (b < a) a = b; }
        a = 0.99 * a; if (a > 1.0) a = 1.0;
        for (j = 0; j < n; ++j) w->d[j] += a * w->dd[j];
        for (i = 0; i < m; ++i) { w->t[i] += a * w->dtt[i]; w->z[i] += a * w->dz[i]; }
    }
    *iterations = max_iter;
    return 0;
}

/* H += J' J (lower triangle, mirrored before the QP), g += J' r for a block J (rows x ncol, column-major,
 * leading dimension rows). */
static void accumulate(IonmpcWork *w, int rows, int ncol) {
    int i, j, k;
    for (k = 0; k < ncol; ++k) {
        const double *Jk = w->Jk + (size_t)k * rows;
        double gv = 0.0;
        for (i = 0; i < rows; ++i) gv += Jk[i] * w->rk[i];
        w->g[k] += gv;
        for (j = k; j < ncol; ++j) {
            const double *Jj = w->Jk + (size_t)j * rows;
            double v = 0.0;
            for (i = 0; i < rows; ++i) v += Jj[i] * Jk[i];
            w->H[j + k * IONMPC_NV] += v;
        }
    }
}

int ionmpc_solve(IonmpcWork *w, const IonmpcConfig *c, const double *x0, int left, int preview_k,
                 const double *pw, const double *u_warm, int n_warm, IonmpcResult *res) {
    const double prm[4] = {c->dt, c->mu, c->u_max, c->z_min};
    const double zero_u[NU] = {0.0, 0.0, 0.0, 0.0};
    double eta[8], Eta_x[8 * NX], s, sdot, xn[NX], A[NX * NX], B[NX * NU], cc[IONMPC_NCS];
    double Cx[IONMPC_NCS * NX], Cu[IONMPC_NCS * NU], e[4], Ex[4 * NX], Eu[4 * NU], zsw, Zx[NX], sk, tau[4];
    double lam[2], sq[8], sr, L11, L21, L22;
    double *rs[15];
    int N, nv, it, k, i, j, l, m, qp_failed = 0, converged = 0;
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
            dyn_call(left, x, zero_u, c, prm, rd_);
            memcpy(x, xn, sizeof x);
            rs[0] = eta; rs[1] = Eta_x; rs[2] = &s; rs[3] = &sdot;
            term_call(left, x, c, rs);
            w->flags[k + 1] = (c->s_lo <= s && s <= c->s_hi);
        }
    }
    for (i = 0; i < 4; ++i) { sq[i] = sqrt(c->q_y); sq[4 + i] = sqrt(c->q_dy); }
    sr = sqrt(c->r);
    /* chol of the CARE solution P = [[Kp Kd, Kp], [Kp, Kd]] (times w_term), per output */
    L11 = sqrt(c->w_term * c->Kp * c->Kd);
    L21 = L11 > 0.0 ? c->w_term * c->Kp / L11 : 0.0;
    L22 = sqrt(fmax(c->w_term * c->Kd - L21 * L21, 0.0));
    it = 0;
    if (N > 0) {
        for (it = 1; it <= c->max_iter; ++it) {
            int nqp = 0, ncol;
            double dmax = 0.0, umax = 0.0;
            memcpy(w->X, x0, NX * sizeof(double));
            memset(w->Sx, 0, sizeof(double) * NX * nv);
            memset(w->H, 0, sizeof w->H);
            memset(w->g, 0, sizeof(double) * nv);
            m = 0;
            for (k = 0; k < N; ++k) {
                const double *xk = w->X + NX * k;
                rs[0] = xn; rs[1] = A; rs[2] = B; rs[3] = cc; rs[4] = Cx; rs[5] = Cu; rs[6] = eta; rs[7] = Eta_x;
                rs[8] = e; rs[9] = Ex; rs[10] = Eu; rs[11] = &zsw; rs[12] = Zx; rs[13] = &sk; rs[14] = tau;
                stage_call(left, xk, w->U + NU * k, c, prm, rs);
                ncol = NU * (k + 1);                   /* causality: x_k depends on u_0..u_{k-1} only */
                /* residual block: [sq .* eta; sr u_k; e] (16 rows) */
                for (j = 0; j < ncol; ++j) {
                    const double *S = w->Sx + (size_t)NX * j;
                    double *J = w->Jk + (size_t)16 * j;
                    for (i = 0; i < 8; ++i) {
                        double v = 0.0;
                        for (l = 0; l < NX; ++l) v += Eta_x[i + 8 * l] * S[l];
                        J[i] = sq[i] * v;
                    }
                    for (i = 0; i < 4; ++i) {
                        double v = 0.0;
                        for (l = 0; l < NX; ++l) v += Ex[i + 4 * l] * S[l];
                        J[8 + i] = 0.0;
                        J[12 + i] = v;
                    }
                    if (j >= NU * k) {
                        const int ju = j - NU * k;
                        J[8 + ju] = sr;
                        for (i = 0; i < 4; ++i) J[12 + i] += Eu[i + 4 * ju];
                    }
                }
                for (i = 0; i < 8; ++i) w->rk[i] = sq[i] * eta[i];
                for (i = 0; i < 4; ++i) { w->rk[8 + i] = sr * w->U[NU * k + i]; w->rk[12 + i] = e[i]; }
                if (c->q_y == 0.0 && c->q_dy == 0.0) {
                    /* Q = 0: the first 8 residual rows are identically zero; keep rows 8..15 only */
                    for (j = 0; j < ncol; ++j) memmove(w->Jk + (size_t)8 * j, w->Jk + (size_t)16 * j + 8,
                                                       8 * sizeof(double));
                    memmove(w->rk, w->rk + 8, 8 * sizeof(double));
                    accumulate(w, 8, ncol);
                } else {
                    accumulate(w, 16, ncol);
                }
                /* inequality rows: Cx Sx + Cu E_k <= -c */
                for (i = 0; i < IONMPC_NCS; ++i, ++m) {
                    double *Gi = w->G + (size_t)m * IONMPC_NV;
                    for (j = 0; j < nv; ++j) {
                        double v = 0.0;
                        if (j < ncol) {
                            const double *S = w->Sx + (size_t)NX * j;
                            for (l = 0; l < NX; ++l) v += Cx[i + IONMPC_NCS * l] * S[l];
                            if (j >= NU * k) v += Cu[i + IONMPC_NCS * (j - NU * k)];
                        }
                        Gi[j] = v;
                    }
                    w->rowlen[m] = ncol;
                    w->h[m] = -cc[i];
                }
                if (w->flags[k] && k > 0) {            /* (A.18): -Zx Sx d <= z - z_min */
                    double *Gi = w->G + (size_t)m * IONMPC_NV;
                    for (j = 0; j < nv; ++j) {
                        double v = 0.0;
                        if (j < ncol) for (l = 0; l < NX; ++l) v += Zx[l] * w->Sx[(size_t)NX * j + l];
                        Gi[j] = -v;
                    }
                    w->rowlen[m] = ncol;
                    w->h[m++] = zsw - c->z_min;
                }
                /* x_{k+1} = xn (+ w at the preview node, (A.16)); Sx <- A Sx + B E_k */
                memcpy(w->X + NX * (k + 1), xn, NX * sizeof(double));
                if (preview_k == k + 1 && pw != NULL)
                    for (l = 0; l < NX; ++l) w->X[NX * (k + 1) + l] += pw[l];
                for (j = 0; j < ncol; ++j) {
                    const double *S = w->Sx + (size_t)NX * j;
                    double *Sn = w->Sn + (size_t)NX * j;
                    for (i = 0; i < NX; ++i) {
                        double v = 0.0;
                        for (l = 0; l < NX; ++l) v += A[i + NX * l] * S[l];
                        if (j >= NU * k) v += B[i + NX * (j - NU * k)];
                        Sn[i] = v;
                    }
                }
                memcpy(w->Sx, w->Sn, sizeof(double) * NX * ncol);
            }
            /* terminal node */
            rs[0] = eta; rs[1] = Eta_x; rs[2] = &s; rs[3] = &sdot;
            term_call(left, w->X + NX * N, c, rs);
            if (w->flags[N]) {
                double *Gi = w->G + (size_t)m * IONMPC_NV;
                rs[0] = xn; rs[1] = A; rs[2] = B; rs[3] = cc; rs[4] = Cx; rs[5] = Cu; rs[6] = e + 0; rs[7] = Ex;
                {   /* z and Zx at x_N (stage outputs 11, 12; the rest is scratch) */
                    double et2[8], Et2[8 * NX], e2[4], Ex2[4 * NX], Eu2[4 * NU];
                    rs[6] = et2; rs[7] = Et2; rs[8] = e2; rs[9] = Ex2; rs[10] = Eu2; rs[11] = &zsw; rs[12] = Zx;
                    rs[13] = &sk; rs[14] = tau;
                    stage_call(left, w->X + NX * N, zero_u, c, prm, rs);
                }
                for (j = 0; j < nv; ++j) {
                    double v = 0.0;
                    for (l = 0; l < NX; ++l) v += Zx[l] * w->Sx[(size_t)NX * j + l];
                    Gi[j] = -v;
                }
                w->rowlen[m] = nv;
                w->h[m++] = zsw - c->z_min;
            }
            /* terminal residual kron(L, I4)' eta: rows a_i = L11 y_i + L21 dy_i, b_i = L22 dy_i */
            for (j = 0; j < nv; ++j) {
                const double *S = w->Sx + (size_t)NX * j;
                double *J = w->Jk + (size_t)8 * j;
                for (i = 0; i < 4; ++i) {
                    double vy = 0.0, vd = 0.0;
                    for (l = 0; l < NX; ++l) { vy += Eta_x[i + 8 * l] * S[l]; vd += Eta_x[4 + i + 8 * l] * S[l]; }
                    J[i] = L11 * vy + L21 * vd;
                    J[4 + i] = L22 * vd;
                }
            }
            for (i = 0; i < 4; ++i) { w->rk[i] = L11 * eta[i] + L21 * eta[4 + i]; w->rk[4 + i] = L22 * eta[4 + i]; }
            accumulate(w, 8, nv);
            for (k = 0; k < nv; ++k) for (j = k + 1; j < nv; ++j) w->H[k + j * IONMPC_NV] = w->H[j + k * IONMPC_NV];
            if (!ionmpc_qp(w, nv, m, 1e-9, 60, &nqp)) { res->qp_iterations += nqp; qp_failed = 1; break; }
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
        dyn_call(left, x0, N > 0 ? w->U : zero_u, c, prm, rd_);
    }
    memcpy(res->tau, tau, sizeof tau);
    memcpy(res->lam, lam, sizeof lam);
    res->iterations = it;
    res->status = qp_failed ? 2 : (converged ? 0 : 1);
    return N;
}
