"""The dual active-set QP of IO-NMPC (Goldfarb-Idnani): numpy (controllers/rabbit_ionmpc.py) and C (the shared
solver fmus/qp/dense_qp.c as fmus/io_nmpc_rabbit/ionmpc_core.c calls it), against the KKT conditions and the
independent interior-point solver."""
import ctypes
import subprocess

import numpy as np
import pytest

from controllers.rabbit_ionmpc import qp_dual_active_set, qp_interior_point
from fmus import build

NV, MMAX = 80, 261            # IONMPC_NV, IONMPC_MMAX of ionmpc_core.h (N = 20)

# ionmpc_qp reads H, g, G, h, rowlen from IonmpcWork; this wrapper fills them (test-only C, linked against the
# FMU's own source files and its generated objects)
WRAPPER = r"""
#include <string.h>
#include "ionmpc_core.h"
static IonmpcWork w;
__attribute__((visibility("default")))
int qp_case(int n, int m, const double *H, const double *g, const double *G, const double *h, const int *rowlen,
            double *d, int *changes) {
    int i;
    memcpy(w.H, H, sizeof(double) * n * n);
    memcpy(w.g, g, sizeof(double) * n);
    memcpy(w.G, G, sizeof(double) * n * m);
    for (i = 0; i < m; ++i) {
        w.h[i] = h[i];
        w.rowlen[i] = rowlen[i];
    }
    i = ionmpc_qp(&w, n, m, changes);
    memcpy(d, w.d, sizeof(double) * n);
    return i;
}
"""


@pytest.fixture(scope="module")
def c_qp(tmp_path_factory):
    build.ensure_built("io_nmpc_rabbit")
    work = build.BUILD_DIR / "io_nmpc_rabbit"
    tmp = tmp_path_factory.mktemp("ionmpc_qp")
    (tmp / "wrapper.c").write_text(WRAPPER)
    so = tmp / "qp.so"
    objs = [str(o) for o in sorted((work / "obj").glob("*casadi*.c.o"))] + [str(work / "obj" / "model_functions.c.o")]
    subprocess.run([build.CC, *build.BASE_FLAGS, "-shared", "-I", str(build.FMUS_DIR / "io_nmpc_rabbit"),
                    "-I", str(build.FMUS_DIR / "qp"), "-I", str(work / "sources"), "-o", str(so),
                    str(tmp / "wrapper.c"), str(build.FMUS_DIR / "io_nmpc_rabbit" / "ionmpc_core.c"),
                    str(build.FMUS_DIR / "qp" / "dense_qp.c"), *objs, "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    dp = np.ctypeslib.ndpointer(np.float64, flags="C")
    ip = np.ctypeslib.ndpointer(np.int32, flags="C")
    lib.qp_case.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp, dp, ip, dp, ctypes.POINTER(ctypes.c_int)]

    def solve(H, g, G, h, rowlen):
        n, m = H.shape[0], G.shape[0]
        d, ch = np.zeros(n), ctypes.c_int(0)
        ok = lib.qp_case(n, m, np.ascontiguousarray(H), g, np.ascontiguousarray(G), h,
                         np.asarray(rowlen, np.int32), d, ctypes.byref(ch))
        return d, ch.value, bool(ok)
    return solve


def _random_qp(rng, n, m, causal):
    """A random strictly convex QP with d = 0 feasible; ``causal``: rows with nonzero prefixes of growing
    length, as the condensed constraint Jacobian of (A.17) (row of node k depends on u_0..u_k)."""
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    g = rng.normal(size=n) * 10.0
    G = rng.normal(size=(m, n))
    rowlen = np.full(m, n)
    if causal:
        rowlen = np.minimum(n, 4 * (1 + np.arange(m) * max(1, n // 4) // max(1, m)))
        for i in range(m):
            G[i, rowlen[i]:] = 0.0
    h = rng.uniform(0.1, 2.0, m)
    return H, g, G, h, rowlen


def _kkt(H, g, G, h, d, z):
    """Largest KKT residual (stationarity, primal feasibility, complementarity) over 1 + max(|g|, |h|), and the
    most negative multiplier."""
    scale = 1.0 + max(np.abs(g).max(), np.abs(h).max() if h.size else 0.0)
    res = [np.abs(H @ d + g + G.T @ z).max()]
    if h.size:
        res += [max(0.0, (G @ d - h).max()), np.abs(z * (h - G @ d)).max()]
    return max(res) / scale, (z.min() if z.size else 0.0)


def test_dual_active_set_satisfies_the_kkt_conditions():
    """At 300 random QPs (n <= 40, m <= 120, up to ~30 active rows) the numpy solver's (d, z) satisfies the KKT
    conditions to 1e-12 of 1 + max(|g|, |h|) (convex: so d is the unique minimiser)."""
    rng = np.random.default_rng(7)
    n_active = 0
    for _ in range(300):
        n, m = int(rng.integers(2, 41)), int(rng.integers(0, 121))
        H, g, G, h, _ = _random_qp(rng, n, m, causal=bool(rng.integers(2)))
        d, z, changes, ok = qp_dual_active_set(H, g, G, h)
        assert ok
        res, zmin = _kkt(H, g, G, h, d, z)
        assert res < 1e-12 and zmin >= 0.0
        n_active += int(np.count_nonzero(z))
    assert n_active > 1000                     # the constraints do bind


def test_dual_active_set_matches_the_interior_point_solver():
    """Against qp_interior_point (Mehrotra, independent algorithm, stopped at 1e-9 and polished) where the
    interior point's own KKT residual is below 1e-10: the two minimisers agree to 1e-7 of 1 + max|d|."""
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(200):
        n, m = int(rng.integers(2, 30)), int(rng.integers(1, 80))
        H, g, G, h, _ = _random_qp(rng, n, m, causal=False)
        d, z, _, ok = qp_dual_active_set(H, g, G, h)
        d2, z2, _, ok2 = qp_interior_point(H, g, G, h)
        assert ok and ok2
        if _kkt(H, g, G, h, d2, z2)[0] > 1e-10:
            continue
        compared += 1
        assert np.abs(d - d2).max() < 1e-7 * (1.0 + np.abs(d2).max())
    assert compared > 150


def test_dual_active_set_handles_dependent_rows_and_reports_infeasibility():
    rng = np.random.default_rng(3)
    H, g, G, h, _ = _random_qp(rng, 6, 4, causal=False)
    # the same row three times (one copy scaled) and its negative with a compatible bound: degenerate, feasible
    a = rng.normal(size=6)
    Gd = np.vstack([G, a, 2.0 * a, a, -a])
    hd = np.r_[h, -1.0, -2.0, -1.0, 1.5]
    d, z, _, ok = qp_dual_active_set(H, g, Gd, hd)
    assert ok and _kkt(H, g, Gd, hd, d, z)[0] < 1e-12 and z.min() >= 0.0
    # a'd <= -1 and -a'd <= -1 cannot both hold
    d, z, _, ok = qp_dual_active_set(H, g, np.vstack([a, -a]), np.array([-1.0, -1.0]))
    assert not ok
    # H not positive definite
    assert not qp_dual_active_set(-np.eye(3), np.ones(3), np.zeros((0, 3)), np.zeros(0))[3]


def test_c_solver_equals_the_numpy_solver(c_qp):
    """ionmpc_qp (C) at up to the FMU's largest size (n = 80, m = 261, causal rows): the same active-set
    changes as the numpy solver, the same minimiser to 1e-12 of 1 + max|d|, KKT (with numpy's multipliers)
    to 1e-12; and infeasibility reported."""
    rng = np.random.default_rng(5)
    for _ in range(60):
        n, m = int(rng.integers(2, NV + 1)), int(rng.integers(0, MMAX + 1))
        H, g, G, h, rowlen = _random_qp(rng, n, m, causal=bool(rng.integers(2)))
        d, changes, ok = c_qp(H, g, G, h, rowlen)
        d_py, z_py, changes_py, ok_py = qp_dual_active_set(H, g, G, h)
        assert ok and ok_py and changes == changes_py
        assert np.abs(d - d_py).max() < 1e-12 * (1.0 + np.abs(d_py).max())
        assert _kkt(H, g, G, h, d, z_py)[0] < 1e-12
    a = np.ones(3)
    assert not c_qp(np.eye(3), np.zeros(3), np.vstack([a, -a]), np.array([-1.0, -1.0]), [3, 3])[2]
