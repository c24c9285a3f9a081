/* IO-NMPC of RABBIT (Gibson 2023, (A.12)-(A.18)): Gauss-Newton SQP on the condensed problem with a dense
 * dual active-set QP (Goldfarb-Idnani). Mirrors controllers/rabbit_ionmpc.py (IONMPC, qp_dual_active_set). */
#ifndef IONMPC_CORE_H
#define IONMPC_CORE_H

#define IONMPC_NX 14                 /* state (q, dq) */
#define IONMPC_NU 4                  /* output-acceleration correction u_k of (A.12) */
#define IONMPC_NMAX 20               /* largest horizon */
#define IONMPC_NV (IONMPC_NU * IONMPC_NMAX)
#define IONMPC_NCS 12                /* per stage: friction 2 (A.17.1), torque 8 (A.17.2), friction 2 at the hold's end */
#define IONMPC_MMAX (IONMPC_NCS * IONMPC_NMAX + IONMPC_NMAX + 1)   /* + swing-height rows (A.18) */
#define IONMPC_NGAIT 26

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
    double H[IONMPC_NV * IONMPC_NV], g[IONMPC_NV];
    double G[IONMPC_MMAX * IONMPC_NV], h[IONMPC_MMAX];             /* G row-major (m x nv) */
    double Jk[12 * IONMPC_NV], rk[12];   /* residual block of one node (<= 12 rows, row i at Jk + NV i) */
    int flags[IONMPC_NMAX + 1];
    int rowlen[IONMPC_MMAX];        /* nonzero prefix of each row of G (causality) */
    /* QP (ionmpc_qp): solution d, J = L^-T Q (n x n, column-major), R (upper triangular, q x q, leading
     * dimension n), J' a_p, primal direction, dual direction, multipliers and rows of the active set */
    double d[IONMPC_NV], J[IONMPC_NV * IONMPC_NV], R[IONMPC_NV * IONMPC_NV];
    double dv[IONMPC_NV], pdir[IONMPC_NV], r[IONMPC_NV], zA[IONMPC_NV];
    int act[IONMPC_NV], active[IONMPC_MMAX];
} IonmpcWork;

/* preview_k: node of (A.16) (0 = none), w: its disturbance (14). u_warm: warm start (4 x n_warm) or NULL. */
int ionmpc_solve(IonmpcWork *w, const IonmpcConfig *cfg, const double *x0, int left_stance, int preview_k,
                 const double *pw, const double *u_warm, int n_warm, IonmpcResult *res);

/* min 1/2 d'Hd + g'd s.t. G d <= h (H = w->H, g, G row-major m x n, h in w); solution in w->d. Returns 1 when
 * solved, 0 if the QP is infeasible, H is not positive definite or max_changes active-set changes did not
 * suffice; *changes: active-set changes (additions + removals). */
int ionmpc_qp(IonmpcWork *w, int n, int m, int max_changes, int *changes);

#endif
