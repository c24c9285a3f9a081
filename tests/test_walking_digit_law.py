"""Digit's instance of the shared walking law (controllers/walking.py with models/data/walking_digit.toml): its
outputs (3.22) at the flat standing start, Algorithm B.1 with the direct joint tasks and the arms (Appendix B.2),
the toe map to the toe motors (Sect. 4.4), Table 4.3's gains with the stance toes passive, the stance-knee
feed-forward and the torque limits."""
from dataclasses import replace

import numpy as np
import pytest

from controllers.walking import walking_controller
from controllers.walking_digit_data import load_digit_standing


@pytest.fixture(scope="module")
def law():
    ctl = walking_controller("digit")
    st = load_digit_standing("flat")
    q0 = np.array([st.q[n] for n in ctl.qn])
    return ctl, q0


def started(ctl, q0, stance=1):
    ctl.start(0.0, q0, stance=stance)
    return ctl


def test_outputs_at_the_standing_start_equal_their_references(law):
    """At t = 0 of a walk from the flat standing start the references (3.23) are the measured outputs h^init on
    rows 3-8 (hip yaws, CoM height (start blend), swing foot from stance foot): errors 0 to 1e-15; the torso and
    the swing foot's pitch and roll have references 0 (flat ground) and the standing start has them within 1e-3 rad
    (measured: torso pitch -3.2e-4 rad, the soles flat to 1e-9)."""
    ctl, q0 = law
    for stance in (1, -1):
        started(ctl, q0, stance)
        o = ctl.step(0.0, q0, np.zeros(ctl.nu), {}, ctl.h_init[5:7].copy())
        assert o.h.shape == (10,)
        assert np.max(np.abs(o.errors[2:8])) <= 1e-15
        assert np.max(np.abs(o.h_d[[0, 1, 8, 9]])) == 0.0
        assert np.max(np.abs(o.errors[[0, 1]])) < 1e-3
        assert np.max(np.abs(o.errors[[8, 9]])) < 1e-6


def test_ik_converges_at_the_standing_start_and_reproduces_the_references(law):
    """Algorithm B.1 + direct tasks + arms from the standing start with a swing target 10 cm ahead, 5 cm up and
    the foot pitched 0.1 rad, rolled -0.05 rad: converged (every task <= 1e-4), and the outputs at q_d are the
    references: the torso (set directly) to 1e-12 rad, the hip yaws exactly, rows 5-10 within 2e-4 (m, rad)."""
    ctl, q0 = law
    for sigma in (1, -1):
        started(ctl, q0, sigma)
        h0, _ = ctl.outputs(q0, sigma, 0.0, 0.0, 0.0)
        hd = h0.copy()
        hd[0:2] = 0.0
        hd[2:4] = (0.02, -0.03)
        hd[4] = 0.95
        hd[5:8] += (0.10, 0.0, 0.05)
        hd[8:10] = (0.1, -0.05)
        q_d, qd_d, res, ok = ctl.inverse_kinematics_b1(q0, np.zeros(ctl.nu), hd, np.zeros(10), sigma, 0.0, 0.0, 0.0)
        assert ok and res <= 1e-4
        h, _ = ctl.outputs(q_d, sigma, 0.0, 0.0, 0.0)
        assert np.max(np.abs(h[0:2] - hd[0:2])) <= 1e-12
        assert np.array_equal(h[2:4], hd[2:4])
        assert np.max(np.abs(h[4:10] - hd[4:10])) <= 2e-4
        assert ctl.leg_ik_result.iterations <= ctl.cfg.ik_iterations


def test_ik_rates_move_the_outputs_at_their_reference_rates(law):
    """The joint rate targets of B.1 (``J^+ xdot_des``), the hip yaws and the toe rates, integrated for 1e-6 s
    from q_d, move outputs 3-10 at the reference rates dh_d/dt (the measured CoM at rest: task rates are the
    references' only) within 1e-4 relative to the largest rate (first-order finite difference)."""
    ctl, q0 = law
    sigma = 1
    started(ctl, q0, sigma)
    hd, _ = ctl.outputs(q0, sigma, 0.0, 0.0, 0.0)
    hd[0:2] = 0.0
    dhd = np.array([0.0, 0.0, 0.1, -0.2, 0.05, 0.8, 0.3, 0.4, 0.5, -0.3])
    q_d, qd_d, _, ok = ctl.inverse_kinematics_b1(q0, np.zeros(ctl.nu), hd, dhd, sigma, 0.0, 0.0, 0.0)
    assert ok
    eps = 1e-6
    q2 = q_d.copy()
    for n in ctl.un:
        if n in ctl.iq and not n.endswith(("wx", "wy", "wz", "vx", "vy", "vz")):
            q2[ctl.iq[n]] += eps * qd_d[ctl.iu[n]]
    h1, _ = ctl.outputs(q_d, sigma, 0.0, 0.0, 0.0)
    h2, _ = ctl.outputs(q2, sigma, 0.0, 0.0, 0.0)
    rate = (h2 - h1) / eps
    assert np.max(np.abs(rate[2:10] - dhd[2:10])) <= 1e-4 * np.max(np.abs(dhd))


def test_sole_output_jacobian_matches_finite_differences(law):
    """The Jacobian of the 10 outputs over the joint columns equals central differences to 1e-6 (relative to its
    largest entry) at a perturbed standing start."""
    ctl, q0 = law
    rng = np.random.default_rng(4)
    q = q0.copy()
    joints = [n for n in ctl.un if n in ctl.iq and ":" not in n and n not in ("x", "y", "z")]
    for n in joints:
        q[ctl.iq[n]] += rng.uniform(-0.05, 0.05)
    S = ctl._joint_columns(joints)
    _, J = ctl.outputs_sole(q, -1, 0.02, -0.03, 0.3, S)
    h = 1e-6
    Jfd = np.zeros_like(J)
    for k, n in enumerate(joints):
        a, b = q.copy(), q.copy()
        a[ctl.iq[n]] += h
        b[ctl.iq[n]] -= h
        ha, hb = ctl.outputs_sole(a, -1, 0.02, -0.03, 0.3)[0], ctl.outputs_sole(b, -1, 0.02, -0.03, 0.3)[0]
        Jfd[:, k] = (ha - hb) / (2 * h)
    assert np.max(np.abs(J - Jfd)) <= 1e-6 * np.max(np.abs(J))


def test_swing_toe_motor_targets_come_from_the_toe_map(law):
    """The swing leg's two toe motor targets are the toe map's motors at the IK's toe pitch and roll: mapped back
    (``ToeLinkage.toe_angles``) they give those angles to 1e-10 rad; the stance leg's toe motors get no torque."""
    ctl, q0 = law
    for sigma in (1, -1):
        started(ctl, q0, sigma)
        hd, _ = ctl.outputs(q0, sigma, 0.0, 0.0, 0.0)
        hd[0:2] = 0.0
        hd[8:10] = (0.15, 0.08)
        q_d, qd_d, _, ok = ctl.inverse_kinematics_b1(q0, np.zeros(ctl.nu), hd, np.zeros(10), sigma, 0.0, 0.0, 0.0)
        assert ok
        qm, _ = ctl.motor_targets(q0, q_d, qd_d, sigma)
        sw = ctl.leg(-sigma)
        km = [ctl.motor_joints.index(n) for n in ctl.toe_motor_names(-sigma)]
        angles = ctl.toe_map.toe_angles(sw, *qm[km])
        want = [q_d[ctl.iq[f"{sw}-toe-pitch"]], q_d[ctl.iq[f"{sw}-toe-roll"]]]
        assert np.max(np.abs(angles - want)) <= 1e-10
        tau = ctl.low_level(q0, np.zeros(ctl.nu), q_d, qd_d, sigma, 0.0, 0.0, 0.0)
        for n in ctl.toe_motor_names(sigma):
            assert tau[ctl.motor_joints.index(n)] == 0.0


def test_gains_are_table_4_3_by_stance(law):
    """Stance leg: Table 4.3's stance K_p (hip pitch 400, toes 0), swing leg its swing K_p (hip pitch 800, toes
    500), the same K_d = 0.9 x the printed value; arms K_p 100 whatever the stance."""
    ctl, _ = law
    kp, kd = ctl.gains(1)
    i = ctl.motor_joints.index
    assert (kp[i("left-hip-pitch")], kp[i("right-hip-pitch")]) == (400.0, 800.0)
    assert (kp[i("left-toe-a")], kp[i("right-toe-b")]) == (0.0, 500.0)
    assert kd[i("left-knee")] == kd[i("right-knee")] == pytest.approx(0.9 * 38.05, rel=1e-15)
    assert kp[i("left-elbow")] == kp[i("right-shoulder-roll")] == 100.0
    kp2, _ = ctl.gains(-1)
    assert (kp2[i("left-hip-pitch")], kp2[i("right-hip-pitch")]) == (800.0, 400.0)


def test_stance_knee_feedforward_is_150_N_m_extending(law):
    """The public code's stance-knee feed-forward (configured 150 N m; the data file's default is the ALIP force
    instead) adds +150 N m (left stance) / -150 N m (right stance, mirrored knee axes: the sign of the standing
    equilibrium's knee torque) on the stance knee only, nothing elsewhere (to 1e-12 N m)."""
    ctl, q0 = law
    started(ctl, q0, 1)
    hd, _ = ctl.outputs(q0, 1, 0.0, 0.0, 0.0)
    for sigma, sign in ((1, 1.0), (-1, -1.0)):
        q_d, qd_d, _, _ = ctl.inverse_kinematics_b1(q0, np.zeros(ctl.nu), hd, np.zeros(10), sigma, 0.0, 0.0, 0.0)
        cfg = ctl.cfg
        ctl.cfg = replace(cfg, stance_knee_torque=150.0, alip_force=False)
        try:
            with_ff = ctl.low_level(q0, np.zeros(ctl.nu), q_d, qd_d, sigma, 0.0, 0.0, 0.0)
        finally:
            ctl.cfg = cfg
        ctl.cfg = replace(cfg, stance_knee_torque=0.0, alip_force=False)
        try:
            without = ctl.low_level(q0, np.zeros(ctl.nu), q_d, qd_d, sigma, 0.0, 0.0, 0.0)
        finally:
            ctl.cfg = cfg
        d = with_ff - without
        k = ctl.motor_joints.index(f"{ctl.leg(sigma)}-knee")
        assert d[k] == pytest.approx(sign * 150.0, abs=1e-12)
        assert np.max(np.abs(np.delete(d, k))) <= 1e-12


def test_torques_stay_within_the_robot_file_limits(law):
    """Far from its targets (joints 0.5 rad off, rates 5 rad/s) the law's torques are clipped to the robot file's
    limits (digit.toml torque_limit): |tau| <= limit on every motor, and some motors are at their limit."""
    ctl, q0 = law
    started(ctl, q0, 1)
    rng = np.random.default_rng(1)
    q = q0.copy()
    for n in ctl.motor_joints:
        q[ctl.iq[n]] += 0.5 * rng.choice([-1.0, 1.0])
    u = rng.choice([-5.0, 5.0], ctl.nu)
    hd, _ = ctl.outputs(q0, 1, 0.0, 0.0, 0.0)
    q_d, qd_d, _, _ = ctl.inverse_kinematics_b1(q0, np.zeros(ctl.nu), hd, np.zeros(10), 1, 0.0, 0.0, 0.0)
    tau = ctl.low_level(q, u, q_d, qd_d, 1, 0.0, 0.0, 0.0)
    assert np.all(np.abs(tau) <= ctl.torque_limit)
    assert np.sum(np.abs(tau) == ctl.torque_limit) >= 4


def test_alip_force_feedforward_carries_the_weight_at_the_standing_start(law):
    """The ALIP-force feed-forward (the data file's choice, shared with Cassie's law): at the standing start in
    left stance, the stance leg's torques -J^T F with F = m g (p_CoM - p_st)/(p_CoM - p_st)_z; its knee torque
    equals the single-support static knee torque to 15 % (twice the double-support equilibrium's 64 N m: 128 N m;
    the legs' own weight and the springs make the difference), with the extending sign (+ on the left knee)."""
    ctl, q0 = law
    assert ctl.cfg.alip_force and ctl.cfg.stance_knee_torque == 0.0
    tau = ctl.gravity_torques(q0, 1, 0.0, 0.0)
    st = load_digit_standing("flat")
    k = ctl.motor_joints.index("left-knee")
    assert tau[k] == pytest.approx(2 * st.tau["left-knee"], rel=0.15)
    assert np.all(tau[[i for i, n in enumerate(ctl.motor_joints) if not n.startswith("left-")]] == 0.0)


def test_hip_yaw_references_turn_the_pelvis_the_commanded_way(law):
    """Digit's hip yaw axes point down (a positive joint angle turns the foot right relative to the pelvis:
    ``hip_yaw_sign`` -1, Cassie's +1), so the law turns the hip-yaw references (3.23) by -dpsi: at the step end
    (s = 1) of a step with turn dpsi = 0.2 rad the stance hip yaw reference, set on the standing start, turns the
    pelvis relative to the stance foot by +dpsi/2 (to 2 %), the swing foot relative to the pelvis by +dpsi/2 (the
    heading feedback is then negative feedback; with Cassie's sign it spun Digit at 0.30 rad/s at zero command)."""
    from controllers.walking import references

    ctl, q0 = law
    assert ctl.yaw_sign == -1.0 and walking_controller("cassie").yaw_sign == 1.0
    started(ctl, q0, 1)
    dpsi = 0.2
    hd, _ = references(ctl.cfg, ctl.cfg.alip.T_s, 1.0, ctl.h_init, ctl.h_init[5:7], 0.0, 0.0, ctl.yaw_sign * dpsi, 0.0,
                       ctl.z_init)
    q = q0.copy()
    q[ctl.iq["left-hip-yaw"]], q[ctl.iq["right-hip-yaw"]] = hd[2], hd[3]
    pelvis_over_stance = (ctl.heading(q) - ctl.foot_yaw(q, 1)) - (ctl.heading(q0) - ctl.foot_yaw(q0, 1))
    swing_over_pelvis = (ctl.foot_yaw(q, -1) - ctl.foot_yaw(q0, -1))
    # with the pelvis held, the stance foot turns by -dpsi/2: the pelvis over the foot by +dpsi/2
    assert pelvis_over_stance == pytest.approx(dpsi / 2, rel=0.02)
    assert swing_over_pelvis == pytest.approx(dpsi / 2, rel=0.02)
