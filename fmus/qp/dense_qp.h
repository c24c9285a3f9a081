/* Dense strictly convex QP by the dual active-set method of Goldfarb and Idnani (1983), C99. The one QP solver of
 * the FMUs that need one (alip_mpc: the foot-placement QP (3.16)/(4.6) with slacks (4.13); io_nmpc_rabbit: the
 * Gauss-Newton SQP subproblem of (A.12)-(A.18)); each FMU compiles and ships this file in its sources/.
 *
 *     minimise 1/2 x^T H x + g^T x   subject to   C x <= b      (H positive definite, n <= DENSE_QP_NMAX)
 *
 * No allocation: every array lives in DenseQpWork (plain data, copyable with memcpy). Warm start: an initial
 * working set (e.g. the previous call's active set) is factorised, constraints with negative multipliers are
 * dropped until the start is dual feasible, and the ordinary Goldfarb-Idnani iteration continues from there.
 * The method detects infeasibility: a violated constraint that no primal step can reach and no dual step can
 * free is a certificate that the feasible set is empty.
 */
#ifndef DENSE_QP_H
#define DENSE_QP_H

/* Internal symbols stay hidden even in a rebuild without -fvisibility=hidden (only fmi2* leave the FMU). */
#if defined(__GNUC__)
#define DENSE_QP_HIDDEN __attribute__((visibility("hidden")))
#else
#define DENSE_QP_HIDDEN
#endif

#define DENSE_QP_NMAX 80    /* variables: io_nmpc_rabbit 4 N (N <= 20); alip_mpc 7 N_s (N_s <= 8) */
#define DENSE_QP_MMAX 261   /* constraint rows: io_nmpc_rabbit 13 N + 1; alip_mpc 21 N_s */
#define DENSE_QP_TOL 1e-11  /* default violation tolerance of a row (DenseQpStructure.tol = 0) */

enum { DENSE_QP_OPTIMAL = 0, DENSE_QP_INFEASIBLE = 1, DENSE_QP_MAXITER = 2, DENSE_QP_NOT_PD = 3 };

typedef struct {
    double L[DENSE_QP_NMAX * DENSE_QP_NMAX];  /* Cholesky factor of the coupled block of H (row-major, lower) */
    double J[DENSE_QP_NMAX * DENSE_QP_NMAX];  /* L^{-T} Q stored by columns (row k = column k; entries in the order var) */
    double R[DENSE_QP_NMAX * DENSE_QP_NMAX];  /* upper triangle of J^T N_active (row-major) */
    double d[DENSE_QP_NMAX], z[DENSE_QP_NMAX], r[DENSE_QP_NMAX], np_[DENSE_QP_NMAX];
    double xu[DENSE_QP_NMAX];                 /* unconstrained minimiser */
    double u[DENSE_QP_NMAX + 1];              /* multipliers of the active constraints (>= 0) */
    int A[DENSE_QP_NMAX + 1];                 /* indices of the active constraints */
    int iq;                                   /* number of active constraints */
    int nd, ne;                               /* diagonal variables; variables in the factorisation */
    int have_J;                               /* 0: J not formed yet (only L; formed when a row is violated) */
    int var[DENSE_QP_NMAX];                   /* entry k < ne of a column of J belongs to variable var[k] */
    int pos[DENSE_QP_NMAX];                   /* entry of a variable in the columns of J (-1: not in the factorisation) */
} DenseQpWork;

/* J_0 = L^{-T} of the leading nc x nc (coupled) block of H = L L^T (row stride DENSE_QP_NMAX, stored by columns
 * as J, i.e. L^{-1} row-major):
 * computed once by dense_qp_factor and reused by every solve whose coupled block is that matrix. */
typedef struct {
    int nc;                                   /* size of the block; -1: none */
    double J0[DENSE_QP_NMAX * DENSE_QP_NMAX];
} DenseQpFactor;

/* Optional structure and settings (NULL: dense, default tolerance). The trailing n_diag variables have a
 * diagonal, uncoupled Hessian block (slacks); row i of C is zero outside its first row_prefix[i] columns and the
 * column row_extra[i] (-1: none). Entries of H and C outside that structure are not read. A diagonal variable
 * enters the factorisation only when a constraint that involves it is first considered, so the columns of
 * slacks that no such constraint touches cost nothing. */
typedef struct {
    int n_diag;
    const int *row_prefix;          /* NULL: every row dense */
    const int *row_extra;           /* NULL: none */
    const DenseQpFactor *factor;    /* NULL, or the factor of H's coupled block (then that block is not read) */
    double tol;                     /* a row is violated when C_i x - b_i > tol (in the rows' units); 0: DENSE_QP_TOL */
    int warm_direct;                /* 1: first solve a warm working set of at most n - n_diag + 2 rows directly (one QR,
                                     * no Givens updates of J) and return it if it is optimal (usually, for a warm start
                                     * from the last call's answer); else the iterative warm start */
} DenseQpStructure;

/* Factorise the nc x nc matrix Hc (row stride ldh, lower triangle read) into f (w is scratch). Returns 0, or -1
 * (f->nc = -1) if Hc is not positive definite. */
DENSE_QP_HIDDEN int dense_qp_factor(DenseQpWork *w, DenseQpFactor *f, int nc, const double *Hc, int ldh);

/* Solve. H is n x n row-major (lower triangle read), C is m x n row-major. x (n) receives the solution. warm
 * (n_warm indices, may be NULL) is the initial working set. On return active[0..*n_active-1] holds the final
 * active set (room for n + 1 entries), *iters the number of constraints added or removed (also on failure); on
 * DENSE_QP_INFEASIBLE active[*n_active] is the violated row whose normal is a non-positive combination of the
 * active ones (with them, the infeasibility proof). Returns one of the DENSE_QP_* codes. */
DENSE_QP_HIDDEN int dense_qp_solve(DenseQpWork *w, int n, int m, const double *H, const double *g, const double *C,
                                   const double *b, const DenseQpStructure *st, double *x, const int *warm,
                                   int n_warm, int max_iter, int *active, int *n_active, int *iters);

#endif /* DENSE_QP_H */
