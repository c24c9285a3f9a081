"""Digit's inverse kinematics (controllers/digit_ik.py): Algorithm B.1 for the legs (thesis Appendix B.2, (B.3)-(B.6))
and the arms' pseudo-inverse IK to Cartesian hand targets (Sect. 4.4), on the robot file's CasADi kinematics."""
import numpy as np
import pytest

from controllers.digit_ik import ArmIK, LegIK, pseudo_inverse_step
from controllers.walking import load_walking_config
from controllers.walking_digit_data import load_digit_standing
from models.kinematics import Kinematics


@pytest.fixture(scope="module")
def setup():
    d = load_walking_config("digit")
    k = Kinematics("digit")
    st = load_digit_standing("flat")
    q0 = np.array([st.q[n] for n in k.coordinate_names])
    return d, k, LegIK(k, d), ArmIK(k, d), q0


def test_leg_ik_converges_from_perturbed_states(setup):
    """Algorithm B.1 (20 iterations, tolerance 1e-4 m) from 20 states with the six joints perturbed by up to
    0.15 rad returns to the CoM-from-foot tasks of the standing pose: residual <= 1e-4 m, and the joints within
    1e-3 rad of the pose (the system is square, J (6 x 6) has smallest singular value 0.26 m/rad, so a task error
    within the tolerance leaves at most sqrt(6) 1e-4 / 0.26 = 9.4e-4 rad; measured 3.2e-4)."""
    d, k, leg, _, q0 = setup
    qc = leg.enforce_chain(q0)
    x_des, _ = leg.task(qc)
    rng = np.random.default_rng(20)
    for _ in range(20):
        q = qc.copy()
        q[leg.iq] += rng.uniform(-0.15, 0.15, len(leg.iq))
        r = leg.solve(q, x_des)
        assert r.converged and r.residual <= d.ik_tolerance and r.iterations <= d.ik_iterations
        assert np.max(np.abs(r.q[leg.iq] - qc[leg.iq])) < 1e-3


@pytest.mark.parametrize("shift", [
    np.array([0.03, 0.0, 0.0, 0.03, 0.0, 0.0]),        # stance: CoM 3 cm ahead of both feet
    np.array([0.0, 0.0, -0.05, 0.0, 0.0, -0.05]),      # crouch 5 cm
    np.array([0.0, 0.0, 0.0, -0.12, -0.03, -0.06]),    # swing: right foot 12 cm ahead, 3 cm out, 6 cm up
])
def test_leg_ik_reaches_stance_and_swing_targets(setup, shift):
    """CoM-from-foot targets moved from the standing pose (stance and swing forms of the same task) are met to
    the tolerance 1e-4 m within the 20 iterations."""
    d, k, leg, _, q0 = setup
    x0, _ = leg.task(leg.enforce_chain(q0))
    r = leg.solve(q0, x0 + shift)
    assert r.converged and r.residual <= 1e-4


def test_leg_ik_leaves_the_other_coordinates_untouched(setup):
    """Only the six IK joints and the two tarsi (by (B.3)) change; every other coordinate is returned bitwise."""
    d, k, leg, _, q0 = setup
    x0, _ = leg.task(leg.enforce_chain(q0))
    r = leg.solve(q0, x0 + np.array([0.02, 0.01, -0.02, 0.02, 0.01, -0.02]))
    changed = set(leg.iq) | set(leg.iq_tarsus.values())
    others = [i for i in range(k.nq) if i not in changed]
    assert np.array_equal(r.q[others], q0[others])
    for lg in leg.legs:  # (B.3): q_knee + q_tarsus + springs = 0
        springs = sum(r.q[i] for i in leg.iq_springs[lg])
        assert abs(r.q[leg.iq_knee[lg]] + r.q[leg.iq_tarsus[lg]] + springs) < 1e-15


def test_knee_column_is_the_constrained_jacobian_b6(setup):
    """The task Jacobian with the knee column J_knee - J_tarsus (B.6) equals central differences of the task
    along each joint with (B.3) enforced (h = 1e-6 rad), to 1e-8 m/rad."""
    d, k, leg, _, q0 = setup
    qc = leg.enforce_chain(q0)
    _, J = leg.task(qc)
    h = 1e-6
    for c, i in enumerate(leg.iq):
        qp, qm = qc.copy(), qc.copy()
        qp[i] += h
        qm[i] -= h
        fd = (leg.task(leg.enforce_chain(qp))[0] - leg.task(leg.enforce_chain(qm))[0]) / (2 * h)
        assert np.max(np.abs(J[:, c] - fd)) < 1e-8


@pytest.mark.parametrize("case", ["flat", "slope5"])
def test_chain_rule_b3_is_within_3_mrad_of_the_exact_achilles_loop(setup, case):
    """(B.3) with the measured springs, q_tarsus = -q_knee - q_shin - q_heel_spring, against the robot file's
    exact loop (the plant's static equilibrium closes the achilles rods): within 3e-3 rad (measured 2.7e-3 flat)."""
    d, k, leg, _, _ = setup
    st = load_digit_standing(case)
    q = np.array([st.q[n] for n in k.coordinate_names])
    qc = leg.enforce_chain(q)
    for lg in leg.legs:
        assert abs(qc[leg.iq_tarsus[lg]] - q[leg.iq_tarsus[lg]]) < 3e-3


def test_joint_rates_map_to_the_desired_task_rates(setup):
    """qdot_IK = J^+ xdot_des (Algorithm B.1 line 14): J qdot_IK = xdot_des to 1e-12 (J square, full rank)."""
    d, k, leg, _, q0 = setup
    x0, _ = leg.task(leg.enforce_chain(q0))
    xdot = np.array([0.3, 0.05, -0.02, 0.3, 0.05, 0.1])
    r = leg.solve(q0, x0, xdot)
    _, J = leg.task(r.q)
    assert np.max(np.abs(J @ r.qdot - xdot)) < 1e-12


def test_arm_ik_reaches_hand_targets_and_leaves_the_legs_untouched(setup):
    """Hand targets moved by up to 6 cm from the arms' pose are met to the tolerance 1e-4 m within 20
    iterations; only the eight arm joints change."""
    d, k, _, arm, q0 = setup
    h0, _ = arm.task(q0)
    rng = np.random.default_rng(4)
    for _ in range(10):
        r = arm.solve(q0, h0 + rng.uniform(-0.06, 0.06, 6))
        assert r.converged and r.residual <= d.arm_tolerance and r.iterations <= d.arm_iterations
        others = [i for i in range(k.nq) if i not in arm.iq]
        assert np.array_equal(r.q[others], q0[others])


def test_wide_pseudo_inverse_is_the_minimum_norm_solution():
    """For the wide arm Jacobian J^+ = J^T (J J^T)^-1: J (J^+ r) = r and J^+ r has no null-space component
    (to 1e-12); for a tall J it is (J^T J)^-1 J^T (B.4), the least-squares solution."""
    rng = np.random.default_rng(1)
    J, r = rng.normal(size=(3, 4)), rng.normal(size=3)
    dq = pseudo_inverse_step(J, r)
    null = np.linalg.svd(J)[2][-1]
    assert np.max(np.abs(J @ dq - r)) < 1e-12 and abs(null @ dq) < 1e-12
    Jt, rt = rng.normal(size=(6, 4)), rng.normal(size=6)
    assert np.max(np.abs(pseudo_inverse_step(Jt, rt) - np.linalg.lstsq(Jt, rt, rcond=None)[0])) < 1e-12


def test_unreachable_hand_target_is_reported_not_converged(setup):
    """A hand target 2 m from the shoulder: the IK takes its 20 steps and reports converged = False with the
    residual (> 0.5 m), without raising."""
    d, k, _, arm, q0 = setup
    h0, _ = arm.task(q0)
    r = arm.solve(q0, h0 + np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert not r.converged and r.residual > 0.5 and r.iterations == d.arm_iterations
