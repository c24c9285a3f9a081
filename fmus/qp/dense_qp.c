/* Goldfarb-Idnani dual active-set QP (see dense_qp.h).
 *
 * D. Goldfarb and A. Idnani, "A numerically stable dual method for solving strictly convex quadratic
 * programs", Math. Programming 27 (1983). Implementation follows the paper's factorised form: J = L^{-T} Q with
 * J^T N_active = [R; 0], updated by Givens rotations when a constraint is added or dropped. Constraints are
 * stored as C x <= b; internally the paper's form a^T x >= beta uses a = -C_i, beta = -b_i, so the slack of row
 * i is s_i = b_i - C_i x (violated when negative).
 */
#include "dense_qp.h"

#include <math.h>
#include <string.h>

#define NM DENSE_QP_NMAX
#define QP_DEP 1e-10        /* |d_2| <= QP_DEP |d|: the new normal depends on the active ones */
#define DIRECT_EXTRA 2      /* the direct warm start is tried for at most n_c + DIRECT_EXTRA rows (see warm_direct) */

/* w->R[i][j] etc. with a fixed row stride NM. J is stored by columns: AT(w->J, k, i) is the paper's J[i][k], so
 * that a Givens rotation of two columns of J (the inner loop of every update) runs over two contiguous rows. */
#define AT(M, i, j) ((M)[(i) * NM + (j)])

/* The elementwise loops (rotations, z = J_2 d_2) are vectorised; no reduction is, so the arithmetic and its order
 * are those of the scalar code. */
#define VECTORISED __attribute__((optimize("tree-vectorize")))

/* sqrt(a^2 + b^2): libm's hypot only where the plain formula would overflow or underflow (|a|, |b| beyond about
 * 1e154 or all below 1e-154), a quarter of the cost of the Givens rotations otherwise. */
static double norm2(double a, double b)
{
    double h = sqrt(a * a + b * b);
    return (h > 1e-150 && h < 1e150) ? h : hypot(a, b);
}

/* Hc = L L^T (nc x nc, row stride ldh, lower triangle read; L in w->L). Returns -1 if Hc is not positive definite. */
static int cholesky_block(DenseQpWork *w, const double *Hc, int ldh, int nc)
{
    for (int j = 0; j < nc; ++j) {
        double s = Hc[j * ldh + j];
        for (int k = 0; k < j; ++k) s -= AT(w->L, j, k) * AT(w->L, j, k);
        if (!(s > 0.0) || !isfinite(s)) return -1;
        double ljj = sqrt(s);
        AT(w->L, j, j) = ljj;
        for (int i = j + 1; i < nc; ++i) {
            double t = Hc[i * ldh + j];
            for (int k = 0; k < j; ++k) t -= AT(w->L, i, k) * AT(w->L, j, k);
            AT(w->L, i, j) = t / ljj;
        }
    }
    return 0;
}

/* J = L^{-T} (nc x nc, upper triangular) from w->L, stored by columns (see AT), i.e. as L^{-1} row-major: column j
 * of L^{-1} by forward substitution. */
static void inverse_transpose(const DenseQpWork *w, int nc, double *J)
{
    for (int j = 0; j < nc; ++j) {
        for (int i = 0; i < j; ++i) AT(J, i, j) = 0.0;
        for (int i = j; i < nc; ++i) {
            double t = (i == j) ? 1.0 : 0.0;
            for (int k = j; k < i; ++k) t -= AT(w->L, i, k) * AT(J, k, j);
            AT(J, i, j) = t / AT(w->L, i, i);
        }
    }
}

int dense_qp_factor(DenseQpWork *w, DenseQpFactor *f, int nc, const double *Hc, int ldh)
{
    f->nc = -1;
    if (nc < 1 || nc > NM || cholesky_block(w, Hc, ldh, nc) != 0) return -1;
    inverse_transpose(w, nc, f->J0);
    f->nc = nc;
    return 0;
}

/* The factorisation of H on the leading nc = n - nd variables (the coupled block): J = L^{-T} from the cached
 * factor when one is given, else only L here and J formed when a constraint is first considered (ensure_J; a QP
 * whose unconstrained minimiser is feasible never needs it). The trailing nd variables have a diagonal, uncoupled
 * Hessian block: they enter the factorisation only when a constraint first involves one of them (activate());
 * until then each sits at its unconstrained minimiser -g_k / H_kk, which no active constraint moves. J is kept in
 * reduced coordinates: row k belongs to variable w->var[k], k < w->ne. */
static int cholesky(DenseQpWork *w, int n, int nd, const double *H, const DenseQpFactor *f)
{
    int nc = n - nd;
    for (int j = nc; j < n; ++j)
        if (!(H[j * n + j] > 0.0) || !isfinite(H[j * n + j])) return -1;
    if (f && f->nc == nc) {
        for (int j = 0; j < nc; ++j) memcpy(&AT(w->J, j, 0), &AT(f->J0, j, 0), (size_t)nc * sizeof(double));
        w->have_J = 1;
    } else if (cholesky_block(w, H, n, nc) != 0) {
        return -1;
    } else {
        w->have_J = 0;
    }
    for (int k = 0; k < n; ++k) {
        w->var[k] = k;
        w->pos[k] = k < nc ? k : -1;
    }
    w->ne = nc;
    w->nd = nd;
    return 0;
}

/* Form J = L^{-T} on the coupled block if only L is there (before any diagonal variable has entered). */
static void ensure_J(DenseQpWork *w)
{
    if (w->have_J) return;
    inverse_transpose(w, w->ne, w->J);
    w->have_J = 1;
}

/* Bring diagonal variable e into the factorisation: a new row and column of J, the column a null-space direction
 * of the active normals (which do not involve e); R, the active set and x are unchanged. This is exactly the
 * factorisation of the full problem restricted to the variables involved so far. */
static void activate(DenseQpWork *w, int n, const double *H, int e)
{
    int r = w->ne++;
    for (int k = 0; k < r; ++k) AT(w->J, k, r) = AT(w->J, r, k) = 0.0;   /* symmetric: the layout does not matter */
    AT(w->J, r, r) = 1.0 / sqrt(H[e * n + e]);
    w->var[r] = e;
    w->pos[e] = r;
}

/* d = J^T v for a v in reduced coordinates with non-zero entries only at v_idx[0..nv-1]: d_k is the dot product of
 * column k of J (a row of w->J) with v over those entries, summed in their order. */
static void jt_times(const DenseQpWork *w, const double *v, const int *v_idx, int nv, double *d)
{
    int ne = w->ne, nz = 0, iz[NM];
    double vz[NM];
    for (int q = 0; q < nv; ++q)
        if (v[v_idx[q]] != 0.0) {
            iz[nz] = v_idx[q];
            vz[nz++] = v[v_idx[q]];
        }
    for (int k = 0; k < ne; ++k) {
        const double *Jk = &w->J[k * NM];
        double s = 0.0;
        for (int q = 0; q < nz; ++q) s += Jk[iz[q]] * vz[q];
        d[k] = s;
    }
}

/* The normal n with d = J^T n is linearly independent of the iq active normals iff its part d[iq..ne-1] outside
 * their span is non-zero; numerically, iff |d[iq..ne-1]| > QP_DEP |d| (relative, so invariant to the scaling of
 * the row). This is the only dependence test: the primal step, the warm start and add_constraint all use it,
 * so a constraint the step has decided to add can always be added (the rotations below preserve that norm,
 * and it becomes the new diagonal entry of R). */
static int independent(const double *d, int iq, int ne)
{
    double dd = 0.0, dd2 = 0.0;
    for (int k = 0; k < ne; ++k) dd += d[k] * d[k];
    for (int k = iq; k < ne; ++k) dd2 += d[k] * d[k];
    return dd2 > QP_DEP * QP_DEP * dd;
}

/* Columns a and b of J (rows a, b of w->J) rotated by (cc, ss) with xny = ss / (1 + cc): a' = cc a + ss b,
 * b' = xny (a + a') - b (the paper's form). */
VECTORISED static void rotate_pair(double *restrict ja, double *restrict jb, int ne, double cc, double ss, double xny)
{
    for (int k = 0; k < ne; ++k) {
        double t1 = ja[k], t2 = jb[k];
        ja[k] = t1 * cc + t2 * ss;
        jb[k] = xny * (t1 + ja[k]) - t2;
    }
}

/* Givens rotation of columns a and b of J that moves d[b] into d[a] (d[b] = 0); the caller has d[b] != 0. */
static void rotate_columns(DenseQpWork *w, double *d, int a, int b)
{
    double cc = d[a], ss = d[b], h = norm2(cc, ss);
    d[b] = 0.0;
    ss /= h;
    cc /= h;
    if (cc < 0.0) {
        cc = -cc;
        ss = -ss;
        d[a] = -h;
    } else {
        d[a] = h;
    }
    rotate_pair(&w->J[a * NM], &w->J[b * NM], w->ne, cc, ss, ss / (1.0 + cc));
}

/* z += a y (n entries) */
VECTORISED static void axpy(double *restrict z, const double *restrict y, double a, int n)
{
    for (int i = 0; i < n; ++i) z[i] += y[i] * a;
}

/* Append an independent constraint (see independent()) with d = J^T n: rotate the non-zero entries of
 * d[iq..ne-1] onto one (columns of J follow; zero entries cost nothing), move it to column iq (the order of the
 * columns iq..ne-1, a basis of the null space of the active normals, is free), and append the new R column. */
static void add_constraint(DenseQpWork *w, double *d)
{
    int iq = w->iq, q = -1, ne = w->ne;             /* q: lowest index with d[q] != 0 seen so far */
    for (int j = ne - 1; j >= iq; --j) {
        if (d[j] == 0.0) continue;
        if (q >= 0) rotate_columns(w, d, j, q);
        q = j;
    }
    if (q > iq) {
        for (int k = 0; k < ne; ++k) {
            double t = AT(w->J, iq, k);
            AT(w->J, iq, k) = AT(w->J, q, k);
            AT(w->J, q, k) = t;
        }
        d[iq] = d[q];
        d[q] = 0.0;
    }
    w->iq = ++iq;
    for (int i = 0; i < iq; ++i) AT(w->R, i, iq - 1) = d[i];
}

/* Remove active constraint at position l; the candidate slot iq (A, u) moves down with the others. */
static void delete_constraint(DenseQpWork *w, int l)
{
    int iq = w->iq, ne = w->ne;
    for (int i = l; i < iq - 1; ++i) {
        w->A[i] = w->A[i + 1];
        w->u[i] = w->u[i + 1];
        for (int j = 0; j < iq; ++j) AT(w->R, j, i) = AT(w->R, j, i + 1);
    }
    w->A[iq - 1] = w->A[iq];
    w->u[iq - 1] = w->u[iq];
    w->A[iq] = -1;
    w->u[iq] = 0.0;
    for (int j = 0; j < iq; ++j) AT(w->R, j, iq - 1) = 0.0;
    w->iq = --iq;
    for (int j = l; j < iq; ++j) {
        if (AT(w->R, j + 1, j) == 0.0) continue;    /* R is already triangular in this column */
        double cc = AT(w->R, j, j), ss = AT(w->R, j + 1, j), h = norm2(cc, ss);
        cc /= h;
        ss /= h;
        AT(w->R, j + 1, j) = 0.0;
        if (cc < 0.0) {
            AT(w->R, j, j) = -h;
            cc = -cc;
            ss = -ss;
        } else {
            AT(w->R, j, j) = h;
        }
        double xny = ss / (1.0 + cc);
        for (int k = j + 1; k < iq; ++k) {
            double t1 = AT(w->R, j, k), t2 = AT(w->R, j + 1, k);
            AT(w->R, j, k) = t1 * cc + t2 * ss;
            AT(w->R, j + 1, k) = xny * (t1 + AT(w->R, j, k)) - t2;
        }
        rotate_pair(&w->J[j * NM], &w->J[(j + 1) * NM], ne, cc, ss, xny);
    }
}

/* Row structure of C: row i is zero outside its first prefix[i] columns and the column extra[i] (-1: none). */
typedef struct {
    int prefix[DENSE_QP_MMAX], extra[DENSE_QP_MMAX];
} RowShape;

static void row_shape(const DenseQpStructure *st, int n, int m, RowShape *rs)
{
    for (int i = 0; i < m; ++i) {
        rs->prefix[i] = (st && st->row_prefix) ? st->row_prefix[i] : n;
        rs->extra[i] = (st && st->row_extra && st->row_extra[i] >= rs->prefix[i]) ? st->row_extra[i] : -1;
    }
}

/* s_i = b_i - C_i x, the slack of row i (violated when negative). */
static inline double row_slack(const double *C, const double *b, int n, int i, const double *x, const RowShape *rs)
{
    const double *Ci = &C[i * n];
    double s = b[i];
    for (int k = 0; k < rs->prefix[i]; ++k) s -= Ci[k] * x[k];
    if (rs->extra[i] >= 0) s -= Ci[rs->extra[i]] * x[rs->extra[i]];
    return s;
}

/* Solve R^T v = rhs (forward) into v, then R y = v (back) into y; both of length iq. */
static void r_solves(const DenseQpWork *w, const double *rhs, double *v, double *y)
{
    int iq = w->iq;
    for (int k = 0; k < iq; ++k) {
        double t = rhs[k];
        for (int j = 0; j < k; ++j) t -= AT(w->R, j, k) * v[j];
        v[k] = t / AT(w->R, k, k);
    }
    for (int k = iq - 1; k >= 0; --k) {
        double t = v[k];
        for (int j = k + 1; j < iq; ++j) t -= AT(w->R, k, j) * y[j];
        y[k] = t / AT(w->R, k, k);
    }
}

/* The normal n = -C_i of row i in reduced coordinates (np_, non-zero entries listed in idx; returns their
 * count), bringing the row's diagonal variable into the factorisation if it is not there yet. */
static int row_normal(DenseQpWork *w, int n, const double *H, const double *C, int i, const RowShape *rs, int *idx)
{
    const double *Ci = &C[i * n];
    int nc = n - w->nd, np = rs->prefix[i], e = rs->extra[i], nv = 0;
    ensure_J(w);
    for (int k = nc; k < np; ++k)
        if (w->pos[k] < 0) activate(w, n, H, k);
    if (e >= 0 && w->pos[e] < 0) activate(w, n, H, e);
    for (int k = 0; k < w->ne; ++k) w->np_[k] = 0.0;
    for (int k = 0; k < np; ++k) {
        w->np_[w->pos[k]] = -Ci[k];
        idx[nv++] = w->pos[k];
    }
    if (e >= 0) {
        w->np_[w->pos[e]] = -Ci[e];
        idx[nv++] = w->pos[e];
    }
    return nv;
}

/* The warm working set solved directly (DenseQpStructure.warm_direct): the whitened normals V = J^T N of the rows of
 * warm (in that order, a row skipped when its normal depends on the earlier ones, as in the iterative warm start)
 * are factorised by Householder reflections, V = Q [R; 0], instead of the Givens updates of J; the multipliers follow
 * from R^T R y = C_W x_u - b_W and the point from x = x_u + J Q [R^{-T}(C_W x_u - b_W); 0], the same formulas as the
 * iterative warm start. Accepted only if every multiplier is >= 0, every other row holds (C_i x - b_i <= tol) and the
 * working set's rows hold with equality (|C_i x - b_i| <= tol, a check of the computation itself): then
 * the working set is optimal and x, w->A, w->u, w->iq are the answer. Returns 1 then, 0 otherwise (w->J untouched;
 * w->L, w->R, w->A, w->u used as scratch: the caller starts the iterative warm start from iq = 0). J must be the
 * initial factor (no diagonal variable active). The QR costs O(k^2 n_e) against the O(k n_e^2) of the Givens updates
 * it replaces; with more rows than the coupled variables (plus DIRECT_EXTRA) it saves little and, when the set is not
 * optimal, adds the most to the iterative warm start that follows (measured on the ALIP-MPC slack problem), so the
 * caller tries it only up to that size. */
static int warm_direct(DenseQpWork *w, int n, int m, const double *H, const double *C, const double *b,
                       const RowShape *rs, const int *warm, int n_warm, double tol, double *x)
{
    int nc = n - w->nd, ne = nc, k = 0, coord[NM];  /* coord[e]: whitened coordinate of diagonal variable e */
    int ev[NM];                                     /* the diagonal variable of coordinate ne > nc */
    double beta[NM + 1], rhs[NM + 1], v[NM + 1], y[NM + 1], wv[NM];
    unsigned char in_w[DENSE_QP_MMAX];
    memset(in_w, 0, (size_t)m);
    for (int e = 0; e < n; ++e) coord[e] = e < nc ? e : -1;
    for (int q = 0; q < n_warm && k < n; ++q) {
        int i = warm[q];
        if (i < 0 || i >= m || in_w[i]) continue;
        const double *Ci = &C[i * n];
        int np = rs->prefix[i], pc = np < nc ? np : nc, ex = rs->extra[i];
        double *a = &AT(w->L, k, 0);                /* column k of V, then its reflector */
        for (int e = nc; e < np; ++e)
            if (coord[e] < 0) { ev[ne] = e; coord[e] = ne++; }
        if (ex >= nc && coord[ex] < 0) { ev[ne] = ex; coord[ex] = ne++; }
        for (int r = 0; r < n; ++r) a[r] = 0.0;       /* n: every coordinate a later row may bring in */
        for (int r = 0; r < nc; ++r) {              /* (J^T n)_r = sum_{j <= r} J[j][r] n_j, n = -C_i */
            double t = 0.0;
            const double *Jr = &AT(w->J, r, 0);
            for (int j = 0; j < pc && j <= r; ++j) t -= Jr[j] * Ci[j];
            if (ex >= 0 && ex < nc && ex <= r) t -= Jr[ex] * Ci[ex];
            a[r] = t;
        }
        for (int e = nc; e < np; ++e) a[coord[e]] = -Ci[e] / sqrt(H[e * n + e]);
        if (ex >= nc) a[coord[ex]] = -Ci[ex] / sqrt(H[ex * n + ex]);
        for (int p = 0; p < k; ++p) {               /* apply the accepted reflections */
            const double *h = &AT(w->L, p, 0);
            double t = 0.0;
            for (int r = p; r < ne; ++r) t += h[r] * a[r];
            axpy(a + p, h + p, -(t * beta[p]), ne - p);
        }
        double dd = 0.0, dd2 = 0.0;
        for (int r = 0; r < ne; ++r) dd += a[r] * a[r];
        for (int r = k; r < ne; ++r) dd2 += a[r] * a[r];
        if (!(dd2 > QP_DEP * QP_DEP * dd)) continue; /* depends on the accepted rows: skipped */
        double sg = sqrt(dd2), alpha = a[k] < 0.0 ? sg : -sg;
        for (int r = 0; r < k; ++r) AT(w->R, r, k) = a[r];
        AT(w->R, k, k) = alpha;
        a[k] -= alpha;                              /* h = a[k:] - alpha e_k, H = I - beta h h^T */
        beta[k] = 1.0 / (sg * (sg + fabs(a[k] + alpha)));
        for (int r = 0; r < k; ++r) a[r] = 0.0;
        w->A[k++] = i;
        in_w[i] = 1;
    }
    if (k == 0) return 0;
    w->iq = k;
    for (int q = 0; q < k; ++q) rhs[q] = -row_slack(C, b, n, w->A[q], w->xu, rs);
    r_solves(w, rhs, v, y);
    for (int q = 0; q < k; ++q)
        if (!(y[q] >= 0.0)) return 0;
    for (int r = 0; r < ne; ++r) wv[r] = r < k ? v[r] : 0.0;   /* wv = Q [v; 0] */
    for (int p = k - 1; p >= 0; --p) {
        const double *h = &AT(w->L, p, 0);
        double t = 0.0;
        for (int r = p; r < ne; ++r) t += h[r] * wv[r];
        axpy(wv + p, h + p, -(t * beta[p]), ne - p);
    }
    for (int j = 0; j < nc; ++j) {                  /* x = x_u + J wv */
        double t = w->xu[j];
        for (int r = j; r < nc; ++r) t += AT(w->J, r, j) * wv[r];
        x[j] = t;
    }
    for (int r = nc; r < ne; ++r) x[ev[r]] = w->xu[ev[r]] + wv[r] / sqrt(H[ev[r] * n + ev[r]]);
    for (int i = 0; i < m; ++i) {                   /* every other row holds, the working set with equality */
        double si = row_slack(C, b, n, i, x, rs);
        if (si < -tol || (in_w[i] && si > tol)) return 0;
    }
    for (int q = 0; q < k; ++q) w->u[q] = y[q];
    return 1;
}

int dense_qp_solve(DenseQpWork *w, int n, int m, const double *H, const double *g, const double *C,
                   const double *b, const DenseQpStructure *st, double *x, const int *warm, int n_warm,
                   int max_iter, int *active, int *n_active, int *iters)
{
    unsigned char is_active[DENSE_QP_MMAX];
    double rhs[NM + 1], v[NM + 1], y[NM + 1];
    int idx[NM];
    RowShape rs;
    int it = 0, status = DENSE_QP_OPTIMAL;
    const double tol = (st && st->tol > 0.0) ? st->tol : DENSE_QP_TOL;
    *n_active = 0;
    *iters = 0;
    if (n < 1 || n > NM || m < 0 || m > DENSE_QP_MMAX) return DENSE_QP_NOT_PD;
    int nd = st ? st->n_diag : 0, nc = n - (st ? st->n_diag : 0);
    if (nd < 0 || nd > n) return DENSE_QP_NOT_PD;
    if (cholesky(w, n, nd, H, st ? st->factor : NULL) != 0) return DENSE_QP_NOT_PD;
    row_shape(st, n, m, &rs);
    memset(is_active, 0, (size_t)m);
    w->iq = 0;
    /* unconstrained minimiser x_u = -H^{-1} g on the coupled block: -J J^T g with a cached factor, else
     * L y = g, L^T x_u = -y; -g_k / H_kk on the diagonal block */
    for (int k = 0; k < NM; ++k) idx[k] = k;
    if (w->have_J) {
        jt_times(w, g, idx, nc, w->d);
        for (int i = 0; i < nc; ++i) {
            double s = 0.0;
            for (int k = i; k < nc; ++k) s += AT(w->J, k, i) * w->d[k];
            w->xu[i] = -s;
        }
    } else {
        for (int i = 0; i < nc; ++i) {
            double s = g[i];
            for (int k = 0; k < i; ++k) s -= AT(w->L, i, k) * w->d[k];
            w->d[i] = s / AT(w->L, i, i);
        }
        for (int i = nc - 1; i >= 0; --i) {
            double s = -w->d[i];
            for (int k = i + 1; k < nc; ++k) s -= AT(w->L, k, i) * w->xu[k];
            w->xu[i] = s / AT(w->L, i, i);
        }
    }
    for (int i = nc; i < n; ++i) w->xu[i] = -g[i] / H[i * n + i];
    memcpy(x, w->xu, (size_t)n * sizeof(double));

    /* ---- warm start: factorise the given working set, drop negative multipliers, jump to its minimiser --- */
    if (warm != NULL && n_warm > 0 && n_warm <= nc + DIRECT_EXTRA && st && st->warm_direct) {
        ensure_J(w);
        if (warm_direct(w, n, m, H, C, b, &rs, warm, n_warm, tol, x)) goto done;
        w->iq = 0;                                   /* not optimal: the iterative warm start below */
        memcpy(x, w->xu, (size_t)n * sizeof(double));
    }
    if (warm != NULL && n_warm > 0) {
        for (int q = 0; q < n_warm && w->iq < n; ++q) {
            int i = warm[q];
            if (i < 0 || i >= m || is_active[i]) continue;
            int nv = row_normal(w, n, H, C, i, &rs, idx);
            jt_times(w, w->np_, idx, nv, w->d);
            if (!independent(w->d, w->iq, w->ne)) continue;
            w->A[w->iq] = i;
            add_constraint(w, w->d);
            is_active[i] = 1;
        }
        for (;;) {
            if (w->iq == 0) break;
            for (int k = 0; k < w->iq; ++k) rhs[k] = -row_slack(C, b, n, w->A[k], w->xu, &rs);
            r_solves(w, rhs, v, y);
            int worst = -1;
            double ymin = 0.0;
            for (int k = 0; k < w->iq; ++k)
                if (y[k] < ymin) {
                    ymin = y[k];
                    worst = k;
                }
            if (worst < 0) break;
            is_active[w->A[worst]] = 0;
            w->A[w->iq] = -1;
            w->u[w->iq] = 0.0;
            delete_constraint(w, worst);
        }
        if (w->iq > 0) {
            for (int i = 0; i < w->ne; ++i) {
                int vi = w->var[i];
                double s = w->xu[vi];
                for (int k = 0; k < w->iq; ++k) s += AT(w->J, k, i) * v[k];
                x[vi] = s;
            }
            for (int k = 0; k < w->iq; ++k) w->u[k] = y[k];
        }
    }

    /* ---- Goldfarb-Idnani iteration ---------------------------------------------------------------------- */
    for (;;) {
        int ip = -1;
        double smin = -tol;
        for (int i = 0; i < m; ++i) {
            if (is_active[i]) continue;
            double s = row_slack(C, b, n, i, x, &rs);
            if (s < smin) {
                smin = s;
                ip = i;
            }
        }
        if (ip < 0) break;                                   /* primal feasible: optimal */
        if (it >= max_iter) {
            status = DENSE_QP_MAXITER;
            break;
        }
        int nv = row_normal(w, n, H, C, ip, &rs, idx);
        w->A[w->iq] = ip;
        w->u[w->iq] = 0.0;
        double ss = smin;
        for (;;) {                                           /* step 2 of the paper */
            if (++it > max_iter) {
                status = DENSE_QP_MAXITER;
                goto done;
            }
            int iq = w->iq, ne = w->ne;
            jt_times(w, w->np_, idx, nv, w->d);
            double zn = 0.0;
            for (int i = 0; i < ne; ++i) w->z[i] = 0.0;     /* primal direction z = J_2 d_2 */
            for (int k = iq; k < ne; ++k)
                if (w->d[k] != 0.0) axpy(w->z, &w->J[k * NM], w->d[k], ne);
            for (int q = 0; q < nv; ++q) zn += w->z[idx[q]] * w->np_[idx[q]];
            for (int k = iq - 1; k >= 0; --k) {             /* dual direction r = R^{-1} d_1 */
                double s = w->d[k];
                for (int j = k + 1; j < iq; ++j) s -= AT(w->R, k, j) * w->r[j];
                w->r[k] = s / AT(w->R, k, k);
            }
            double t1 = INFINITY, t2 = INFINITY;
            int l = -1;
            for (int k = 0; k < iq; ++k)
                if (w->r[k] > 0.0 && w->u[k] / w->r[k] < t1) {
                    t1 = w->u[k] / w->r[k];
                    l = k;
                }
            int dependent = !independent(w->d, iq, ne) || !(zn > 0.0);
            if (!dependent) t2 = -ss / zn;
            double t = t1 < t2 ? t1 : t2;
            if (isinf(t)) {                                  /* no primal or dual step: infeasible */
                status = DENSE_QP_INFEASIBLE;
                goto done;
            }
            for (int k = 0; k < iq; ++k) w->u[k] -= t * w->r[k];
            w->u[iq] += t;
            if (isinf(t2)) {                                 /* dual step only, then drop the blocking one */
                is_active[w->A[l]] = 0;
                delete_constraint(w, l);
                continue;
            }
            for (int i = 0; i < ne; ++i) x[w->var[i]] += t * w->z[i];
            if (t == t2) {                                   /* full step: the candidate becomes active */
                add_constraint(w, w->d);
                is_active[ip] = 1;
                break;
            }
            is_active[w->A[l]] = 0;                          /* partial step: drop the blocking constraint */
            delete_constraint(w, l);
            ss = row_slack(C, b, n, ip, x, &rs);
        }
    }
done:
    *iters = it;
    *n_active = w->iq;
    for (int k = 0; k < w->iq; ++k) active[k] = w->A[k];
    if (status == DENSE_QP_INFEASIBLE) active[w->iq] = w->A[w->iq];   /* the candidate: the violated row */
    return status;
}
