/* Dense strictly convex QP by the dual active-set method of Goldfarb and Idnani (1983), C99.
 *
 *     minimise 1/2 x^T H x + g^T x   subject to   C x <= b      (H positive definite, n <= ALIP_MPC_QP_NMAX)
 *
 * No allocation: every array lives in AlipMpcQpWork (plain data, copyable with memcpy). Warm start: an initial
 * working set (e.g. the previous call's active set) is factorised, constraints with negative multipliers are
 * dropped until the start is dual feasible, and the ordinary Goldfarb-Idnani iteration continues from there.
 * The method detects infeasibility: a violated constraint that no primal step can reach and no dual step can
 * free is a certificate that the feasible set is empty.
 */
#ifndef ALIP_MPC_QP_H
#define ALIP_MPC_QP_H

/* Internal symbols stay hidden even in a rebuild without -fvisibility=hidden (only fmi2* leave the FMU). */
#if defined(__GNUC__)
#define ALIP_MPC_HIDDEN __attribute__((visibility("hidden")))
#else
#define ALIP_MPC_HIDDEN
#endif

#define ALIP_MPC_QP_NMAX 56   /* variables: 2 N_s foot placements + 5 N_s slacks, N_s <= 8 */
#define ALIP_MPC_QP_MMAX 168  /* constraint rows: 21 N_s */

enum { ALIP_MPC_QP_OPTIMAL = 0, ALIP_MPC_QP_INFEASIBLE = 1, ALIP_MPC_QP_MAXITER = 2, ALIP_MPC_QP_NOT_PD = 3 };

typedef struct {
    double L[ALIP_MPC_QP_NMAX * ALIP_MPC_QP_NMAX];  /* Cholesky factor of the coupled block of H (row-major, lower) */
    double J[ALIP_MPC_QP_NMAX * ALIP_MPC_QP_NMAX];  /* L^{-T} Q (row-major, rows in the order var), Q orthogonal */
    double R[ALIP_MPC_QP_NMAX * ALIP_MPC_QP_NMAX];  /* upper triangle of J^T N_active (row-major) */
    double d[ALIP_MPC_QP_NMAX], z[ALIP_MPC_QP_NMAX], r[ALIP_MPC_QP_NMAX], np_[ALIP_MPC_QP_NMAX];
    double xu[ALIP_MPC_QP_NMAX];                    /* unconstrained minimiser */
    double u[ALIP_MPC_QP_NMAX + 1];                 /* multipliers of the active constraints (>= 0) */
    int A[ALIP_MPC_QP_NMAX + 1];                    /* indices of the active constraints */
    int iq;                                         /* number of active constraints */
    int nd, ne;                                     /* diagonal variables; variables in the factorisation */
    int var[ALIP_MPC_QP_NMAX];                      /* row k < ne of J belongs to variable var[k] */
    int pos[ALIP_MPC_QP_NMAX];                      /* row of J of a variable (-1: not in the factorisation) */
} AlipMpcQpWork;

/* J_0 = L^{-T} of the leading nc x nc (coupled) block of H = L L^T (row stride ALIP_MPC_QP_NMAX, upper triangular):
 * computed once by alip_mpc_qp_factor and reused by every solve whose coupled block is that matrix. */
typedef struct {
    int nc;                                         /* size of the block; -1: none */
    double J0[ALIP_MPC_QP_NMAX * ALIP_MPC_QP_NMAX];
} AlipMpcQpFactor;

/* Optional sparsity the solver exploits (NULL: dense). The trailing n_diag variables have a diagonal, uncoupled
 * Hessian block (slacks); row i of C is zero outside its first row_prefix[i] columns and the column
 * row_extra[i] (-1: none). Entries of H and C outside that structure are not read. A diagonal variable enters the
 * factorisation only when a constraint that involves it is first considered, so the columns of slacks that no
 * such constraint touches cost nothing. */
typedef struct {
    int n_diag;
    const int *row_prefix;
    const int *row_extra;
    const AlipMpcQpFactor *factor;  /* NULL, or the factor of H's coupled block (then that block is not read) */
} AlipMpcQpStructure;

/* Factorise the nc x nc matrix Hc (row stride ldh) into f (w is scratch). Returns 0, or -1 (f->nc = -1) if Hc is
 * not positive definite. */
ALIP_MPC_HIDDEN int alip_mpc_qp_factor(AlipMpcQpWork *w, AlipMpcQpFactor *f, int nc, const double *Hc, int ldh);

/* Solve. C is m x n row-major. x (n) receives the solution. warm (n_warm indices, may be NULL) is the initial
 * working set. On return active[0..*n_active-1] holds the final active set (room for n + 1 entries), *iters the
 * number of constraints added or removed; on ALIP_MPC_QP_INFEASIBLE active[*n_active] is the violated row whose
 * normal is a non-positive combination of the active ones (with them, the infeasibility proof). Returns one of the
 * ALIP_MPC_QP_* codes. */
ALIP_MPC_HIDDEN int alip_mpc_qp_solve(AlipMpcQpWork *w, int n, int m, const double *H, const double *g,
                                      const double *C, const double *b, const AlipMpcQpStructure *st, double *x,
                                      const int *warm, int n_warm, int max_iter, int *active, int *n_active,
                                      int *iters);

#endif /* ALIP_MPC_QP_H */
