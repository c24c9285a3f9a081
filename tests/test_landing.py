"""controllers/landing.py: the stance linearisation, the LQR gain, the contact safety filter, and the plant's
deferred post-impact settle they rely on (the drop itself: plant.{cassie,digit}.drop_landing through
tests/test_verification_checks.py)."""
import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from controllers.landing import ContactSafetyFilter, StanceLQR, StanceModel, landing_controller  # noqa: E402
from controllers.standing import loop_closures, standing_guess  # noqa: E402
from cosim.verification.plant_3d_contact_checks import equilibrium  # noqa: E402


@pytest.fixture(scope="module")
def cassie():
    p, eq = equilibrium("cassie", 0.0, 1.0)
    model = plant.Plant("cassie", terrain=p.terrain)
    return p, eq, StanceModel(model, eq.q, eq.tau, p.contact_names)


def test_stance_basis_is_orthonormal_and_satisfies_the_loop_and_contact_constraints(cassie):
    p, eq, s = cassie
    C = np.vstack([loop_closures(p, eq.q)[1]] + [p.contact_jacobian(c, eq.q) for c in p.contact_names])
    assert np.max(np.abs(C @ s.N)) < 1e-9
    np.testing.assert_allclose(s.N.T @ s.N, np.eye(s.m), atol=1e-12)
    assert s.m == 10 and s.dropped == 2  # Cassie: 10 stance DoF kept, the two achilles rods' spins dropped


def test_stance_linearisation_predicts_the_plant_to_first_order(cassie):
    """N^T udot of the plant at q* (+) N delta, N nu, tau* + dtau, minus its value at the equilibrium, against
    A x + B dtau, for random perturbations of size 1e-4 (second-order error): within 1 % of the change."""
    p, eq, s = cassie
    rng = np.random.default_rng(7)
    m, na = s.m, len(eq.tau)
    for _ in range(5):
        x = rng.normal(size=2 * m) * 1e-4
        dtau = rng.normal(size=na) * 1e-2
        nonlinear = s.reduced_accelerations(x[:m], x[m:], eq.tau + dtau) - s.a_eq
        linear = (s.A @ x + s.B @ dtau)[m:]
        assert np.linalg.norm(nonlinear - linear) <= 1e-2 * np.linalg.norm(linear)


def test_retraction_and_deviation_are_inverse_to_first_order(cassie):
    p, eq, s = cassie
    delta = np.random.default_rng(8).normal(size=s.m) * 1e-5
    np.testing.assert_allclose(s.deviation(s.retract(delta)), delta, atol=1e-9)


def test_lqr_gain_solves_the_riccati_equation_and_stabilises(cassie):
    """K = R^-1 B^T S with S solving A^T S + S A - S B R^-1 B^T S + Q = 0 (residual relative to |Q| below 1e-8),
    and every closed-loop pole of A - B K in the left half plane."""
    p, eq, s = cassie
    nu = p.core.nu
    rng = np.random.default_rng(9)
    wq, wu = rng.uniform(1.0, 100.0, nu), rng.uniform(0.1, 1.0, nu)
    r = rng.uniform(1e-3, 1e-2, len(eq.tau))
    lqr = StanceLQR(s, wq, wu, r)
    N, m = s.N, s.m
    Q = np.block([[N.T @ np.diag(wq) @ N, np.zeros((m, m))], [np.zeros((m, m)), N.T @ np.diag(wu) @ N]])
    R_inv = np.diag(1.0 / r)
    S = lqr.S
    res = s.A.T @ S + S @ s.A - S @ s.B @ R_inv @ s.B.T @ S + Q
    assert np.linalg.norm(res) <= 1e-8 * np.linalg.norm(Q)
    np.testing.assert_allclose(lqr.K, R_inv @ s.B.T @ S, rtol=1e-8, atol=1e-8 * np.abs(lqr.K).max())
    assert np.max(np.linalg.eigvals(s.A - s.B @ lqr.K).real) < 0


def test_lqr_rejects_weights_of_the_wrong_size(cassie):
    p, eq, s = cassie
    with pytest.raises(ValueError, match="one weight per speed"):
        StanceLQR(s, np.ones(3), np.ones(3), np.ones(len(eq.tau)))


def test_safety_filter_keeps_every_point_pushing_and_passes_a_feasible_request(cassie):
    """At the equilibrium, a request of tau* plus 40 N m on both foot motors would pull the toes or heels off the
    ground; the filtered torques leave every normal force at or above the floor (5 N, within 1e-6 N), inside the
    friction pyramid. tau* itself is feasible and passes unchanged."""
    p, eq, _ = cassie
    p.set_torques(eq.tau)
    p.set_state(eq.q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    f = ContactSafetyFilter(p, np.ones(len(eq.tau)), f_min=5.0, mu_c=0.5)
    feet = [k for k, j in enumerate(p.actuated_joints) if j.endswith("-foot")]
    request = eq.tau.copy()
    request[feet] += 40.0
    p.set_torques(request)
    assert min(p.core.dynamics()["lambda_n"]) < 0  # the request pulls
    tau = f.filter(request, p.contact_names)
    p.set_torques(tau)
    d = p.core.dynamics()
    assert min(d["lambda_n"]) >= 5.0 - 1e-6
    for fi in np.asarray(d["force"]):
        assert max(abs(fi[0]), abs(fi[1])) <= 0.5 * fi[2] + 1e-6
    assert f.active == 1
    np.testing.assert_allclose(f.filter(eq.tau, p.contact_names), eq.tau, atol=1e-9)


def _cassie_drop():
    p, eq = equilibrium("cassie", 0.0, 1.0)
    q0 = standing_guess(p, "cassie")
    q0[p.core.coordinate_names.index("z")] += 0.05
    p.set_torques(np.zeros(len(eq.tau)))
    p.set_state(q0, np.zeros(p.core.nu))
    return p


def test_deferred_settle_stops_after_the_impact_map_before_the_modes_are_judged():
    """Cassie dropped flat with zero torques: the impact map sticks all four points, and the post-impact settle
    under zero torques releases the toes at once. With ``defer_settle`` the stop comes between the two (all four
    in stick); continuing with the same torques then gives the same state as the undeferred run (1e-9), both runs
    from the same saved hybrid state."""
    p = _cassie_drop()
    start = p.save()
    ev_a = p.advance(0.2, stop_on=["impact"])
    t_hit = ev_a[-1].t
    assert any(e.kind == "liftoff" and e.t == t_hit for e in ev_a)  # the settle released points
    p.advance(t_hit + 2e-3)
    q_a, u_a, modes_a = p.q.copy(), p.u.copy(), p.modes()
    p.restore(start)
    ev_b = p.advance(0.2, stop_on=["impact"], defer_settle=True)
    assert ev_b[-1].t == t_hit and not any(e.kind == "liftoff" for e in ev_b)
    assert all(m == "stick" for m in p.modes().values())
    p.advance(t_hit + 2e-3)  # the next advance settles with the (unchanged) torques
    np.testing.assert_allclose(p.q, q_a, atol=1e-9)
    np.testing.assert_allclose(p.u, u_a, atol=1e-9)
    assert p.modes() == modes_a


def test_landing_controller_sets_post_impact_torques_that_keep_the_feet_down():
    """The first control step through the touchdown: the impact sticks all four points and, with the stance
    torques set before the settle, none is released."""
    p, eq = equilibrium("cassie", 0.0, 1.0)
    q0 = standing_guess(p, "cassie")
    q0[p.core.coordinate_names.index("z")] += 0.05
    ctl = landing_controller(p, "cassie", eq, q0)
    p.set_torques(ctl.flight.torques(q0, np.zeros(p.core.nu)))
    p.set_state(q0, np.zeros(p.core.nu))
    events = []
    while p.impact_count == 0:
        events += ctl.step(1e-3)
    events += ctl.step(1e-3)
    assert not any(e.kind == "liftoff" for e in events)
    assert all(m == "stick" for m in p.modes().values())
