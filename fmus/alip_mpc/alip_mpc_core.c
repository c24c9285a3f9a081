/* ALIP-MPC foot placement in C (see alip_mpc_core.h and controllers/alip_mpc.py for the problem). */
#include "alip_mpc_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define NU_MAX (2 * ALIP_MPC_NMAX)

/* ---------------------------------------------------------------------------------------------------- */
/* 4x4 helpers (row-major)                                                                              */
/* ---------------------------------------------------------------------------------------------------- */
static void mm4(const double *A, const double *B, double *C)
{
    double T[16];
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double s = 0.0;
            for (int k = 0; k < 4; ++k) s += A[4 * i + k] * B[4 * k + j];
            T[4 * i + j] = s;
        }
    memcpy(C, T, sizeof T);
}

static void tr4(const double *A, double *T)
{
    double X[16];
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) X[4 * j + i] = A[4 * i + j];
    memcpy(T, X, sizeof X);
}

static int inv4(const double *A, double *Ai)
{
    double M[4][8];
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 8; ++j) M[i][j] = j < 4 ? A[4 * i + j] : (double)(j - 4 == i);
    for (int c = 0; c < 4; ++c) {
        int p = c;
        for (int i = c + 1; i < 4; ++i)
            if (fabs(M[i][c]) > fabs(M[p][c])) p = i;
        if (M[p][c] == 0.0) return -1;
        if (p != c)
            for (int j = 0; j < 8; ++j) {
                double t = M[c][j];
                M[c][j] = M[p][j];
                M[p][j] = t;
            }
        double piv = M[c][c];
        for (int j = 0; j < 8; ++j) M[c][j] /= piv;
        for (int i = 0; i < 4; ++i)
            if (i != c && M[i][c] != 0.0) {
                double f = M[i][c];
                for (int j = 0; j < 8; ++j) M[i][j] -= f * M[c][j];
            }
    }
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) Ai[4 * i + j] = M[i][j + 4];
    return 0;
}

/* exp(A t) of (3.10) in closed form (models.alip.transition). */
static void transition(const AlipMpcWork *w, double t, double *T)
{
    double lt = w->ell * t, c = cosh(lt), s = sinh(lt), k = w->cfg.m * w->cfg.z_H * w->ell;
    double M[16] = {c, 0, 0, s / k, 0, c, -s / k, 0, 0, -k * s, c, 0, k * s, 0, 0, c};
    memcpy(T, M, sizeof M);
}

static void mv4(const double *A, const double *x, double *y)
{
    double t[4];
    for (int i = 0; i < 4; ++i) t[i] = A[4 * i] * x[0] + A[4 * i + 1] * x[1] + A[4 * i + 2] * x[2] + A[4 * i + 3] * x[3];
    memcpy(y, t, sizeof t);
}

/* ---------------------------------------------------------------------------------------------------- */
/* Periodic orbit (3.21) and terminal cost (4.9)-(4.11)                                                 */
/* ---------------------------------------------------------------------------------------------------- */
static void desired_state(const AlipMpcWork *w, int sigma, double Ly, double Lx_off, double *xd)
{
    double k = w->cfg.m * w->cfg.z_H * w->ell, th = w->tanh_half;
    xd[0] = th / k * Ly;
    xd[1] = -0.5 * sigma * w->cfg.W - th / k * Lx_off;   /* exact lateral offset, docs/models.md */
    xd[2] = 0.5 * sigma * k * w->cfg.W * th + Lx_off;
    xd[3] = Ly;
}

/* Structured doubling for the stabilising DARE solution of (A_ip, B_ip, Q, R_ip) with the lifted period-Np
 * system (4.10): A_ip = Abar^Np, B_ip = [Abar^Np B, ..., Abar B], B = (3.12). */
static int terminal_cost(AlipMpcWork *w, int Np, char *msg, size_t len)
{
    const AlipMpcConfig *c = &w->cfg;
    double det = c->R[0] * c->R[3] - c->R[1] * c->R[2];
    if (!(c->R[0] > 0.0) || !(det > 0.0)) {
        snprintf(msg, len, "R must be positive definite (R = [[%g, %g], [%g, %g]])", c->R[0], c->R[1], c->R[2], c->R[3]);
        return -1;
    }
    double Ri[4] = {c->R[3] / det, -c->R[1] / det, -c->R[2] / det, c->R[0] / det};
    double Ak[16], G[16] = {0}, H[16], Pw[16];
    memcpy(Pw, w->Abar, sizeof Pw);                          /* Abar^i, i = 1 .. Np */
    for (int i = 1; i <= Np; ++i) {
        /* column block Abar^i B = -Abar^i[:, 0:2]; G += (Abar^i B) R^{-1} (Abar^i B)^T */
        for (int r = 0; r < 4; ++r)
            for (int s = 0; s < 4; ++s) {
                double acc = 0.0;
                for (int a = 0; a < 2; ++a)
                    for (int bb = 0; bb < 2; ++bb) acc += Pw[4 * r + a] * Ri[2 * a + bb] * Pw[4 * s + bb];
                G[4 * r + s] += acc;
            }
        if (i < Np) mm4(w->Abar, Pw, Pw);
    }
    memcpy(Ak, Pw, sizeof Ak);                               /* A_ip = Abar^Np */
    memcpy(H, c->Q, sizeof H);
    for (int it = 0; it < 200; ++it) {
        double IGH[16], Wi[16], T1[16], T2[16], At[16], An[16], Gn[16], Hn[16];
        mm4(G, H, IGH);
        for (int i = 0; i < 4; ++i) IGH[5 * i] += 1.0;
        if (inv4(IGH, Wi) != 0) break;
        mm4(Ak, Wi, T1);
        mm4(T1, Ak, An);                                     /* A W A */
        mm4(T1, G, T2);
        tr4(Ak, At);
        mm4(T2, At, Gn);                                     /* G + A W G A^T */
        mm4(At, H, T1);
        mm4(T1, Wi, T2);
        mm4(T2, Ak, Hn);                                     /* H + A^T H W A */
        double dn = 0.0, hn = 0.0;
        for (int i = 0; i < 16; ++i) {
            Gn[i] += G[i];
            Hn[i] += H[i];
        }
        for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 4; ++j) {
                double gs = 0.5 * (Gn[4 * i + j] + Gn[4 * j + i]), hs = 0.5 * (Hn[4 * i + j] + Hn[4 * j + i]);
                T1[4 * i + j] = gs;
                T2[4 * i + j] = hs;
            }
        for (int i = 0; i < 16; ++i) {
            dn += (T2[i] - H[i]) * (T2[i] - H[i]);
            hn += T2[i] * T2[i];
        }
        memcpy(Ak, An, sizeof Ak);
        memcpy(G, T1, sizeof G);
        memcpy(H, T2, sizeof H);
        if (dn <= 1e-30 * hn) {
            memcpy(w->P, H, sizeof H);
            return 0;
        }
    }
    snprintf(msg, len, "the DARE (4.11) of the %d-step periodic system did not converge", Np);
    return -1;
}

void alip_mpc_slip_bounds(double mu, double k, double z_H, double *lo, double *hi)
{
    double d = 1.0 + k * k;
    *lo = -(mu + k) * z_H / d;
    *hi = (mu - k) * z_H / d;
}

void alip_mpc_config_from_vector(const double *v, AlipMpcConfig *c)
{
    memset(c, 0, sizeof *c);
    c->m = v[0];
    c->z_H = v[1];
    c->T_s = v[2];
    c->W = v[3];
    c->g = v[4];
    c->N_s = (int)v[5];
    c->form = (int)v[6];
    c->impact_map = (int)v[7];
    c->terminal_period = (int)v[8];
    memcpy(c->Q, v + 9, 16 * sizeof(double));
    memcpy(c->R, v + 25, 4 * sizeof(double));
    c->x_com_min = v[29];
    c->x_com_max = v[30];
    c->u_x_min = v[31];
    c->u_x_max = v[32];
    c->u_y_min = v[33];
    c->u_y_max = v[34];
    memcpy(c->S, v + 35, 5 * sizeof(double));
    memcpy(c->slack_max, v + 40, 5 * sizeof(double));
    c->slack_policy = (int)v[45];
    c->slack_tol = v[46];
    c->warm_start = (int)v[47];
    c->max_iter = (int)v[48];
}

void alip_mpc_input_to_vector(const AlipMpcInput *in, double *v)
{
    memcpy(v, in->x, 4 * sizeof(double));
    v[4] = in->t_in_step;
    v[5] = (double)in->stance;
    v[6] = in->v_x_des;
    v[7] = in->v_y_des;
    v[8] = in->k_x;
    v[9] = in->k_y;
    v[10] = in->mu;
    memcpy(v + 11, in->terrain, 3 * ALIP_MPC_NMAX * sizeof(double));
}

void alip_mpc_input_from_vector(const double *v, AlipMpcInput *in)
{
    memcpy(in->x, v, 4 * sizeof(double));
    in->t_in_step = v[4];
    in->stance = (int)v[5];
    in->v_x_des = v[6];
    in->v_y_des = v[7];
    in->k_x = v[8];
    in->k_y = v[9];
    in->mu = v[10];
    memcpy(in->terrain, v + 11, 3 * ALIP_MPC_NMAX * sizeof(double));
}

int alip_mpc_init(AlipMpcWork *w, const AlipMpcConfig *cfg, char *msg, size_t len)
{
    memset(w, 0, sizeof *w);
    w->fac.nc = -1;
    w->cfg = *cfg;
    const AlipMpcConfig *c = &w->cfg;
    if (!(c->m > 0 && c->z_H > 0 && c->T_s > 0 && c->g > 0 && c->W >= 0)) {
        snprintf(msg, len, "m, z_H, T_s, g must be positive and W >= 0 (m = %g, z_H = %g, T_s = %g, W = %g, g = %g)",
                 c->m, c->z_H, c->T_s, c->W, c->g);
        return -1;
    }
    if (c->N_s < 1 || c->N_s > ALIP_MPC_NMAX) {
        snprintf(msg, len, "N_s must be in [1, %d], got %d", ALIP_MPC_NMAX, c->N_s);
        return -1;
    }
    if (c->terminal_period < 0 || c->terminal_period > ALIP_MPC_NMAX) {
        snprintf(msg, len, "terminal_period must be in [0, %d], got %d", ALIP_MPC_NMAX, c->terminal_period);
        return -1;
    }
    if (!(c->x_com_min <= 0.0 && 0.0 <= c->x_com_max && c->u_x_min < c->u_x_max && 0.0 <= c->u_y_min &&
          c->u_y_min < c->u_y_max)) {
        snprintf(msg, len, "bounds need x_com_min <= 0 <= x_com_max, u_x_min < u_x_max, 0 <= u_y_min < u_y_max");
        return -1;
    }
    for (int k = 0; k < ALIP_MPC_NSLACK; ++k)
        if (!(c->S[k] > 0.0) || !(c->slack_max[k] > 0.0)) {
            snprintf(msg, len, "slack penalty S[%d] = %g and limit slack_max[%d] = %g must be positive", k, c->S[k], k,
                     c->slack_max[k]);
            return -1;
        }
    w->ell = sqrt(c->g / c->z_H);
    w->tanh_half = tanh(w->ell * c->T_s / 2.0);
    transition(w, c->T_s, w->Abar);
    if (terminal_cost(w, c->terminal_period ? c->terminal_period : c->N_s, msg, len) != 0) return -1;
    return 0;
}

int alip_mpc_check_input(const AlipMpcWork *w, const AlipMpcInput *in, char *msg, size_t len)
{
    const AlipMpcConfig *c = &w->cfg;
    for (int i = 0; i < 4; ++i)
        if (!isfinite(in->x[i])) {
            snprintf(msg, len, "state component %d is not finite (%g)", i, in->x[i]);
            return -1;
        }
    if (!(in->t_in_step >= 0.0) || !isfinite(in->t_in_step)) {
        snprintf(msg, len, "t_in_step must be finite and >= 0, got %g", in->t_in_step);
        return -1;
    }
    if (in->stance != 1 && in->stance != -1) {
        snprintf(msg, len, "stance must be +1 (left) or -1 (right), got %d", in->stance);
        return -1;
    }
    if (!isfinite(in->v_x_des) || !isfinite(in->v_y_des) || !isfinite(in->k_x) || !isfinite(in->k_y) ||
        !isfinite(in->mu)) {
        snprintf(msg, len, "velocity command and current terrain must be finite");
        return -1;
    }
    for (int j = 0; j < c->N_s; ++j)
        for (int a = 0; a < 2; ++a) {
            double k = in->terrain[j][a], mu = in->terrain[j][2];
            if (!isfinite(k) || !(mu > fabs(k)) || !(mu * fabs(k) < 1.0)) {
                snprintf(msg, len, "terrain of horizon step %d: need finite slopes with mu > |k| and mu |k| < 1 "
                         "(the slip bound (3.20) must contain 0), got mu_%d = %g, k_%c_%d = %g", j, j, mu,
                         a ? 'y' : 'x', j, k);
                return -1;
            }
        }
    return 0;
}

/* ---------------------------------------------------------------------------------------------------- */
/* Problem construction                                                                                 */
/* ---------------------------------------------------------------------------------------------------- */

/* Prediction (3.13), impact matrices, desired states (3.21), periodic footsteps, bounds of every step. */
static void build_prediction(AlipMpcWork *w, const AlipMpcInput *in)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s;
    double T[16], mz = c->m * c->z_H;
    transition(w, fmax(c->T_s - in->t_in_step, 0.0), T);
    mv4(T, in->x, w->c[0]);                                  /* x_0 (3.13) */
    for (int j = 0; j <= N; ++j)                             /* G_j: 4 x 2 N_s used of the 4 x 16 */
        for (int r = 0; r < 4; ++r) memset(w->G[j][r], 0, (size_t)(2 * N) * sizeof(double));
    /* desired momenta and orbit (3.21); periodic footsteps */
    double kk = mz * w->ell, th = w->tanh_half, gain = kk * c->T_s / (2.0 * th);
    double Ly = gain * in->v_x_des, Lx_off = -gain * in->v_y_des;
    int sg = in->stance;
    for (int j = 0; j <= N; ++j, sg = -sg) desired_state(w, sg, Ly, Lx_off, w->xdes[j]);
    double Tm[16];
    transition(w, -c->T_s, Tm);
    for (int j = 0; j < N; ++j) {
        double post[4];
        mv4(Tm, w->xdes[j + 1], post);
        w->uper[j][0] = w->xdes[j][0] - post[0];
        w->uper[j][1] = w->xdes[j][1] - post[1];
    }
    /* impact matrices B_j (3.12) or (4.12) */
    for (int j = 0; j < N; ++j) {
        double *B = w->B[j];
        memset(B, 0, 8 * sizeof(double));
        B[0] = -1.0;
        B[3] = -1.0;
        if (c->impact_map == ALIP_MPC_IMPACT_412) {
            const double *xs = j == 0 ? w->c[0] : w->xdes[j];
            double kxp = j == 0 ? in->k_x : in->terrain[j - 1][0], kyp = j == 0 ? in->k_y : in->terrain[j - 1][1];
            double vx = xs[3] / mz, vy = -xs[2] / mz, vz = kxp * vx + kyp * vy;
            double kx = in->terrain[j][0], ky = in->terrain[j][1];
            B[4] = c->m * kx * vy;
            B[5] = c->m * (ky * vy - vz);
            B[6] = c->m * (vz - kx * vx);
            B[7] = -c->m * ky * vx;
        }
    }
    /* pre-impact states x_{j+1} = Abar (x_j + B_j u_j) = c_{j+1} + G_{j+1} u */
    for (int j = 0; j < N; ++j) {
        double Gp[4][NU_MAX];
        memcpy(Gp, w->G[j], sizeof Gp);
        for (int r = 0; r < 4; ++r) {
            Gp[r][2 * j] += w->B[j][2 * r];
            Gp[r][2 * j + 1] += w->B[j][2 * r + 1];
        }
        mv4(w->Abar, w->c[j], w->c[j + 1]);
        for (int r = 0; r < 4; ++r)
            for (int q = 0; q <= 2 * j + 1; ++q)
                w->G[j + 1][r][q] = w->Abar[4 * r] * Gp[0][q] + w->Abar[4 * r + 1] * Gp[1][q] +
                                    w->Abar[4 * r + 2] * Gp[2][q] + w->Abar[4 * r + 3] * Gp[3][q];
    }
    /* slip and mechanical bounds per step */
    for (int j = 0; j < N; ++j) {
        double lo, hi;
        alip_mpc_slip_bounds(in->terrain[j][2], in->terrain[j][0], c->z_H, &lo, &hi);
        w->lb[j][1][0] = lo;
        w->lb[j][1][1] = hi;
        alip_mpc_slip_bounds(in->terrain[j][2], in->terrain[j][1], c->z_H, &lo, &hi);
        w->lb[j][2][0] = lo;
        w->lb[j][2][1] = hi;
        w->lb[j][0][0] = c->x_com_min;
        w->lb[j][0][1] = c->x_com_max;
    }
}

/* Column of the slack of kind k at horizon step j in the slack problem (4.13): after the 2 N_s foot placements. */
static int slack_column(int N, int j, int k) { return 2 * N + ALIP_MPC_NSLACK * j + k; }

/* Hessian Hu (nu x nu, row stride nu; only if with_H) and gradient hu of (3.16)/(4.6) in the foot placements, once
 * per solve (the same in the hard and the slack problem). */
static void build_cost_u(AlipMpcWork *w, int with_H)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s, nu = 2 * N;
    if (with_H) memset(w->Hu, 0, (size_t)nu * nu * sizeof(double));
    memset(w->hu, 0, (size_t)nu * sizeof(double));
    for (int j = 1; j <= N; ++j) {
        const double *Wt = j < N ? c->Q : w->P;
        double e[4], WG[4][NU_MAX], We[4];
        for (int r = 0; r < 4; ++r) e[r] = w->c[j][r] - w->xdes[j][r];
        int nq = 2 * j;                                      /* G_j depends on u_0 .. u_{j-1} */
        for (int r = 0; r < 4; ++r) {
            We[r] = 0.0;
            for (int s = 0; s < 4; ++s) We[r] += Wt[4 * r + s] * e[s];
            for (int q = 0; q < nq && with_H; ++q) {
                double acc = 0.0;
                for (int s = 0; s < 4; ++s) acc += Wt[4 * r + s] * w->G[j][s][q];
                WG[r][q] = acc;
            }
        }
        for (int a = 0; a < nq; ++a) {
            double ga = 0.0;
            for (int r = 0; r < 4; ++r) ga += w->G[j][r][a] * We[r];
            w->hu[a] += 2.0 * ga;
            for (int bq = a; bq < nq && with_H; ++bq) {
                double acc = 0.0;
                for (int r = 0; r < 4; ++r) acc += w->G[j][r][a] * WG[r][bq];
                w->Hu[a * nu + bq] += 2.0 * acc;
            }
        }
    }
    if (c->form == ALIP_MPC_FORM_DIGIT)                      /* (4.6): R (u_j - u_j^per) */
        for (int j = 0; j < N; ++j)
            for (int a = 0; a < 2; ++a) {
                for (int bq = 0; bq < 2; ++bq) {
                    if (bq >= a && with_H) w->Hu[(2 * j + a) * nu + 2 * j + bq] += 2.0 * c->R[2 * a + bq];
                    w->hu[2 * j + a] -= 2.0 * c->R[2 * a + bq] * w->uper[j][bq];
                }
            }
    for (int a = 0; a < nu && with_H; ++a)                   /* symmetric fill */
        for (int bq = 0; bq < a; ++bq) w->Hu[a * nu + bq] = w->Hu[bq * nu + a];
}

/* H (n x n) and h of the QP: the foot-placement block Hu, hu, then the (4.13) slack penalties S lambda^2 on the
 * diagonal. The zero off-diagonal entries of the slack block are not written: the QP does not read them
 * (DenseQpStructure). */
static void build_cost(AlipMpcWork *w, int n)
{
    int N = w->cfg.N_s, nu = 2 * N;
    memset(w->h, 0, (size_t)n * sizeof(double));
    for (int a = 0; a < nu; ++a) {
        memcpy(&w->H[a * n], &w->Hu[a * nu], (size_t)nu * sizeof(double));
        w->h[a] = w->hu[a];
    }
    for (int j = 0; j < N && n > nu; ++j)
        for (int k = 0; k < ALIP_MPC_NSLACK; ++k) {
            int q = slack_column(N, j, k);
            w->H[q * n + q] = 2.0 * w->cfg.S[k];
        }
}

/* One row: coef . u [+ sc * lambda_col] <= rhs. The u part is sign * (position row `r` of a point). */
typedef struct { const double *cst; double coef[2][NU_MAX]; } Point;

static int add_row(AlipMpcWork *w, int n, int m, const double *coef_u, double sign, int scol, double rhs, int prefix)
{
    double *row = &w->C[m * n];
    for (int q = 0; q < prefix; ++q) row[q] = sign * coef_u[q];   /* zero beyond the prefix: not written, not read */
    if (scol >= 0) row[scol] = -1.0;
    w->b[m] = rhs;
    w->row_prefix[m] = prefix;   /* rows of horizon step j involve only u_0 .. u_j */
    w->row_extra[m] = scol;
    return m + 1;
}

/* Constraint rows. soft != 0: the layout of the slack problem (4.13) (mechanical and slip rows of x_c separate),
 * every row with the slack column of its kind and step. Row indices depend only on N_s and soft, so active sets
 * carry over between calls. */
static int build_constraints(AlipMpcWork *w, const AlipMpcInput *in, int n, int soft)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s, nu = 2 * N, m = 0;
    for (int j = 0; j < N; ++j) {
        Point pts[2];
        /* post-impact x_j^+ = c_j + (G_j + B_j e_j) u; pre-impact x_{j+1} = c_{j+1} + G_{j+1} u */
        pts[0].cst = w->c[j];
        pts[1].cst = w->c[j + 1];
        for (int r = 0; r < 2; ++r)
            for (int q = 0; q < nu; ++q) {
                pts[0].coef[r][q] = w->G[j][r][q] + (q == 2 * j ? w->B[j][2 * r] : 0.0) +
                                    (q == 2 * j + 1 ? w->B[j][2 * r + 1] : 0.0);
                pts[1].coef[r][q] = w->G[j + 1][r][q];
            }
        int sc[ALIP_MPC_NSLACK];
        for (int k = 0; k < ALIP_MPC_NSLACK; ++k) sc[k] = soft ? slack_column(N, j, k) : -1;
        int pre = 2 * j + 2;
        for (int p = 0; p < 2; ++p) {
            const double *k0 = pts[p].cst;
            if (soft) {
                m = add_row(w, n, m, pts[p].coef[0], 1.0, sc[0], w->lb[j][0][1] - k0[0], pre);
                m = add_row(w, n, m, pts[p].coef[0], -1.0, sc[0], -(w->lb[j][0][0] - k0[0]), pre);
                m = add_row(w, n, m, pts[p].coef[0], 1.0, sc[1], w->lb[j][1][1] - k0[0], pre);
                m = add_row(w, n, m, pts[p].coef[0], -1.0, sc[1], -(w->lb[j][1][0] - k0[0]), pre);
            } else {
                double hi = fmin(w->lb[j][0][1], w->lb[j][1][1]), lo = fmax(w->lb[j][0][0], w->lb[j][1][0]);
                m = add_row(w, n, m, pts[p].coef[0], 1.0, -1, hi - k0[0], pre);
                m = add_row(w, n, m, pts[p].coef[0], -1.0, -1, -(lo - k0[0]), pre);
            }
            m = add_row(w, n, m, pts[p].coef[1], 1.0, sc[2], w->lb[j][2][1] - k0[1], pre);
            m = add_row(w, n, m, pts[p].coef[1], -1.0, sc[2], -(w->lb[j][2][0] - k0[1]), pre);
        }
        double ex[NU_MAX] = {0}, ey[NU_MAX] = {0};
        double side = -(double)in->stance * ((j % 2) ? -1.0 : 1.0);  /* (4.14): s_j = -sigma (-1)^j */
        ex[2 * j] = 1.0;
        ey[2 * j + 1] = side;
        m = add_row(w, n, m, ex, 1.0, sc[3], c->u_x_max, pre);
        m = add_row(w, n, m, ex, -1.0, sc[3], -c->u_x_min, pre);
        m = add_row(w, n, m, ey, 1.0, sc[4], c->u_y_max, pre);
        m = add_row(w, n, m, ey, -1.0, sc[4], -c->u_y_min, pre);
    }
    if (soft)                                                 /* slack limits; lambda >= 0 is implied */
        for (int j = 0; j < N; ++j)
            for (int k = 0; k < ALIP_MPC_NSLACK; ++k) {
                double *row = &w->C[m * n];
                int q = slack_column(N, j, k);
                row[q] = 1.0;
                w->row_prefix[m] = 0;
                w->row_extra[m] = q;
                w->b[m++] = c->slack_max[k];
            }
    return m;
}

/* Cost (3.16)/(4.6) evaluated directly as a sum of squares (accurate near zero). */
static double objective(const AlipMpcWork *w, const double *z, int soft)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s;
    double J = 0.0;
    for (int j = 1; j <= N; ++j) {
        const double *Wt = j < N ? c->Q : w->P;
        double e[4];
        for (int r = 0; r < 4; ++r) {
            double s = w->c[j][r] - w->xdes[j][r];
            for (int q = 0; q < 2 * j; ++q) s += w->G[j][r][q] * z[q];
            e[r] = s;
        }
        for (int r = 0; r < 4; ++r)
            for (int s = 0; s < 4; ++s) J += e[r] * Wt[4 * r + s] * e[s];
    }
    if (c->form == ALIP_MPC_FORM_DIGIT)
        for (int j = 0; j < N; ++j) {
            double du[2] = {z[2 * j] - w->uper[j][0], z[2 * j + 1] - w->uper[j][1]};
            for (int a = 0; a < 2; ++a)
                for (int bq = 0; bq < 2; ++bq) J += du[a] * c->R[2 * a + bq] * du[bq];
        }
    if (soft)
        for (int j = 0; j < N; ++j)
            for (int k = 0; k < ALIP_MPC_NSLACK; ++k) {
                double l = z[slack_column(N, j, k)];
                J += c->S[k] * l * l;
            }
    return J;
}

/* Largest violation of C z <= b (rows are zero outside their prefix and extra column, see add_row). */
static double max_violation(const AlipMpcWork *w, int n, int m, const double *z)
{
    double v = 0.0;
    for (int i = 0; i < m; ++i) {
        const double *row = &w->C[i * n];
        double s = -w->b[i];
        for (int q = 0; q < w->row_prefix[i]; ++q) s += row[q] * z[q];
        if (w->row_extra[i] >= w->row_prefix[i]) s += row[w->row_extra[i]] * z[w->row_extra[i]];
        if (s > v) v = s;
    }
    return v;
}

/* The variables a hard-layout proof involves: its rows (the last one the violated row) involve u_0 .. u_{p-1} only. */
static int proof_dim(const AlipMpcWork *w, const int *P, int np)
{
    int p = 0;
    for (int k = 0; k < np; ++k)
        if (w->row_prefix[P[k]] > p) p = w->row_prefix[P[k]];
    return p;
}

/* Solve one phase from the working set seed[0..n_seed-1] (NULL: cold; direct: the seed is an optimal active set of
 * the last call, tried directly first); returns the QP code (optimal only if also verified feasible). */
static int solve_phase(AlipMpcWork *w, const AlipMpcInput *in, int soft, const int *seed, int n_seed, int direct,
                       int *iters, int m_built)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s, nd = soft ? ALIP_MPC_NSLACK * N : 0, n = 2 * N + nd, na = 0, it = 0;
    build_cost(w, n);
    int m = m_built > 0 ? m_built : build_constraints(w, in, n, soft);   /* m_built: rows already in C, b */
    int *warm = soft ? w->warm_soft : w->warm_hard, *nw = soft ? &w->n_warm_soft : &w->n_warm_hard;
    /* rows in metres: a row is violated above DENSE_QP_TOL = 1e-11 m */
    DenseQpStructure st = {nd, w->row_prefix, w->row_extra, w->fac.nc == 2 * N ? &w->fac : NULL, DENSE_QP_TOL,
                           direct};
    int code = dense_qp_solve(&w->qp, n, m, w->H, w->h, w->C, w->b, &st, w->z, seed, n_seed, c->max_iter,
                              w->active, &na, &it);
    *iters += it;
    w->n_active = na;
    if (code == DENSE_QP_OPTIMAL && max_violation(w, n, m, w->z) > 1e-9) code = DENSE_QP_NOT_PD;
    if (code == DENSE_QP_OPTIMAL || (code == DENSE_QP_INFEASIBLE && !soft)) {
        /* an optimal active set, or the hard rows that proved infeasibility (the next call's hard problem is
         * likely infeasible in the same way) */
        memcpy(warm, w->active, (size_t)na * sizeof(int));
        *nw = na;
        if (!soft) w->warm_hard_optimal = code == DENSE_QP_OPTIMAL;
        if (code == DENSE_QP_INFEASIBLE) warm[(*nw)++] = w->active[na];   /* the proof's violated row, last */
    } else {
        *nw = 0;
        if (!soft) w->warm_hard_optimal = 0;
    }
    return code;
}

/* Row of the slack layout that corresponds to row r of the hard layout (12 rows per step: per sample the merged
 * x_c bounds, the y_c bounds; then the 4 foot-placement rows; the slack layout has 16: per sample mechanical
 * x_c, slip x_c, slip y_c bounds, then the same 4). A merged x_c bound maps to the tighter of its two bounds. */
static int soft_row(const AlipMpcWork *w, int r)
{
    int j = r / 12, q = r % 12;
    if (q >= 8) return 16 * j + 12 + (q - 8);
    int p = q / 4, t = q % 4, base = 16 * j + 6 * p;
    const double (*lb)[2] = w->lb[j];
    if (t == 0) return base + (lb[0][1] <= lb[1][1] ? 0 : 2);
    if (t == 1) return base + (lb[0][0] >= lb[1][0] ? 1 : 3);
    return base + 2 + t;
}

/* Does the last call's infeasibility proof of the hard problem still hold on this call's rows (C, b of the hard
 * layout, row stride n_c = 2 N_s, or the same rows in the slack layout)? P[0..n-1] are the proof's active rows, P[n]
 * its violated row (np = n + 1 rows), all of them in the variables u_0 .. u_{dim-1} only (dim = proof_dim >= n: the
 * whole horizon, or the first steps for a proof of the first step's rows, see first_step_proof). Farkas: with
 * y_{P_n} = 1 and y_{P_0..n-1} >= 0 solving sum_k y_k C_{P_k} = -C_{P_n} (LU with partial pivoting if dim = n, least
 * squares if the active rows do not span the dim variables), the combination of the rows reads r u <= y'b with a
 * residual r ~ 0. Every feasible u lies in the foot-placement box (those rows are in the
 * problem), where r u >= -sum_k |r_k| U_k; so y'b + sum_k |r_k| U_k < -1e-9 m (1 + sum y) proves that no u
 * satisfies C u <= b, rigorously up to the rounding of that sum. Returns 1 if proven; 0 sends the call to the hard
 * solve. */
static int proof_holds(const AlipMpcWork *w, int n_c, int m, const int *P, int np)
{
    const AlipMpcConfig *c = &w->cfg;
    double M[NU_MAX][NU_MAX + 1], y[NU_MAX];
    int perm[NU_MAX];
    for (int k = 0; k < np; ++k)
        if (P[k] < 0 || P[k] >= m) return 0;
    int n = np - 1, dim = proof_dim(w, P, np);               /* n active rows in the variables u_0 .. u_{dim-1} */
    if (n < 1 || dim < n) return 0;
    if (dim == n) {
        for (int i = 0; i < n; ++i) {                        /* M = [C_P0' ... C_Pn-1' | -C_Pn'] */
            for (int k = 0; k <= n; ++k) {
                int r = P[k];
                M[i][k] = i < w->row_prefix[r] ? w->C[r * n_c + i] : 0.0;
            }
            M[i][n] = -M[i][n];
            perm[i] = i;
        }
        for (int col = 0; col < n; ++col) {                  /* Gaussian elimination, partial pivoting */
            int p = col;
            for (int i = col + 1; i < n; ++i)
                if (fabs(M[perm[i]][col]) > fabs(M[perm[p]][col])) p = i;
            int t = perm[col];
            perm[col] = perm[p];
            perm[p] = t;
            double piv = M[perm[col]][col];
            if (piv == 0.0) return 0;
            for (int i = col + 1; i < n; ++i) {
                double f = M[perm[i]][col] / piv;
                for (int k = col; k <= n; ++k) M[perm[i]][k] -= f * M[perm[col]][k];
            }
        }
        for (int k = n - 1; k >= 0; --k) {
            double s = M[perm[k]][n];
            for (int j = k + 1; j < n; ++j) s -= M[perm[k]][j] * y[j];
            y[k] = s / M[perm[k]][k];
            if (!(y[k] >= 0.0)) return 0;
        }
    } else {
        /* Fewer active rows than variables (the active normals do not span them): y by least squares, the normal
         * equations (A'A) y = -A'c with A = [C_P0' ... C_Pn-1'], c = C_Pn' (Cholesky). Any y >= 0 gives a valid
         * combination; how accurate y is only decides whether the bound below proves infeasibility. */
        double A[NU_MAX][NU_MAX + 1];
        for (int i = 0; i < dim; ++i)
            for (int k = 0; k <= n; ++k) A[i][k] = i < w->row_prefix[P[k]] ? w->C[P[k] * n_c + i] : 0.0;
        for (int k = 0; k < n; ++k) {                        /* M = A'A (lower triangle), M[k][n] = -A'c */
            for (int j = 0; j <= k; ++j) {
                double s = 0.0;
                for (int i = 0; i < dim; ++i) s += A[i][k] * A[i][j];
                M[k][j] = s;
            }
            double s = 0.0;
            for (int i = 0; i < dim; ++i) s += A[i][k] * A[i][n];
            M[k][n] = -s;
        }
        for (int k = 0; k < n; ++k) {                        /* Cholesky M = L L' in place, then L z = rhs */
            for (int j = 0; j < k; ++j) {
                double s = M[k][j];
                for (int q = 0; q < j; ++q) s -= M[k][q] * M[j][q];
                M[k][j] = s / M[j][j];
            }
            double d = M[k][k];
            for (int q = 0; q < k; ++q) d -= M[k][q] * M[k][q];
            if (!(d > 0.0)) return 0;
            M[k][k] = sqrt(d);
            double s = M[k][n];
            for (int q = 0; q < k; ++q) s -= M[k][q] * y[q];
            y[k] = s / M[k][k];
        }
        for (int k = n - 1; k >= 0; --k) {                   /* L' y = z */
            double s = y[k];
            for (int j = k + 1; j < n; ++j) s -= M[j][k] * y[j];
            y[k] = s / M[k][k];
        }
        for (int k = 0; k < n; ++k)
            if (!(y[k] >= 0.0)) return 0;
    }
    double yb = w->b[P[n]], ysum = 1.0;
    for (int k = 0; k < n; ++k) {
        yb += y[k] * w->b[P[k]];
        ysum += y[k];
    }
    double ux = fmax(fabs(c->u_x_min), fabs(c->u_x_max)), uy = fmax(fabs(c->u_y_min), fabs(c->u_y_max));
    for (int i = 0; i < dim; ++i) {                          /* residual r_i = C_Pn,i + sum_k y_k C_Pk,i */
        double r = i < w->row_prefix[P[n]] ? w->C[P[n] * n_c + i] : 0.0;
        for (int k = 0; k < n; ++k)
            if (i < w->row_prefix[P[k]]) r += y[k] * w->C[P[k] * n_c + i];
        yb += fabs(r) * (i % 2 ? uy : ux);
    }
    return yb < -1e-9 * ysum;
}

/* The rows of the first horizon step (the first 12 rows of the hard layout, C and b built with row stride nu) involve
 * u_0 only: if they are infeasible, so is the hard problem. A 2-variable QP on them (the u_0 block of Hu, positive
 * definite when Hu is) decides it in a few cheap iterations; in most hard-infeasible calls the first step alone is
 * infeasible (the current state leaves no foot placement that keeps this step's CoM inside its bounds). Returns 1
 * with the Goldfarb-Idnani proof (active rows, then the violated row, indices of the hard layout) in w->active,
 * w->n_active; 0 if those rows are feasible (or the QP failed): the hard problem then needs its full solve. */
static int first_step_proof(AlipMpcWork *w, int nu, int *iters)
{
    double H0[4] = {w->Hu[0], w->Hu[1], w->Hu[nu], w->Hu[nu + 1]}, C0[12 * 2], x0[2];
    int na = 0, it = 0;
    for (int i = 0; i < 12; ++i) {
        C0[2 * i] = w->C[i * nu];
        C0[2 * i + 1] = w->C[i * nu + 1];
    }
    int code = dense_qp_solve(&w->qp, 2, 12, H0, w->hu, C0, w->b, NULL, x0, NULL, 0, w->cfg.max_iter, w->active, &na,
                              &it);
    *iters += it;
    w->n_active = na;
    return code == DENSE_QP_INFEASIBLE;
}

int alip_mpc_solve(AlipMpcWork *w, const AlipMpcInput *in, AlipMpcOutput *out)
{
    const AlipMpcConfig *c = &w->cfg;
    int N = c->N_s, nu = 2 * N, iters = 0, code = DENSE_QP_INFEASIBLE, soft = 0, solves = 0;
    int m_soft = 0;                                          /* > 0: the slack layout's rows are in C, b */
    memset(out, 0, sizeof *out);
    build_prediction(w, in);
    /* The factor of Hu serves both phases, and later calls while Hu is bit for bit the same. With (3.12) the impact
     * matrices, hence G and Hu, do not depend on the inputs: Hu and its factor from the first call are kept (only
     * the gradient hu is built per call). */
    int hu_kept = c->impact_map == ALIP_MPC_IMPACT_312 && w->fac.nc == nu;
    build_cost_u(w, !hu_kept);
    if (!hu_kept && (w->fac.nc != nu || memcmp(w->Hu, w->Hu_factored, (size_t)nu * nu * sizeof(double)) != 0)) {
        memcpy(w->Hu_factored, w->Hu, (size_t)nu * nu * sizeof(double));
        dense_qp_factor(&w->qp, &w->fac, nu, w->Hu, nu);   /* not positive definite: fac.nc = -1 */
    }
    if (c->slack_policy == 0) {
        /* Warm after a hard-infeasible call: if its proof holds on this call's rows, the hard problem is
         * infeasible without a solve (the slack problem below then decides between status 1 and 2). */
        /* (an optimal warm set may be empty: the unconstrained minimiser was the answer) */
        int m_hard = 0, have_warm = c->warm_start && (w->n_warm_hard > 0 || w->warm_hard_optimal);
        if (have_warm && !w->warm_hard_optimal) {
            /* The proof is checked on the rows of the slack layout, which the slack problem then uses as they are:
             * a hard row is its slack-layout row (soft_row; a merged x_c bound is the tighter of its two bounds),
             * bit for bit the same coefficients and right-hand side. */
            int Ps[ALIP_MPC_QP_NMAX], np = w->n_warm_hard, ok = np >= 2 && np <= 2 * N + 1;
            for (int k = 0; k < np && ok; ++k) {
                ok = w->warm_hard[k] >= 0 && w->warm_hard[k] < 12 * N;
                if (ok) Ps[k] = soft_row(w, w->warm_hard[k]);
            }
            if (ok) {
                int m = build_constraints(w, in, 7 * N, 1);
                if (proof_holds(w, 7 * N, m, Ps, np)) {
                    w->n_active = w->n_warm_hard - 1;        /* the proof's rows seed the slack problem */
                    memcpy(w->active, w->warm_hard, (size_t)w->n_active * sizeof(int));
                    m_hard = -1;
                    m_soft = m;
                }
            }
        } else if (!have_warm) {
            /* No warm start: the first step's rows alone often prove the hard problem infeasible (cheaply) */
            m_hard = build_constraints(w, in, nu, 0);
            solves++;
            if (first_step_proof(w, nu, &iters)) {
                int na = w->n_active;
                if (c->warm_start) {                         /* kept as the next call's proof, as in solve_phase */
                    memcpy(w->warm_hard, w->active, (size_t)na * sizeof(int));
                    w->n_warm_hard = na;
                    w->warm_hard[w->n_warm_hard++] = w->active[na];
                    w->warm_hard_optimal = 0;
                }
                m_hard = -1;
            }
        }
        if (m_hard >= 0) {
            code = solve_phase(w, in, 0, c->warm_start ? w->warm_hard : NULL, c->warm_start ? w->n_warm_hard : 0,
                               c->warm_start && w->warm_hard_optimal, &iters, m_hard);
            solves++;
        }
    }
    if (code != DENSE_QP_OPTIMAL) {
        /* The slack problem (4.13) with every slack (5 per step): it alone decides between status 1 and 2.
         * (No subset of the slacks: a subset problem is infeasible whenever an omitted slack is needed, and its
         * infeasibility proof is the least reliable part of any active-set method.) */
        soft = 1;
        int seed[ALIP_MPC_QP_NMAX], n_seed = 0, direct = 0;
        if (c->warm_start && w->n_warm_soft > 0) {           /* the last call's slack-problem active set */
            direct = 1;
            n_seed = w->n_warm_soft;
            memcpy(seed, w->warm_soft, (size_t)n_seed * sizeof(int));
        } else if (code == DENSE_QP_INFEASIBLE) {
            /* the rows of the hard problem's infeasibility proof: the slack problem usually needs them too */
            n_seed = w->n_active;
            for (int k = 0; k < n_seed; ++k) seed[k] = soft_row(w, w->active[k]);
        }
        code = solve_phase(w, in, 1, n_seed ? seed : NULL, n_seed, direct, &iters, m_soft);
        solves++;
    }
    out->qp_code = code;
    out->iterations = iters;
    out->qp_solves = solves;
    out->slack_columns = soft ? ALIP_MPC_NSLACK * N : 0;
    if (code == DENSE_QP_OPTIMAL) {
        for (int j = 0; j < N; ++j) {
            out->U[j][0] = w->z[2 * j];
            out->U[j][1] = w->z[2 * j + 1];
            for (int k = 0; k < ALIP_MPC_NSLACK && soft; ++k) {
                double l = fmax(0.0, w->z[slack_column(N, j, k)]);
                out->slack[j][k] = l;
                if (l > out->slack_kind_max[k]) out->slack_kind_max[k] = l;
            }
        }
        out->objective = objective(w, w->z, soft);
        double smax = 0.0;
        for (int k = 0; k < ALIP_MPC_NSLACK; ++k) smax = fmax(smax, out->slack_kind_max[k]);
        out->status = (soft && (c->slack_policy == 0 || smax > c->slack_tol)) ? ALIP_MPC_SLACK : ALIP_MPC_SOLVED;
    } else {
        /* Fallback: unconstrained minimiser of the hard cost, clipped to the outer foot-placement box. */
        int na = 0, it = 0;
        build_cost(w, nu);
        DenseQpStructure st = {0, NULL, NULL, w->fac.nc == nu ? &w->fac : NULL, DENSE_QP_TOL, 0};
        dense_qp_solve(&w->qp, nu, 0, w->H, w->h, w->C, w->b, &st, w->z, NULL, 0, 0, w->active, &na, &it);
        for (int j = 0; j < N; ++j) {
            double side = -(double)in->stance * ((j % 2) ? -1.0 : 1.0);
            double ux = fmin(fmax(w->z[2 * j], c->u_x_min - c->slack_max[3]), c->u_x_max + c->slack_max[3]);
            double sy = fmin(fmax(side * w->z[2 * j + 1], c->u_y_min - c->slack_max[4]), c->u_y_max + c->slack_max[4]);
            w->z[2 * j] = ux;
            w->z[2 * j + 1] = side * sy;
            out->U[j][0] = ux;
            out->U[j][1] = side * sy;
        }
        out->objective = objective(w, w->z, 0);
        out->status = ALIP_MPC_FALLBACK;
        w->n_warm_hard = w->n_warm_soft = 0;
        w->warm_hard_optimal = 0;
    }
    out->u[0] = out->U[0][0];
    out->u[1] = out->U[0][1];
    return out->status;
}
