/* IO-NMPC of RABBIT (Gibson 2023, (A.12)-(A.18)): Gauss-Newton SQP on the condensed problem; each subproblem is
 * solved by the shared dense Goldfarb-Idnani QP (fmus/qp/dense_qp.c). Mirrors controllers/rabbit_ionmpc.py
 * (IONMPC, qp_dual_active_set). */
#ifndef IONMPC_CORE_H
#define IONMPC_CORE_H

#include "dense_qp.h"

#define IONMPC_NX 14                 /* state (q, dq) */
#define IONMPC_NU 4                  /* output-acceleration correction u_k of (A.12) */
#define IONMPC_NMAX 20               /* largest horizon */
#define IONMPC_NV (IONMPC_NU * IONMPC_NMAX)
#define IONMPC_NCS 12                /* per stage: friction 2 (A.17.1), torque 8 (A.17.2), friction 2 at the hold's end */
#define IONMPC_MMAX (IONMPC_NCS * IONMPC_NMAX + IONMPC_NMAX + 1)   /* + swing-height rows (A.18) */
#define IONMPC_NGAIT 26
#if IONMPC_NV > DENSE_QP_NMAX || IONMPC_MMAX > DENSE_QP_MMAX
#error "the IO-NMPC QP does not fit the shared solver (dense_qp.h)"
/* The SQP subproblem min 1/2 d'Hd + g'd s.t. G d <= h by the shared solver (dense_qp.c): H (n x n, row stride n,
 * lower triangle read), g, G (m x n, row stride n), h, rowlen in w; solution in w->d. Returns 1 when solved, 0 if
 * the QP is infeasible, H is not positive definite or 3 (n + m) active-set changes did not suffice; *changes:
 * active-set changes (additions + removals). */
int ionmpc_qp(IonmpcWork *w, int n, int m, int *changes);

#endif

typedef struct {
    int N;                           /* horizon before shrinking */
    double dt, mu, u_max, z_min, s_lo, s_hi;
    int swing_constraint;
    double q_y, q_dy, r, w_term;
    int max_iter;
    double tol;
    double gait[IONMPC_NGAIT];       /* [vec(alpha) (4 x 6), theta_begin, theta_end] */
    double Kp, Kd;
} IonmpcConfig;

typedef struct {
    double tau[4];                   /* first torque, N m */
    double lam[2];                   /* predicted stance force at node 0, N */
    double s;                        /* phase at x0 */
    int status;                      /* 0 converged, 1 iteration limit, 2 QP failed -> IO-L */
    int iterations, qp_iterations, horizon;
} IonmpcResult;

typedef struct {
    double U[IONMPC_NV];             /* controls of the current iterate, (4 x N) column-major */
    double X[IONMPC_NX * (IONMPC_NMAX + 1)];
    double Sx[IONMPC_NX * IONMPC_NV], Sn[IONMPC_NX * IONMPC_NV];   /* dx_k/dU */
    double H[IONMPC_NV * IONMPC_NV], g[IONMPC_NV];                 /* H (nv x nv, row stride nv) */
    double G[IONMPC_MMAX * IONMPC_NV], h[IONMPC_MMAX];             /* G row-major (m x nv, row stride nv) */
    double Jk[12 * IONMPC_NV], rk[12];   /* residual block of one node (<= 12 rows, row i at Jk + NV i) */
    int flags[IONMPC_NMAX + 1];
    int rowlen[IONMPC_MMAX];        /* nonzero prefix of each row of G (causality) */
    double d[IONMPC_NV];            /* QP solution: the SQP step */
    int qp_active[IONMPC_NV + 1];   /* its active set */
    DenseQpWork qp;
} IonmpcWork;

/* preview_k: node of (A.16) (0 = none), w: its disturbance (14). u_warm: warm start (4 x n_warm) or NULL. */
int ionmpc_solve(IonmpcWork *w, const IonmpcConfig *cfg, const double *x0, int left_stance, int preview_k,
                 const double *pw, const double *u_warm, int n_warm, IonmpcResult *res);

/* The SQP subproblem min 1/2 d'Hd + g'd s.t. G d <= h by the shared solver (dense_qp.c): H (n x n, row stride n,
 * lower triangle read), g, G (m x n, row stride n), h, rowlen in w; solution in w->d. Returns 1 when solved, 0 if
 * the QP is infeasible, H is not positive definite or 3 (n + m) active-set changes did not suffice; *changes:
 * active-set changes (additions + removals). */
int ionmpc_qp(IonmpcWork *w, int n, int m, int *changes);

#endif
