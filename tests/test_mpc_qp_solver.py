"""The C Goldfarb-Idnani QP of alip_mpc.fmu (fmus/alip_mpc/alip_mpc_qp.c) against DAQP on random QPs."""
from pathlib import Path

import numpy as np
import pytest

from fmus import alip_mpc_c

daqp = pytest.importorskip("daqp")


def _random_qp(rng, n, m):
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    g = rng.normal(size=n) * 5
    C = rng.normal(size=(m, n))
    x_feas = rng.normal(size=n) * 0.1
    b = C @ x_feas + rng.uniform(0.0, 1.0, m)     # feasible by construction
    return H, g, C, b


@pytest.mark.parametrize("n,m", [(2, 3), (8, 48), (16, 96), (28, 84), (56, 168)])
def test_solution_equals_daqp_on_feasible_qps(n, m):
    rng = np.random.default_rng(n * 1000 + m)
    for _ in range(20):
        H, g, C, b = _random_qp(rng, n, m)
        x, code, _ = alip_mpc_c.qp_solve(H, g, C, b)
        assert code == "optimal"
        xd, _, flag, _ = daqp.solve(H, g, C, b, np.full(m, -1e30), np.zeros(m, dtype=np.int32),
                                    primal_tol=1e-12)
        assert flag == 1
        # both exact active-set methods: agreement limited by the conditioning of H (< 1e4 here)
        assert np.max(np.abs(x - xd)) <= 1e-8 * (1 + np.max(np.abs(xd)))
        assert np.max(C @ x - b) <= 1e-10


def test_infeasible_qp_is_detected():
    rng = np.random.default_rng(3)
    for n in (2, 8, 20):
        H, g, C, b = _random_qp(rng, n, 10)
        c = rng.normal(size=n)
        C2 = np.vstack([C, c, -c])          # c'x <= -1 and c'x >= 1: empty
        b2 = np.concatenate([b, [-1.0, -1.0]])
        _, code, _ = alip_mpc_c.qp_solve(H, g, C2, b2)
        assert code == "infeasible"


def test_unconstrained_minimiser_needs_no_iteration():
    rng = np.random.default_rng(4)
    H, g, C, _ = _random_qp(rng, 6, 5)
    x_unc = np.linalg.solve(H, -g)
    b = C @ x_unc + 1.0
    x, code, iters = alip_mpc_c.qp_solve(H, g, C, b)
    assert code == "optimal" and iters == 0
    np.testing.assert_allclose(x, x_unc, rtol=1e-12, atol=1e-12)


def test_indefinite_hessian_is_refused():
    H = np.diag([1.0, -1.0])
    _, code, _ = alip_mpc_c.qp_solve(H, np.zeros(2), np.zeros((1, 2)), np.ones(1))
    assert code == "not_pd"


def test_infeasible_qp_with_a_nearly_dependent_last_row_is_reported_infeasible():
    """Issue 16: the slack-subset QP of the issue's Digit case (18 variables, 84 rows; infeasible, per HiGHS).
    Its Goldfarb-Idnani run ends with a violated row that is numerically dependent on the active ones (in the
    FMU's run its part outside the active span was 1.01e-10 of its norm); the step and add_constraint judged
    that by different tests, and the solver returned NOT_PD (a solver failure) instead of INFEASIBLE (the old
    solver still does on this data). One test now decides."""
    from scipy.optimize import linprog

    d = np.load(Path(__file__).parent / "data" / "alip_mpc_issue16_subset_qp.npz")
    _, code, _ = alip_mpc_c.qp_solve(d["H"], d["g"], d["C"], d["b"])
    assert code == "infeasible"
    lp = linprog(np.zeros(d["g"].size), A_ub=d["C"], b_ub=d["b"], bounds=[(None, None)] * d["g"].size,
                 method="highs")
    assert lp.status == 2                                   # independently: the feasible set is empty
