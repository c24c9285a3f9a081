"""IO-NMPC of RABBIT (A.12)-(A.18): QP solver, SQP vs IPOPT, terminal cost, preview, closed-loop constraints."""
import numpy as np
import pytest
import scipy.linalg

from controllers.rabbit_iol import IOLController, gait_parameters
from controllers.rabbit_ionmpc import (IONMPC, NMPCSettings, ipopt_reference, qp_interior_point, stage_functions,
                                       terminal_weight)
from cosim.verification.rabbit_sim import simulate_sampled
from models.hzd import load_gait
from models.rabbit_symbolic import RabbitModel


@pytest.fixture(scope="module")
def rabbit():
    return RabbitModel.from_toml()


@pytest.fixture(scope="module")
def fun(rabbit):
    return stage_functions(rabbit)


def _state(rabbit, g, s, dq_scale=1.05, dq_noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    q5 = g.configuration(s) + rng.normal(0, 0.005, 5)
    dq5 = g.configuration_ds(s) * g.sdot_plus * dq_scale + rng.normal(0, dq_noise, 5)
    q, dq = rabbit.pinned("right").to_floating(q5, dq5)
    return np.concatenate([q, dq])


def test_terminal_weight_solves_the_care_of_the_output_dynamics():
    """Closed-form P = [[Kp Kd, Kp], [Kp, Kd]] against scipy's CARE, and its LQR gain is the PD pair (A.11)."""
    for Kp, Kd in ((1600.0, 80.0), (100.0, 15.0), (400.0, 28.3)):
        A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
        P = scipy.linalg.solve_continuous_are(A, B, np.diag([Kp ** 2, Kd ** 2 - 2 * Kp]), np.eye(1))
        np.testing.assert_allclose(terminal_weight(Kp, Kd)[np.ix_([0, 4], [0, 4])], P, rtol=1e-10)
        np.testing.assert_allclose((B.T @ P).ravel(), [Kp, Kd], rtol=1e-10)
    with pytest.raises(ValueError, match="not LQR-optimal"):
        terminal_weight(1600.0, 40.0)


def test_interior_point_qp_satisfies_the_kkt_conditions():
    rng = np.random.default_rng(4)
    for _ in range(20):
        n, m = 12, 30
        M = rng.normal(size=(n, n))
        H = M @ M.T + np.eye(n)
        g = rng.normal(size=n) * 10
        G = rng.normal(size=(m, n))
        h = rng.uniform(0.1, 2.0, m)               # d = 0 feasible
        d, z, it, ok = qp_interior_point(H, g, G, h)
        assert ok
        scale = 1 + max(np.abs(g).max(), np.abs(h).max())
        # stationarity, primal and dual feasibility, complementarity, at the solver's tolerance (1e-9 * scale)
        assert np.abs(H @ d + g + G.T @ z).max() < 1e-8 * scale
        assert (G @ d - h).max() < 1e-8 * scale and z.min() > -1e-12
        # the stopping test bounds the mean complementarity by 1e-9 * scale, hence each product by m times that
        assert np.abs(z * (h - G @ d)).max() < m * 1e-9 * scale


def test_sqp_matches_ipopt_with_active_friction_and_torque_limits(rabbit, fun):
    g = load_gait("ascent_h100p0mm_v075")
    gp = gait_parameters(g)
    st = NMPCSettings(N=10, mu=0.5, u_max=100.0, q_y=10.0, q_dy=0.1, tol=1e-10, max_iter=50)
    x0 = _state(rabbit, g, 0.35, dq_noise=0.1, seed=1)
    r = IONMPC(st, functions=fun).solve(x0, "right", g, 1600.0, 80.0)
    U, tau, stats = ipopt_reference(fun, st, x0, "right", gp, 1600.0, 80.0, r["N"], r["flags"])
    assert stats["success"] and r["status"] == 0
    iol = IOLController(rabbit).control(x0[:7], x0[7:], "right", g, 1600.0, 80.0)["u"]
    assert np.abs(tau - iol).max() > 1.0               # the constraints change the control...
    np.testing.assert_allclose(r["tau"], tau, rtol=1e-6, atol=1e-6)   # ...and both solvers agree (tol 1e-10)


def test_disturbance_preview_changes_the_solution_and_matches_ipopt(rabbit, fun):
    """(A.16): a known jump w of the reference at node k_td enters the dynamics defect."""
    g = load_gait("flat_v075")
    gp = gait_parameters(g)
    st = NMPCSettings(N=10, q_y=100.0, q_dy=1.0, tol=1e-10, max_iter=50)
    x0 = _state(rabbit, g, 0.3)
    w = np.zeros(14)
    w[10] = 0.5                                        # right-hip velocity jump, rad/s
    solver = IONMPC(st, functions=fun)
    r0 = solver.solve(x0, "right", g, 1600.0, 80.0)
    r1 = solver.solve(x0, "right", g, 1600.0, 80.0, preview=(5, w))
    U, tau, stats = ipopt_reference(fun, st, x0, "right", gp, 1600.0, 80.0, r1["N"], r1["flags"], preview=(5, w))
    assert stats["success"]
    assert np.abs(r1["tau"] - r0["tau"]).max() > 1e-3
    np.testing.assert_allclose(r1["tau"], tau, rtol=1e-6, atol=1e-6)


def test_horizon_shrinks_towards_the_impact(rabbit, fun):
    g = load_gait("flat_v050")
    solver = IONMPC(NMPCSettings(N=20), functions=fun)
    gp = gait_parameters(g)
    n = [solver.horizon(_state(rabbit, g, s, dq_scale=1.0), "right", gp) for s in (0.2, 0.9, 0.97, 0.999)]
    assert n[0] == 20 and n[0] >= n[1] >= n[2] >= n[3] >= 1 and n[1] < 20


@pytest.mark.slow
def test_nmpc_keeps_the_friction_cone_where_iol_violates_it(rabbit, fun):
    """R9 on the symbolic model (Fig A.6): 10 cm ascent at 0.75 m/s from a perturbed start, mu = 0.9, torque
    limit 150 N m. IO-L (1 kHz, saturated) exceeds |lam_x/lam_z| = 0.9; IO-NMPC (N = 10, RTI, 5 ms) keeps it at
    every sample."""
    g = load_gait("ascent_h100p0mm_v075")
    gp = gait_parameters(g)
    q5, dq5 = g.post_impact_state()
    x0 = rabbit.pinned("right").to_floating(q5 + np.r_[0, 0, 0, 0.05, 0], 1.15 * dq5)
    iol = IOLController(rabbit)

    def c_iol(x, leg):
        return np.clip(np.asarray(iol.fun[leg](x[:7], x[7:], gp, [1600.0, 80.0])[0]).ravel(), -150, 150), {}

    o1 = simulate_sampled(g, c_iol, 3, 1e-3, rabbit, x0=x0)
    solver = IONMPC(NMPCSettings(N=10, mu=0.9, u_max=150.0, max_iter=1), functions=fun)
    warm = {}

    def c_nmpc(x, leg):
        r = solver.solve(x, leg, gp, 1600.0, 80.0, u_init=warm.get(leg))
        warm.clear()
        warm[leg] = np.vstack([r["u"][1:], r["u"][-1:]])
        return r["tau"], {"status": r["status"]}

    o2 = simulate_sampled(g, c_nmpc, 3, 5e-3, rabbit, x0=x0)
    assert o1["completed"] == 3 and o2["completed"] == 3
    assert o1["friction_ratio"].max() > 1.2
    assert o2["friction_ratio"].max() <= 0.9 + 1e-6        # IP tolerance
