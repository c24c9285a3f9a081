"""The FMUs' shared dense QP solver (fmus/qp/dense_qp.c, Goldfarb-Idnani) against an independent reference: the
KKT conditions solved on every set of active rows (enumeration), which finds the unique minimiser of a strictly
convex QP, or proves by exhausting the sets that the feasible set is empty."""
import ctypes
import itertools
import subprocess

import numpy as np
import pytest

from fmus import build

QP_DIR = build.FMUS_DIR / "qp"
OPTIMAL, INFEASIBLE, MAXITER, NOT_PD = 0, 1, 2, 3      # DENSE_QP_* of dense_qp.h

WRAPPER = r"""
#include <stddef.h>
#include "dense_qp.h"
static DenseQpWork w;
static DenseQpFactor f;
__attribute__((visibility("default")))
int qp_case(int n, int m, const double *H, const double *g, const double *C, const double *b, int n_diag,
            const int *prefix, const int *extra, int use_factor, double tol, const int *warm, int n_warm,
            int direct, int max_iter, double *x, int *active, int *n_active, int *iters) {
    DenseQpStructure st;
    st.n_diag = n_diag;
    st.row_prefix = prefix;
    st.row_extra = extra;
    st.factor = NULL;
    st.tol = tol;
    st.warm_direct = direct;
    if (use_factor) {
        if (dense_qp_factor(&w, &f, n - n_diag, H, n) != 0) return -1;
        st.factor = &f;
    }
    return dense_qp_solve(&w, n, m, H, g, C, b, &st, x, warm, n_warm, max_iter, active, n_active, iters);
}
"""


@pytest.fixture(scope="module")
def qp(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dense_qp")
    (tmp / "wrapper.c").write_text(WRAPPER)
    so = tmp / "dense_qp.so"
    subprocess.run([build.CC, *build.BASE_FLAGS, *build.STRICT_FLAGS, "-shared", "-I", str(QP_DIR), "-o", str(so),
                    str(tmp / "wrapper.c"), str(QP_DIR / "dense_qp.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    dp = np.ctypeslib.ndpointer(np.float64, flags="C")
    ip = np.ctypeslib.ndpointer(np.int32, flags="C")
    ci = ctypes.c_int
    lib.qp_case.argtypes = [ci, ci, dp, dp, dp, dp, ci, ctypes.c_void_p, ctypes.c_void_p, ci, ctypes.c_double,
                            ctypes.c_void_p, ci, ci, ci, dp, ip, ctypes.POINTER(ci), ctypes.POINTER(ci)]

    def solve(H, g, C, b, n_diag=0, prefix=None, extra=None, use_factor=False, tol=0.0, warm=None, direct=False,
              max_iter=1000):
        n, m = H.shape[0], C.shape[0]
        x, act = np.zeros(n), np.zeros(n + 1, np.int32)
        na, it = ci(0), ci(0)
        keep = [np.ascontiguousarray(a, np.int32) if a is not None else None for a in (prefix, extra, warm)]
        ptr = [a.ctypes.data if a is not None else None for a in keep]
        code = lib.qp_case(n, m, np.ascontiguousarray(H, float), np.ascontiguousarray(g, float),
                           np.ascontiguousarray(C.reshape(m, n), float), np.ascontiguousarray(b, float), n_diag,
                           ptr[0], ptr[1], int(use_factor), tol, ptr[2], 0 if warm is None else len(warm),
                           int(direct), max_iter,
                           x, act, ctypes.byref(na), ctypes.byref(it))
        return code, x, list(act[:na.value + (code == INFEASIBLE)]), it.value
    return solve


def enumerate_kkt(H, g, C, b, tol=1e-9):
    """The minimiser of 1/2 x'Hx + g'x s.t. C x <= b by enumeration: for every set S of at most n linearly
    independent rows, the stationary point of the equality-constrained problem [H C_S'; C_S 0] (x, y) = (-g, b_S)
    is the minimiser iff y >= 0 and C x <= b (KKT; H positive definite, so it is unique). Returns (x, S), or
    (None, None) when no set qualifies: then the feasible set is empty (a feasible strictly convex QP has a
    minimiser, and its multipliers can be chosen with linearly independent support)."""
    n, m = H.shape[0], C.shape[0]
    for k in range(0, min(n, m) + 1):
        for S in itertools.combinations(range(m), k):
            A = C[list(S)]
            if k and np.linalg.matrix_rank(A, tol=1e-10) < k:
                continue
            K = np.block([[H, A.T], [A, np.zeros((k, k))]])
            sol = np.linalg.solve(K, np.concatenate([-g, b[list(S)]]))
            x, y = sol[:n], sol[n:]
            if np.all(y >= -tol) and np.all(C @ x - b <= tol):
                return x, S
    return None, None


def well_conditioned(C, S) -> bool:
    """The reference's active rows have a condition number below 1e3: there two backward-stable solutions agree to
    1e-9 relative (the random sets also draw nearly dependent active rows, with multipliers up to 1e7, where they
    agree only to cond * eps; those cases still check the status and, in the first test, the active rows)."""
    return not S or np.linalg.cond(C[list(S)]) < 1e3


def _random_qp(rng, n, m, n_diag=0, structured=False):
    """A random strictly convex QP; the trailing n_diag variables have a diagonal Hessian block (uncoupled), and
    ``structured`` rows are zero outside a prefix and one extra column (the solver's row structure)."""
    nc = n - n_diag
    M = rng.normal(size=(nc, nc))
    H = np.zeros((n, n))
    H[:nc, :nc] = M @ M.T + 0.5 * np.eye(nc)
    H[nc:, nc:] = np.diag(rng.uniform(0.5, 5.0, n_diag))
    g = rng.normal(size=n) * 3.0
    C = rng.normal(size=(m, n))
    prefix = extra = None
    if structured:
        prefix = rng.integers(1, n + 1, m)
        extra = np.where(rng.random(m) < 0.5, rng.integers(0, n, m), -1)
        for i in range(m):
            keep = np.zeros(n, bool)
            keep[:prefix[i]] = True
            if extra[i] >= 0:
                keep[extra[i]] = True
            C[i, ~keep] = 0.0
    b = rng.normal(size=m) * 1.5          # sometimes infeasible: the enumeration decides
    return H, g, C, b, prefix, extra


def test_solution_equals_the_enumerated_kkt_point_on_random_qps(qp):
    """400 random QPs (n <= 5, m <= 8, dense): where the enumeration finds the KKT point, the solver returns
    OPTIMAL, its active rows hold with equality to 1e-9 and, on well-conditioned active sets, the minimiser is
    the enumeration's to 1e-9 (1 + |x|); where the enumeration proves the feasible set empty, the solver returns
    INFEASIBLE. Both outcomes occur often."""
    rng = np.random.default_rng(1401)
    outcomes = {OPTIMAL: 0, INFEASIBLE: 0}
    for _ in range(400):
        n, m = int(rng.integers(1, 6)), int(rng.integers(0, 9))
        H, g, C, b, _, _ = _random_qp(rng, n, m)
        x_ref, S = enumerate_kkt(H, g, C, b)
        code, x, act, _ = qp(H, g, C, b)
        if x_ref is None:
            assert code == INFEASIBLE
        else:
            assert code == OPTIMAL
            assert np.all(np.abs(C[act] @ x - b[act]) <= 1e-9)
            if well_conditioned(C, S):
                assert np.max(np.abs(x - x_ref)) <= 1e-9 * (1.0 + np.max(np.abs(x_ref)))
        outcomes[code] += 1
    assert outcomes[OPTIMAL] > 100 and outcomes[INFEASIBLE] > 50


@pytest.mark.parametrize("use_factor", [False, True])
def test_row_structure_diagonal_block_and_cached_factor_give_the_enumerated_point(qp, use_factor):
    """The options the FMUs use (a diagonal Hessian block whose variables enter the factorisation on demand,
    rows given by a prefix and one extra column, the cached factor of the coupled block, a warm start from a
    random working set): the same outcome as the enumeration on 300 random QPs, minimisers to 1e-9 (1 + |x|) on
    well-conditioned active sets."""
    rng = np.random.default_rng(1402 + use_factor)
    solved = 0
    for _ in range(300):
        n = int(rng.integers(2, 6))
        n_diag, m = int(rng.integers(1, n)), int(rng.integers(1, 9))
        H, g, C, b, prefix, extra = _random_qp(rng, n, m, n_diag, structured=True)
        x_ref, S = enumerate_kkt(H, g, C, b)
        warm = rng.choice(m, size=int(rng.integers(0, min(m, n) + 1)), replace=False)
        code, x, _, _ = qp(H, g, C, b, n_diag=n_diag, prefix=prefix, extra=extra, use_factor=use_factor,
                           warm=warm if len(warm) else None)
        if x_ref is None:
            assert code == INFEASIBLE
        else:
            assert code == OPTIMAL
            if well_conditioned(C, S):
                assert np.max(np.abs(x - x_ref)) <= 1e-9 * (1.0 + np.max(np.abs(x_ref)))
                solved += 1
    assert solved > 100


@pytest.mark.parametrize("use_factor", [False, True])
def test_direct_warm_start_returns_the_enumerated_point_and_falls_back_when_not_optimal(qp, use_factor):
    """``warm_direct`` (the warm working set solved by one QR, accepted only if it is optimal): on 300 random
    structured QPs, warm-started from the enumeration's own active set (the direct answer, no iteration) or from a
    random working set (then usually not optimal: the iterative warm start takes over), the solver returns the
    enumeration's outcome, the minimiser to 1e-9 (1 + |x|) on well-conditioned active sets, and, from the optimal
    set, the iterative warm start's minimiser to 1e-12 (1 + |x|). Both occur: warm sets that are the answer (no
    iteration) and sets that are not (iterations follow the fallback)."""
    rng = np.random.default_rng(1404 + use_factor)
    direct_answers = fallbacks = 0
    for _ in range(300):
        n = int(rng.integers(2, 6))
        n_diag, m = int(rng.integers(1, n)), int(rng.integers(1, 9))
        H, g, C, b, prefix, extra = _random_qp(rng, n, m, n_diag, structured=True)
        x_ref, S = enumerate_kkt(H, g, C, b)
        for from_optimal in (True, False):
            if from_optimal:
                if not S:
                    continue
                warm = np.array(S)
            else:
                warm = rng.choice(m, size=int(rng.integers(1, min(m, n) + 1)), replace=False)
            args = dict(n_diag=n_diag, prefix=prefix, extra=extra, use_factor=use_factor, warm=warm)
            code, x, _, it = qp(H, g, C, b, direct=True, **args)
            code_it, x_it, _, _ = qp(H, g, C, b, direct=False, **args)
            assert code == code_it
            if x_ref is None:
                assert code == INFEASIBLE
                continue
            assert code == OPTIMAL
            if well_conditioned(C, S):
                assert np.max(np.abs(x - x_ref)) <= 1e-9 * (1.0 + np.max(np.abs(x_ref)))
                if from_optimal:
                    assert np.max(np.abs(x - x_it)) <= 1e-12 * (1.0 + np.max(np.abs(x_ref)))
            direct_answers += it == 0 and from_optimal
            fallbacks += it > 0
    assert direct_answers > 50 and fallbacks > 50


def test_infeasible_qp_is_reported_with_a_valid_proof(qp):
    """c'x <= -1 and -c'x <= -1 (plus random feasible-looking rows) cannot both hold: INFEASIBLE, and the
    returned rows are a Farkas certificate: the violated row's normal is a non-negative combination y of the
    active ones with sign reversed (C_p + sum_k y_k C_k = 0 to 1e-9) and b_p + y'b_A < 0."""
    rng = np.random.default_rng(1403)
    for n in (1, 3, 5):
        H, g, C, b, _, _ = _random_qp(rng, n, 3)
        c = rng.normal(size=n)
        C2, b2 = np.vstack([C, c, -c]), np.concatenate([np.abs(b) + 1.0, [-1.0, -1.0]])
        assert enumerate_kkt(H, g, C2, b2)[0] is None
        code, _, act, _ = qp(H, g, C2, b2)
        assert code == INFEASIBLE
        A, p = act[:-1], act[-1]
        y, *_ = np.linalg.lstsq(C2[A].T, -C2[p], rcond=None)
        assert np.all(y >= -1e-12)
        assert np.max(np.abs(C2[p] + C2[A].T @ y)) <= 1e-9
        assert b2[p] + y @ b2[A] < 0.0


def test_tolerance_option_sets_the_violation_that_counts(qp):
    """A row violated by 5e-11 at the unconstrained minimiser: inactive with tol = 1e-10 (no iteration, the
    unconstrained minimiser returned), activated with the default 1e-11."""
    H, g = np.diag([2.0, 1.0]), np.array([-2.0, 0.0])          # minimiser (1, 0)
    C, b = np.array([[1.0, 0.0]]), np.array([1.0 - 5e-11])
    code, x, act, it = qp(H, g, C, b, tol=1e-10)
    assert code == OPTIMAL and it == 0 and abs(x[0] - 1.0) <= 1e-15
    code, x, act, it = qp(H, g, C, b)
    assert code == OPTIMAL and act == [0] and abs(x[0] - b[0]) <= 1e-15


def test_indefinite_hessian_and_iteration_limit_are_reported(qp):
    """H with a negative eigenvalue: NOT_PD. min |x - (10, 10)|^2 s.t. x_1 <= 0, x_2 <= 0 needs two additions:
    MAXITER with max_iter = 1, OPTIMAL x = 0 with 2."""
    assert qp(np.diag([1.0, -1.0]), np.zeros(2), np.zeros((1, 2)), np.ones(1))[0] == NOT_PD
    H, g, C, b = np.eye(2), np.array([-10.0, -10.0]), np.eye(2), np.zeros(2)
    assert qp(H, g, C, b, max_iter=1)[0] == MAXITER
    code, x, act, it = qp(H, g, C, b, max_iter=2)
    assert code == OPTIMAL and it == 2 and np.all(np.abs(x) <= 1e-15)
