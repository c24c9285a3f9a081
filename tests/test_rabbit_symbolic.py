"""Invariants of the symbolic RABBIT model (models/rabbit_symbolic.py), thesis Appendix A (A.1)-(A.4), (A.7).

Every tolerance is explicit and commented.  Where a property can be checked against something computed
independently of the model (a numpy forward kinematics written here from the TOML file, finite differences,
Newton's and Euler's laws for the whole robot, an integrator), it is.
"""
import doctest
import inspect
import re
import tomllib

import casadi as ca
import numpy as np
import pytest

from models.rabbit_symbolic import (
    COORDINATES,
    DEFAULT_TOML,
    LEGS,
    NQ,
    NU,
    DimensionError,
    PinnedRabbitModel,
    RabbitModel,
    RabbitParameterError,
    RabbitParameters,
    reset_matrix,
)

G = 9.81
N_SAMPLES = 40


@pytest.fixture(scope="module")
def rabbit():
    return RabbitModel.from_toml()


@pytest.fixture(scope="module")
def rabbit_rotor():
    return RabbitModel.from_toml(reflected_rotor_inertia=True)


@pytest.fixture(scope="module", params=["no_rotor", "rotor"])
def model(request, rabbit, rabbit_rotor):
    return rabbit if request.param == "no_rotor" else rabbit_rotor


def random_states(n, seed=0):
    """Walking-like configurations (upright-ish torso, legs below the hip) with large random velocities."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.5, 1.0), rng.uniform(-0.4, 0.4),
                      np.pi + rng.uniform(-0.7, 0.7), rng.uniform(0.0, 1.2),
                      np.pi + rng.uniform(-0.7, 0.7), rng.uniform(0.0, 1.2)])
        dq = rng.normal(0.0, 1.5, NQ)
        out.append((q, dq))
    return out


def gait_touchdown_state(rabbit):
    """End of a right-stance step: right foot at the origin behind the hip, left foot on the ground in front,
    moving down, hip moving forward."""
    pitch, knee, half = 0.05, 0.2, 0.25
    q5 = np.array([pitch, np.pi + half - pitch - knee / 2, knee, np.pi - half - pitch - knee / 2, knee])
    dq5 = np.array([0.0, 1.5, 0.3, -1.0, -0.5])
    q, dq = rabbit.pinned("right").to_floating(q5, dq5, (0.0, 0.0))
    return q5, dq5, q, dq


# ---------------------------------------------------------------------------------------------------------------
# An independent numpy forward kinematics, written from the TOML header's conventions
# ---------------------------------------------------------------------------------------------------------------
with open(DEFAULT_TOML, "rb") as _fh:
    _TOML = tomllib.load(_fh)


def numpy_links(q):
    """(mass, inertia, com_xz, absolute_angle) of every link, by direct trigonometry."""
    x, z, pitch, rh, rk, lh, lk = q
    e = lambda a: np.array([np.sin(a), np.cos(a)])  # noqa: E731 - link +z axis in world (x, z)
    hip = np.array([x, z])
    body = {b["name"]: b for b in _TOML["body"]}
    links = [(body["torso"], hip, pitch)]
    for side, h, k in (("right", rh, rk), ("left", lh, lk)):
        fem, tib = body[f"{side}_femur"], body[f"{side}_tibia"]
        links.append((fem, hip, pitch + h))
        knee = hip + tib["joint_origin"][2] * e(pitch + h)
        links.append((tib, knee, pitch + h + k))
    return [(b["mass"], b["inertia_yy"], o + b["com"][2] * e(a), a) for b, o, a in links]


def numpy_kinetic_energy(q, dq, h=1e-6):
    """T from link velocities obtained by central differences of the numpy kinematics along dq."""
    plus, minus = numpy_links(q + h * dq), numpy_links(q - h * dq)
    T = 0.0
    for (m, inertia, rp, ap), (_, _, rm, am) in zip(plus, minus):
        v, w = (rp - rm) / (2 * h), (ap - am) / (2 * h)
        T += 0.5 * m * v @ v + 0.5 * inertia * w ** 2
    return T


# ---------------------------------------------------------------------------------------------------------------
# Parameters and kinematics
# ---------------------------------------------------------------------------------------------------------------
def test_total_mass_is_32kg(rabbit):
    # 12 + 2 * 6.8 + 2 * 3.2; exact up to float rounding of the sum.
    assert abs(rabbit.params.total_mass - 32.0) <= 1e-12
    # The x-x block of D is the total mass (translation of the whole robot).
    q, _ = random_states(1)[0]
    D = rabbit.mass_matrix(q)
    np.testing.assert_allclose(np.diag(D)[:2], [32.0, 32.0], rtol=0, atol=1e-12)


def test_gravity_on_hip_height_is_total_weight(rabbit):
    # G_z = dV/dz = M g for any configuration; float rounding only.
    for q, _ in random_states(5):
        assert abs(rabbit.gravity_vector(q)[1] - 32.0 * G) <= 1e-10


def test_reflected_rotor_inertia_adds_0p83_on_joint_diagonal(rabbit, rabbit_rotor):
    # I_rotor N^2 = 0.000332 * 50^2 = 0.83 kg m^2 on the four joint coordinates, nothing else changes.
    expected = np.diag([0, 0, 0, 0.83, 0.83, 0.83, 0.83])
    for q, dq in random_states(5):
        np.testing.assert_allclose(rabbit_rotor.mass_matrix(q) - rabbit.mass_matrix(q), expected, atol=1e-12)
        np.testing.assert_allclose(rabbit_rotor.coriolis_vector(q, dq), rabbit.coriolis_vector(q, dq),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rabbit_rotor.gravity_vector(q), rabbit.gravity_vector(q), atol=1e-12)
    np.testing.assert_allclose(rabbit_rotor.rotor_diagonal, np.diag(expected), atol=1e-15)


def test_legs_straight_down_put_feet_0p8m_below_hip(rabbit):
    # Header: a leg straight down under an upright torso has hip angle pi. Exact trigonometry, 1e-15 m.
    q = np.array([0.3, 0.9, 0.0, np.pi, 0.0, np.pi, 0.0])
    for leg in LEGS:
        np.testing.assert_allclose(rabbit.foot_position(q, leg), [0.3, 0.1], atol=1e-15)


def test_rotation_sign_convention_matches_header(rabbit):
    # Hip pi/2 points the femur along +x (sin, cos) = (1, 0); knee pi/2 then points the tibia down (-z).
    q = np.array([0.0, 1.0, 0.0, np.pi / 2, np.pi / 2, np.pi, 0.0])
    np.testing.assert_allclose(rabbit.foot_position(q, "right"), [0.4, 0.6], atol=1e-15)
    # A positive pitch rate moves the torso CoM (0.24 m above the hip) towards +x.
    q = np.array([0.0, 1.0, 0.0, np.pi, 0.0, np.pi, 0.0])
    dq = np.zeros(NQ)
    dq[2] = 1.0
    v_torso_com_x = 12.0 * 0.24 + 2 * 6.8 * (-0.11) + 2 * 3.2 * (-0.64)   # legs hang below, move backwards
    np.testing.assert_allclose(rabbit.com_velocity(q, dq)[0] * 32.0, v_torso_com_x, atol=1e-12)


def test_kinetic_energy_matches_independent_link_velocities(model):
    # numpy kinematics + central differences (h = 1e-6, truncation ~1e-12 relative, rounding ~1e-10);
    # the rotor term 1/2 sum I_r N^2 dq_j^2 is added explicitly.
    for q, dq in random_states(N_SAMPLES):
        expected = numpy_kinetic_energy(q, dq) + 0.5 * model.rotor_diagonal @ dq ** 2
        T_model = model.kinetic_energy(q, dq)
        assert abs(T_model - expected) <= 1e-8 * expected
        assert abs(T_model - 0.5 * dq @ model.mass_matrix(q) @ dq) <= 1e-12 * expected


def test_potential_energy_and_com_match_independent_kinematics(rabbit):
    # Same numbers by two routes, float rounding only: 1e-12 relative / 1e-14 m.
    for q, _ in random_states(N_SAMPLES):
        links = numpy_links(q)
        V = sum(m * G * r[1] for m, _, r, _ in links)
        com = sum(m * r for m, _, r, _ in links) / 32.0
        assert abs(rabbit.potential_energy(q) - V) <= 1e-12 * abs(V)
        np.testing.assert_allclose(rabbit.com_position(q), com, atol=1e-14)


def test_contact_jacobian_matches_finite_differences(rabbit):
    # Central differences, h = 1e-6: error <= ~1e-10 for these O(1) second derivatives.
    h = 1e-6
    for q, dq in random_states(10):
        for leg in LEGS:
            J = rabbit.contact_jacobian(q, leg)
            fd = np.column_stack([(rabbit.foot_position(q + h * e, leg) - rabbit.foot_position(q - h * e, leg))
                                  / (2 * h) for e in np.eye(NQ)])
            np.testing.assert_allclose(J, fd, atol=1e-9)
            np.testing.assert_allclose(rabbit.foot_velocity(q, dq, leg), J @ dq, atol=1e-13)
            Jdot_fd = (rabbit.contact_jacobian(q + h * dq, leg) - rabbit.contact_jacobian(q - h * dq, leg)) / (2 * h)
            np.testing.assert_allclose(rabbit.contact_jacobian_dot_times_dq(q, dq, leg), Jdot_fd @ dq, atol=1e-8)


def test_stance_leg_angle_is_world_angle_of_hip_to_foot_line(rabbit):
    # (A.7): psi + q1 + q2/2 equals the hip->foot direction (equal femur and tibia); exact trig, 1e-12 rad.
    for q, _ in random_states(N_SAMPLES):
        for leg in LEGS:
            d = rabbit.foot_position(q, leg) - q[:2]
            angle = np.arctan2(d[0], d[1])            # (sin a, cos a) = d / |d|
            diff = (rabbit.stance_leg_angle(q, leg) - angle + np.pi) % (2 * np.pi) - np.pi
            assert abs(diff) <= 1e-12


# ---------------------------------------------------------------------------------------------------------------
# Dynamics terms
# ---------------------------------------------------------------------------------------------------------------
def test_mass_matrix_symmetric_positive_definite(model):
    # Symmetry to rounding (1e-13 relative); smallest eigenvalue positive (observed 0.125, with rotors 0.94).
    worst_eig = np.inf
    for q, _ in random_states(N_SAMPLES):
        D = model.mass_matrix(q)
        assert np.max(np.abs(D - D.T)) <= 1e-13 * np.max(np.abs(D))
        eig = np.linalg.eigvalsh(D)
        worst_eig = min(worst_eig, eig[0])
    assert worst_eig > 1e-3


def test_gravity_vector_matches_potential_gradient(rabbit):
    # Central differences of V (~300 J) with h = 1e-5 m/rad: truncation ~h^2 |V'''| / 6 ~ 5e-9,
    # rounding ~eps V / h ~ 7e-9; tolerance 1e-7 N (m).
    h = 1e-5
    for q, _ in random_states(N_SAMPLES):
        fd = np.array([(rabbit.potential_energy(q + h * e) - rabbit.potential_energy(q - h * e)) / (2 * h)
                       for e in np.eye(NQ)])
        np.testing.assert_allclose(rabbit.gravity_vector(q), fd, rtol=0, atol=1e-7)


def test_coriolis_matrix_times_dq_equals_euler_lagrange_vector(model):
    # C from Christoffel symbols of D; C dq from d/dt(dT/d dq) - dT/dq of the link T. Rounding only: 1e-11.
    for q, dq in random_states(N_SAMPLES):
        Cdq = model.coriolis_vector(q, dq)
        np.testing.assert_allclose(model.coriolis_matrix(q, dq) @ dq, Cdq, rtol=0,
                                   atol=1e-11 * max(1.0, np.max(np.abs(Cdq))))


def test_coriolis_vector_matches_finite_difference_lagrangian(rabbit):
    # Independent route: Euler-Lagrange with D from the model, differentiated numerically (h = 1e-5).
    h = 1e-5
    for q, dq in random_states(10):
        Ddot = (rabbit.mass_matrix(q + h * dq) - rabbit.mass_matrix(q - h * dq)) / (2 * h)
        dTdq = np.array([(rabbit.kinetic_energy(q + h * e, dq) - rabbit.kinetic_energy(q - h * e, dq)) / (2 * h)
                         for e in np.eye(NQ)])
        np.testing.assert_allclose(rabbit.coriolis_vector(q, dq), Ddot @ dq - dTdq, rtol=0, atol=1e-7)


def test_skew_symmetry_of_Ddot_minus_2C(model):
    # Ddot is differentiated exactly here (CasADi jtimes of D_fun), not taken from the model's C construction.
    qs, dqs = ca.SX.sym("q", NQ), ca.SX.sym("dq", NQ)
    Ddot_fun = ca.Function("Ddot", [qs, dqs], [ca.jtimes(model.D_fun(qs), qs, dqs)])
    for q, dq in random_states(N_SAMPLES):
        N = np.asarray(Ddot_fun(q, dq)) - 2 * model.coriolis_matrix(q, dq)
        scale = max(1.0, np.max(np.abs(N)))
        assert np.max(np.abs(N + N.T)) <= 1e-12 * scale           # rounding only
        x = np.random.default_rng(1).normal(size=NQ)
        assert abs(x @ N @ x) <= 1e-12 * scale * (x @ x)


def _flight_derivative_functions(model):
    """Symbolic CoM acceleration and rate of centroidal angular momentum along the flight dynamics."""
    q, dq, u = ca.SX.sym("q", NQ), ca.SX.sym("dq", NQ), ca.SX.sym("u", NU)
    ddq = model.flight_dynamics_fun(q, dq, u)
    x, xdot = ca.vertcat(q, dq), ca.vertcat(dq, ddq)
    a_com = ca.jtimes(model.com_velocity_fun(q, dq), x, xdot)
    L_com = model.angular_momentum_fun(q, dq, model.com_fun(q))
    dL = ca.jtimes(L_com, x, xdot)
    return ca.Function("a_com", [q, dq, u], [a_com]), ca.Function("dL", [q, dq, u], [dL])


def test_flight_com_accelerates_at_gravity_for_any_torque(model):
    # Newton for the whole robot: internal torques cannot move the CoM. Rounding: 1e-10 m/s^2.
    a_fun, _ = _flight_derivative_functions(model)
    rng = np.random.default_rng(2)
    for q, dq in random_states(N_SAMPLES):
        a = np.asarray(a_fun(q, dq, rng.uniform(-50, 50, NU))).ravel()
        np.testing.assert_allclose(a, [0.0, -G], rtol=0, atol=1e-10)


def test_flight_angular_momentum_about_com_conserved_for_any_torque(model):
    # Euler for the whole robot: gravity has no moment about the CoM, joint torques are internal.
    # Exact derivative of L_com along the dynamics, rounding only: 1e-10 kg m^2/s^2.
    _, dL_fun = _flight_derivative_functions(model)
    rng = np.random.default_rng(3)
    for q, dq in random_states(N_SAMPLES):
        assert abs(float(dL_fun(q, dq, rng.uniform(-50, 50, NU)))) <= 1e-10


def test_angular_momentum_is_rotation_generator_momentum(model):
    # Noether: L_p = xi^T D dq with xi = d q / d(rotation about p) = [z - p_z, -(x - p_x), 1, 0, 0, 0, 0].
    # Holds with the rotor term too (it only touches joint coordinates). Rounding: 1e-12 relative.
    rng = np.random.default_rng(4)
    for q, dq in random_states(N_SAMPLES):
        p = rng.uniform(-1, 1, 2)
        xi = np.array([q[1] - p[1], -(q[0] - p[0]), 1, 0, 0, 0, 0])
        L_gen = xi @ model.mass_matrix(q) @ dq
        assert abs(model.angular_momentum(q, dq, p) - L_gen) <= 1e-12 * max(1.0, abs(L_gen))


def _integrate(rhs_fun, n, x0, t_end=1.0):
    x = ca.SX.sym("x", 2 * n)
    ddq = rhs_fun(x[:n], x[n:], ca.DM.zeros(NU))
    ode = ca.vertcat(x[n:], ddq[0] if isinstance(ddq, tuple) else ddq)
    grid = np.linspace(0.0, t_end, 101)
    F = ca.integrator("F", "cvodes", {"x": x, "ode": ode}, 0.0, grid,
                      {"abstol": 1e-13, "reltol": 1e-13, "max_num_steps": 200000})
    return np.asarray(F(x0=x0)["xf"])


def test_energy_conserved_without_input(model):
    # Flight (no contact, u = 0), cvodes at 1e-13 tolerances for 1 s from a tumbling state.
    # Drift relative to E0 (~310 J; V referenced to z = 0 with the hip at 1 m): <= 1e-8.
    q0 = np.array([0.0, 1.0, 0.2, np.pi - 0.4, 0.6, np.pi + 0.3, 0.1])
    dq0 = np.array([0.8, 1.0, 1.5, -3.0, 4.0, 2.0, -5.0])
    X = _integrate(model.flight_dynamics_fun, NQ, np.concatenate([q0, dq0]))
    E = np.array([model.total_energy(X[:NQ, k], X[NQ:, k]) for k in range(X.shape[1])])
    drift = np.max(np.abs(E - E[0])) / abs(E[0])
    print(f"relative energy drift {drift:.2e}")
    assert drift <= 1e-8, f"relative energy drift {drift:.2e}"


def test_pinned_energy_conserved_without_input(model):
    # Pinned stance, u = 0: the robot collapses about the stance foot; cvodes 1e-13, 1 s.
    # Drift relative to max(|E|) over the run (E ~ 250 J with V = 0 at the stance foot): <= 1e-8.
    pinned = model.pinned("right")
    q5 = np.array([0.1, np.pi + 0.2, 0.2, np.pi - 0.3, 0.4])
    dq5 = np.array([0.5, 1.0, -0.5, -1.0, 2.0])
    X = _integrate(pinned.dynamics_fun, 5, np.concatenate([q5, dq5]))
    E = np.array([pinned.total_energy(X[:5, k], X[5:, k]) for k in range(X.shape[1])])
    drift = np.max(np.abs(E - E[0])) / np.max(np.abs(E))
    print(f"relative energy drift {drift:.2e}")
    assert drift <= 1e-8, f"relative energy drift {drift:.2e}"


# ---------------------------------------------------------------------------------------------------------------
# Contact, impact (A.3) and reset (A.4)
# ---------------------------------------------------------------------------------------------------------------
def test_stance_dynamics_keeps_stance_foot_acceleration_zero(model):
    # (A.2): J ddq + Jdot dq = 0, and (A.1) holds with the returned lambda. Rounding: 1e-9.
    rng = np.random.default_rng(5)
    for q, dq in random_states(N_SAMPLES):
        u = rng.uniform(-50, 50, NU)
        for leg in LEGS:
            ddq, lam = model.stance_dynamics(q, dq, u, leg)
            J = model.contact_jacobian(q, leg)
            np.testing.assert_allclose(J @ ddq + model.contact_jacobian_dot_times_dq(q, dq, leg), 0, atol=1e-9)
            residual = (model.mass_matrix(q) @ ddq + model.coriolis_vector(q, dq) + model.gravity_vector(q)
                        - model.B @ u - J.T @ lam)
            np.testing.assert_allclose(residual, 0, atol=1e-9)


def test_stance_force_matches_thesis_formula(rabbit):
    # (A.12): lam = (J D^-1 J^T)^-1 [J D^-1 (C dq + G - B u) - Jdot dq]. Rounding: 1e-9 relative.
    rng = np.random.default_rng(6)
    for q, dq in random_states(10):
        u = rng.uniform(-50, 50, NU)
        D, J = rabbit.mass_matrix(q), rabbit.contact_jacobian(q, "left")
        h = rabbit.coriolis_vector(q, dq) + rabbit.gravity_vector(q)
        Di = np.linalg.inv(D)
        lam = np.linalg.solve(J @ Di @ J.T,
                              J @ Di @ (h - rabbit.B @ u) - rabbit.contact_jacobian_dot_times_dq(q, dq, "left"))
        np.testing.assert_allclose(rabbit.stance_dynamics(q, dq, u, "left")[1], lam, rtol=1e-9, atol=1e-9)


def test_impact_zeroes_new_stance_foot_velocity(model):
    # Post-impact velocity of the striking foot is zero to rounding: <= 1e-12 m/s.
    worst = 0.0
    for q, dq in random_states(N_SAMPLES):
        for leg in LEGS:
            dq_plus, _ = model.impact(q, dq, leg)
            worst = max(worst, np.max(np.abs(model.foot_velocity(q, dq_plus, leg))))
    assert worst <= 1e-12, f"worst foot velocity {worst:.2e} m/s"


def test_impact_conserves_angular_momentum_about_impact_point(model):
    # The impulse acts at the striking foot, so L about that point is unchanged: <= 1e-10 relative.
    for q, dq in random_states(N_SAMPLES):
        for leg in LEGS:
            dq_plus, _ = model.impact(q, dq, leg)
            p = model.foot_position(q, leg)
            L_minus, L_plus = model.angular_momentum(q, dq, p), model.angular_momentum(q, dq_plus, p)
            assert abs(L_plus - L_minus) <= 1e-10 * max(1.0, abs(L_minus))


def test_impact_momentum_change_equals_impulse(model):
    # Linear momentum: M (v_com+ - v_com-) = F (the only external impulse). Rounding: 1e-10 N s.
    for q, dq in random_states(N_SAMPLES):
        for leg in LEGS:
            dq_plus, F = model.impact(q, dq, leg)
            dp = 32.0 * (model.com_velocity(q, dq_plus) - model.com_velocity(q, dq))
            np.testing.assert_allclose(dp, F, rtol=0, atol=1e-10 * max(1.0, np.max(np.abs(F))))


def test_impact_does_not_increase_energy(model):
    # Carnot: T+ - T- = -1/2 (dq+ - dq-)^T D (dq+ - dq-) <= 0, identity to 1e-10 relative.
    for q, dq in random_states(N_SAMPLES):
        for leg in LEGS:
            dq_plus, _ = model.impact(q, dq, leg)
            T_minus, T_plus = model.kinetic_energy(q, dq), model.kinetic_energy(q, dq_plus)
            d = dq_plus - dq
            loss = 0.5 * d @ model.mass_matrix(q) @ d
            assert T_plus <= T_minus + 1e-12 * T_minus
            assert abs((T_minus - T_plus) - loss) <= 1e-10 * T_minus


def test_impact_is_idempotent(rabbit):
    # A second impact at rest on the same foot changes nothing (the map is a D-orthogonal projection): 1e-12.
    for q, dq in random_states(10):
        dq_plus, _ = rabbit.impact(q, dq, "left")
        dq_again, F_again = rabbit.impact(q, dq_plus, "left")
        np.testing.assert_allclose(dq_again, dq_plus, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(dq_plus))))
        np.testing.assert_allclose(F_again, 0, atol=1e-10)


def test_gait_touchdown_impulse_pushes_up_and_old_stance_foot_lifts(rabbit):
    # A physically consistent heel strike: F_z > 0 (ground pushes up) and the released foot moves up.
    _, _, q, dq = gait_touchdown_state(rabbit)
    assert abs(rabbit.foot_position(q, "left")[1]) <= 1e-12            # both feet on the ground
    assert rabbit.foot_velocity(q, dq, "left")[1] < 0                    # striking foot moving down
    dq_plus, F = rabbit.impact(q, dq, "left")
    assert F[1] > 0
    assert rabbit.foot_velocity(q, dq_plus, "right")[1] > 0


def test_reset_swaps_legs_and_is_an_involution(rabbit):
    H = reset_matrix()
    np.testing.assert_array_equal(H @ H, np.eye(NQ))
    for q, dq in random_states(10):
        qr, dqr = rabbit.reset(q, dq)
        np.testing.assert_array_equal(qr, q[[0, 1, 2, 5, 6, 3, 4]])
        np.testing.assert_array_equal(dqr, dq[[0, 1, 2, 5, 6, 3, 4]])
        cq, cdq = rabbit.reset_fun(q, dq)
        np.testing.assert_array_equal(np.asarray(cq).ravel(), qr)


def test_reset_is_a_symmetry_of_the_model(model):
    # Identical legs: D(Hq) = H D(q) H, energies equal, feet exchanged. Rounding: 1e-12.
    assert model.params.is_symmetric
    H = model.H_reset
    for q, dq in random_states(10):
        qr, dqr = model.reset(q, dq)
        np.testing.assert_allclose(model.mass_matrix(qr), H @ model.mass_matrix(q) @ H, atol=1e-12)
        np.testing.assert_allclose(model.coriolis_vector(qr, dqr), H @ model.coriolis_vector(q, dq), atol=1e-11)
        assert abs(model.total_energy(qr, dqr) - model.total_energy(q, dq)) <= 1e-12 * abs(model.total_energy(q, dq))
        np.testing.assert_allclose(model.foot_position(qr, "right"), model.foot_position(q, "left"), atol=1e-14)


# ---------------------------------------------------------------------------------------------------------------
# Pinned-stance model
# ---------------------------------------------------------------------------------------------------------------
def random_pinned_states(n, seed=7):
    return [(q[2:], dq[2:]) for q, dq in random_states(n, seed)]


def test_pinned_and_floating_models_agree(model):
    # Pinned ddq5 = floating (A.1)-(A.2) ddq[2:], hip acceleration and contact force equal.
    # Two separate Lagrangian derivations; rounding and conditioning only: 1e-9 relative.
    rng = np.random.default_rng(8)
    for leg in LEGS:
        pinned = model.pinned(leg)
        for q5, dq5 in random_pinned_states(N_SAMPLES):
            u = rng.uniform(-50, 50, NU)
            q, dq = pinned.to_floating(q5, dq5, rng.uniform(-1, 1, 2))
            ddq, lam = model.stance_dynamics(q, dq, u, leg)
            ddq5, lam5 = pinned.dynamics(q5, dq5, u)
            scale = max(1.0, np.max(np.abs(ddq)))
            np.testing.assert_allclose(ddq5, ddq[2:], rtol=0, atol=1e-9 * scale)
            np.testing.assert_allclose(lam5, lam, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(lam))))


def test_pinned_mass_matrix_is_projected_floating_mass_matrix(model):
    # D5 = T^T D T with T = d(q)/d(q5) (finite differences, h = 1e-6: 1e-8 kg m^2).
    h = 1e-6
    for leg in LEGS:
        pinned = model.pinned(leg)
        for q5, _ in random_pinned_states(10):
            Tm = np.column_stack([(pinned.to_floating(q5 + h * e, np.zeros(5))[0]
                                   - pinned.to_floating(q5 - h * e, np.zeros(5))[0]) / (2 * h) for e in np.eye(5)])
            q, _ = pinned.to_floating(q5, np.zeros(5))
            np.testing.assert_allclose(pinned.mass_matrix(q5), Tm.T @ model.mass_matrix(q) @ Tm, atol=1e-8)


def test_pinned_skew_symmetry_of_Ddot_minus_2C(model):
    q5s, dq5s = ca.SX.sym("q5", 5), ca.SX.sym("dq5", 5)
    pinned = model.pinned("left")
    Ddot_fun = ca.Function("Ddot5", [q5s, dq5s], [ca.jtimes(pinned.D_fun(q5s), q5s, dq5s)])
    for q5, dq5 in random_pinned_states(N_SAMPLES):
        N = np.asarray(Ddot_fun(q5, dq5)) - 2 * pinned.coriolis_matrix(q5, dq5)
        assert np.max(np.abs(N + N.T)) <= 1e-12 * max(1.0, np.max(np.abs(N)))   # rounding only
        np.testing.assert_allclose(pinned.coriolis_matrix(q5, dq5) @ dq5, pinned.coriolis_vector(q5, dq5),
                                   atol=1e-11 * max(1.0, np.max(np.abs(pinned.coriolis_vector(q5, dq5)))))


def test_pinned_floating_round_trip(rabbit):
    # to_floating puts the stance foot at p_st with zero velocity; from_floating inverts it. 1e-14.
    rng = np.random.default_rng(9)
    for leg in LEGS:
        pinned = rabbit.pinned(leg)
        for q5, dq5 in random_pinned_states(10):
            p = rng.uniform(-1, 1, 2)
            q, dq = pinned.to_floating(q5, dq5, p)
            np.testing.assert_allclose(rabbit.foot_position(q, leg), p, atol=1e-14)
            np.testing.assert_allclose(rabbit.foot_velocity(q, dq, leg), 0, atol=1e-13)
            q5b, dq5b, pb = pinned.from_floating(q, dq)
            np.testing.assert_array_equal(q5b, q5)
            np.testing.assert_array_equal(dq5b, dq5)
            np.testing.assert_allclose(pb, p, atol=1e-14)
            other = LEGS[1 - LEGS.index(leg)]
            np.testing.assert_allclose(pinned.swing_foot_position(q5), rabbit.foot_position(q, other) - p,
                                       atol=1e-14)


def test_pinned_impact_reset_lands_on_the_same_pinned_model(rabbit):
    # Delta = reset o impact: the new stance leg is relabelled "right"; the hip velocity of the relabelled pinned
    # state equals the floating post-impact hip velocity (stance foot velocity zero). 1e-12.
    pinned = rabbit.pinned("right")
    q5, dq5, q, dq = gait_touchdown_state(rabbit)
    q5p, dq5p, F = pinned.impact_reset(q5, dq5)
    dq_plus, F_float = rabbit.impact(q, dq, "left")
    np.testing.assert_allclose(F, F_float, atol=1e-12)
    np.testing.assert_allclose(q5p, (rabbit.H_reset @ q)[2:], atol=0)
    q_new, dq_new = pinned.to_floating(q5p, dq5p, rabbit.foot_position(q, "left"))
    np.testing.assert_allclose(q_new, rabbit.H_reset @ q, atol=1e-14)
    np.testing.assert_allclose(dq_new, rabbit.H_reset @ dq_plus, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# API hygiene
# ---------------------------------------------------------------------------------------------------------------
def test_wrong_shapes_raise_dimension_error_naming_the_argument(rabbit):
    with pytest.raises(DimensionError, match=r"Incompatible dimensions of q; expected \(7,\) but found \(5,\)"):
        rabbit.mass_matrix(np.zeros(5))
    with pytest.raises(DimensionError, match=r"dimensions of u; expected \(4,\)"):
        rabbit.flight_dynamics(np.zeros(7), np.zeros(7), np.zeros(3))
    with pytest.raises(DimensionError, match=r"dimensions of q5"):
        rabbit.pinned("left").mass_matrix(np.zeros(7))
    # Column vectors are accepted.
    np.testing.assert_array_equal(rabbit.mass_matrix(np.zeros((7, 1))), rabbit.mass_matrix(np.zeros(7)))


def test_unknown_leg_lists_valid_names(rabbit):
    with pytest.raises(ValueError, match=r"Invalid new_stance 'middle'. Valid names: \['right', 'left'\]"):
        rabbit.impact(np.zeros(7), np.zeros(7), "middle")
    with pytest.raises(ValueError, match=r"Invalid stance 'Right'"):
        rabbit.pinned("Right")


def test_bad_description_file_names_the_key(tmp_path):
    text = DEFAULT_TOML.read_text()
    bad = tmp_path / "rabbit.toml"
    bad.write_text(text.replace("inertia_yy = 0.47", "inertia = 0.47", 1))
    with pytest.raises(RabbitParameterError,
                       match=r"\[\[body\]\] #2 \('right_femur'\): key 'inertia': expected \[ixx, iyy, izz\]"):
        RabbitParameters.from_toml(bad)
    bad.write_text(text.replace('"left_knee"]', '"knee"]', 1))
    with pytest.raises(RabbitParameterError, match=r"\[meta\] key 'coordinates': expected"):
        RabbitParameters.from_toml(bad)
    bad.write_text(text.replace('name = "left_foot"', 'name = "left_toe"', 1))
    with pytest.raises(RabbitParameterError, match=r"rabbit\.toml: \[\[contact\]\] key 'name': expected the contacts "
                                                   r"right_foot and left_foot \(one each\), got \['left_toe', "
                                                   r"'right_foot'\]"):
        RabbitParameters.from_toml(bad)
    bad.write_text(text.replace("mass = 3.2", "mass = 0.0", 1))
    with pytest.raises(RabbitParameterError, match=r"\[\[body\]\] #3 \('right_tibia'\): key 'mass': expected a number "
                                                   r"> 0 \(kg\) for the RABBIT model, got 0\.0"):
        RabbitParameters.from_toml(bad)


def test_coordinate_names_match_description_file():
    assert list(COORDINATES) == _TOML["meta"]["coordinates"]


def test_casadi_functions_generate_c_code(rabbit, tmp_path):
    funs = rabbit.casadi_functions()
    assert all(name.startswith("rabbit_") for name in funs)
    assert {"rabbit_D", "rabbit_C", "rabbit_Cdq", "rabbit_G", "rabbit_J_right", "rabbit_J_left",
            "rabbit_impact_left", "rabbit_pinned_right_D"} <= set(funs)
    cg = ca.CodeGenerator("rabbit_model.c")
    for f in funs.values():
        cg.add(f)
    out = cg.generate(str(tmp_path) + "/")
    source = open(out).read()
    assert "rabbit_stance_dynamics_right" in source and "rabbit_pinned_left_impact_reset" in source


def test_module_example_runs():
    import models.rabbit_symbolic as module
    result = doctest.testmod(module)
    assert result.attempted >= 4 and result.failed == 0


@pytest.mark.parametrize("cls", [RabbitModel, PinnedRabbitModel, RabbitParameters])
def test_public_methods_document_every_argument(cls):
    for name, member in inspect.getmembers(cls):
        if name.startswith("_") or not callable(member):
            continue
        func = member.__func__ if inspect.ismethod(member) else member
        doc = func.__doc__
        assert doc, f"{cls.__name__}.{name} has no docstring"
        for arg in list(inspect.signature(func).parameters)[1:]:
            assert re.search(rf"^\s*{arg} :", doc, re.M), f"{cls.__name__}.{name} does not document '{arg}'"
        assert "Returns" in doc, f"{cls.__name__}.{name} has no Returns section"
