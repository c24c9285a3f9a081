"""The walking law of controllers/walking.py: references (3.23), outputs (3.22) and their Jacobian, IK, step
management, ALIP state, generated kinematics against the plant, configuration errors."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.walking import (N_OUT, height_reference, load_walking_config, references, rot_z,
                                 walking_controller)
from models.errors import ParameterError
from models.robot_file import RobotFileError


@pytest.fixture(scope="module")
def cfg():
    return load_walking_config("cassie")


@pytest.fixture(scope="module")
def ctl():
    return walking_controller("cassie")


@pytest.fixture(scope="module")
def standing():
    """(plant, q*) of Cassie's static standing equilibrium on flat ground."""
    from cosim.verification.plant_3d_contact_checks import equilibrium
    p, eq = equilibrium("cassie", 0.0, 1.0)
    return p, eq.q.copy()


def _random_case(rng):
    h_init = rng.normal(scale=0.1, size=N_OUT)
    u = rng.uniform([-0.25, -0.5], [0.25, 0.5])
    k_x, k_y = rng.uniform(-0.2, 0.2, size=2)
    return h_init, u, k_x, k_y, rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)


def test_references_equal_the_initial_outputs_at_step_start_and_the_targets_at_step_end(cfg):
    rng = np.random.default_rng(1)
    T_s = cfg.alip.T_s
    for _ in range(20):
        h_init, u, k_x, k_y, dpsi, psi = _random_case(rng)
        t_after_blend = cfg.height_blend_s + 1.0
        h0, _ = references(cfg, 0.0, t_after_blend, h_init, u, k_x, k_y, dpsi, psi, 0.9)
        h1, _ = references(cfg, T_s, t_after_blend, h_init, u, k_x, k_y, dpsi, psi, 0.9)
        hc, _ = references(cfg, cfg.s_cl * T_s, t_after_blend, h_init, u, k_x, k_y, dpsi, psi, 0.9)
        u_world = rot_z(psi) @ [u[0], u[1], 0.0]  # u is in the heading frame, the slopes in world axes
        D = k_x * u_world[0] + k_y * u_world[1]
        np.testing.assert_allclose(h0[[2, 3, 5, 6, 7]], h_init[[2, 3, 5, 6, 7]], atol=1e-14)
        np.testing.assert_allclose(h1[[2, 3, 5, 6, 7]], [-dpsi / 2, dpsi / 2, u[0], u[1], D], atol=1e-14)
        assert abs(hc[7] - (D + cfg.z_cl)) < 1e-14  # the clearance point of the parabola
        for h in (h0, h1, hc):
            assert h[0] == 0.0 and h[1] == 0.0 and h[4] == cfg.alip.z_H
            assert abs(h[8] - math.atan(k_x * math.cos(psi) + k_y * math.sin(psi))) < 1e-15


def test_references_hold_their_end_values_after_the_step(cfg):
    rng = np.random.default_rng(2)
    h_init, u, k_x, k_y, dpsi, psi = _random_case(rng)
    h1, _ = references(cfg, cfg.alip.T_s, 5.0, h_init, u, k_x, k_y, dpsi, psi, 0.9)
    h2, dh2 = references(cfg, 1.2 * cfg.alip.T_s, 5.0, h_init, u, k_x, k_y, dpsi, psi, 0.9)
    np.testing.assert_array_equal(h1, h2)
    assert np.all(dh2 == 0.0)


def test_reference_rates_and_swing_accelerations_are_the_time_derivatives(cfg):
    """dh_d/dt against central differences of h_d; d^2 h_d/dt^2 of the swing rows 6-8 (cosine blends, parabola;
    the swing leg's inertial feedforward) against central differences of dh_d/dt, the other rows 0."""
    rng = np.random.default_rng(3)
    eps = 1e-7
    for _ in range(20):
        h_init, u, k_x, k_y, dpsi, psi = _random_case(rng)
        t_in = rng.uniform(0.01, 0.29)
        t = rng.uniform(0.0, cfg.height_blend_s * 0.95)
        _, dh, ddh = references(cfg, t_in, t, h_init, u, k_x, k_y, dpsi, psi, 0.9, accelerations=True)
        hp, dp = references(cfg, t_in + eps, t + eps, h_init, u, k_x, k_y, dpsi, psi, 0.9)
        hm, dm = references(cfg, t_in - eps, t - eps, h_init, u, k_x, k_y, dpsi, psi, 0.9)
        np.testing.assert_allclose(dh, (hp - hm) / (2 * eps), atol=2e-6)
        np.testing.assert_allclose(ddh[5:8], ((dp - dm) / (2 * eps))[5:8], rtol=1e-5, atol=1e-4)
        assert np.all(ddh[[0, 1, 2, 3, 4, 8]] == 0.0)


def test_swing_inertia_is_the_plant_joint_space_inertia_at_the_standing_pose(cfg, ctl, standing):
    """The data file's swing-leg inertia (hip pitch, knee, their coupling, hip roll) against the plant's mass
    matrix at the standing equilibrium, the knee column moving the tarsus by minus the knee; both legs, 1e-3."""
    p, q = standing
    M = p.mass_matrix(q)
    for sigma in (1, -1):
        S, _ = ctl._columns(sigma)
        Mss = S[:, 10:15].T @ M @ S[:, 10:15]  # swing hip roll, yaw, pitch, knee, toe
        np.testing.assert_allclose(cfg.swing_inertia, [Mss[2, 2], Mss[3, 3], Mss[2, 3], Mss[0, 0]], rtol=1e-3)


def test_height_blend_runs_from_the_initial_height_to_z_H_monotonically(cfg):
    z0 = 0.865
    ts = np.linspace(0.0, cfg.height_blend_s, 101)
    z = np.array([height_reference(cfg, t, z0)[0] for t in ts])
    assert abs(z[0] - z0) < 1e-15 and abs(z[-1] - cfg.alip.z_H) < 1e-15
    assert np.all(np.diff(z) <= 1e-15)  # z0 > z_H: the Bezier of [0, 1, 3, 6, 6, 6]/6 is monotone
    assert height_reference(cfg, 10.0, z0) == (cfg.alip.z_H, 0.0)


def test_generated_kinematics_match_the_plant(ctl, standing):
    p, q_eq = standing
    rng = np.random.default_rng(4)
    kin = ctl.kin
    worst = 0.0
    for _ in range(5):
        q = q_eq.copy()
        q[7:] += rng.normal(scale=0.1, size=q.size - 7)
        qt = rng.normal(size=4)
        q[:4] = qt / np.linalg.norm(qt)
        u = rng.normal(size=p.core.nu)
        for body, pt in kin.points.values():
            b = p.core.body_index(body)
            worst = max(worst, np.abs(kin.position(body, pt, q) - p.core.station_position(q, b, pt)).max(),
                        np.abs(kin.point_jacobian(body, pt, q) - np.array(p.core.station_jacobian(q, b, pt))).max())
        worst = max(worst, np.abs(kin.com(q) - p.com(q, u)).max(),
                    np.abs(kin.com_jacobian(q) @ u - p.com_velocity(q, u)).max(),
                    np.abs(kin.angular_momentum([0.1, -0.2, 0.05], q, u) -
                           p.angular_momentum([0.1, -0.2, 0.05], q, u)).max() / 10.0)
    assert worst < 1e-12


@pytest.mark.parametrize("sigma", [1, -1])
def test_output_jacobian_matches_finite_differences(ctl, standing, sigma):
    _, q = standing
    S, names = ctl._columns(sigma)
    k_x, k_y, psi = 0.05, -0.03, 0.1
    h, J = ctl.outputs(q, sigma, k_x, k_y, psi, S)
    _, Jp = ctl._pins(q, sigma, S)
    eps = 1e-6
    for k in range(S.shape[1]):
        dz = np.zeros(S.shape[1])
        dz[k] = eps
        hp, _ = ctl.outputs(ctl._apply(q, dz, names), sigma, k_x, k_y, psi)
        pp, _ = ctl._pins(ctl._apply(q, dz, names), sigma)
        dz[k] = -eps
        hm, _ = ctl.outputs(ctl._apply(q, dz, names), sigma, k_x, k_y, psi)
        pm, _ = ctl._pins(ctl._apply(q, dz, names), sigma)
        np.testing.assert_allclose(J[:, k], (hp - hm) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(Jp[:, k], (pp - pm) / (2 * eps), atol=1e-7)


def test_ik_reaches_reachable_targets_within_tolerance_and_keeps_the_stance_foot(ctl, standing):
    """Warm-started as in the controller (2 capped Newton steps per call), 5 calls reach a target 3-5 cm and
    20-30 mrad away."""
    _, q = standing
    h, _ = ctl.outputs(q, 1, 0.0, 0.0, 0.0)
    hd = h.copy()
    hd[[0, 1, 4, 5, 6, 7]] += [0.03, -0.02, -0.04, 0.05, -0.03, 0.05]
    q_d = None
    for _ in range(5):
        q_d, _, res = ctl.inverse_kinematics(q, q_d, hd, np.zeros(N_OUT), 1, 0.0, 0.0, 0.0)
    assert res < ctl.cfg.ik_tolerance
    h_d, _ = ctl.outputs(q_d, 1, 0.0, 0.0, 0.0)
    assert np.abs(h_d - hd).max() < ctl.cfg.ik_tolerance
    pins_meas, _ = ctl._pins(q, 1)
    pins_d, _ = ctl._pins(q_d, 1)
    assert np.abs(pins_d - pins_meas).max() < ctl.cfg.ik_tolerance
    assert q_d[ctl.iq["left-foot"]] == q[ctl.iq["left-foot"]]  # the stance toe is not an unknown


def test_ik_steps_are_capped(ctl, standing):
    _, q = standing
    h, _ = ctl.outputs(q, 1, 0.0, 0.0, 0.0)
    hd = h.copy()
    hd[7] += 0.5  # far out of reach: the steps must stop at the cap
    q_d, _, res = ctl.inverse_kinematics(q, None, hd, np.zeros(N_OUT), 1, 0.0, 0.0, 0.0)
    motors = [ctl.iq[n] for n in ctl.motor_joints]
    assert np.abs(q_d[motors] - q[motors]).max() <= ctl.cfg.ik_iterations * ctl.cfg.ik_step_cap + 1e-12
    assert res > ctl.cfg.ik_tolerance  # and the residual says so


def test_closed_chain_rule_is_within_4_mrad_at_the_standing_equilibrium(ctl, standing):
    """q_tarsus = -q_knee - springs + 13 deg against the exact closed chain of the plant's equilibrium."""
    _, q = standing
    err = [abs(ctl.enforce_chain(q)[ctl.iq[f"{leg}-tarsus"]] - q[ctl.iq[f"{leg}-tarsus"]]) for leg in ("left", "right")]
    assert max(err) < 4e-3


def test_ik_closed_chain_is_exact_at_the_measured_state(ctl, standing):
    """The IK anchors the closed chain at the measured tarsus (slope -1 in the knee): a measured state whose tarsus
    is off the public rule (here by 20 mrad, walking measured 17 on the stance leg) with its own outputs as
    targets is already a solution, so the IK returns it unchanged (the rule's absolute form would reset the
    tarsus and move the pelvis, knee and hip to compensate)."""
    p, q = standing
    q = q.copy()
    for leg in ("left", "right"):
        q[ctl.iq[f"{leg}-tarsus"]] += 0.02
    psi = ctl.heading(q)
    for sigma in (1, -1):
        h, _ = ctl.outputs(q, sigma, 0.0, 0.0, psi)
        q_d, _, res = ctl.inverse_kinematics(q, None, h, np.zeros(N_OUT), sigma, 0.0, 0.0, psi)
        assert res < 1e-10
        np.testing.assert_allclose(q_d, q, atol=1e-10)


def test_alip_state_at_rest_is_the_com_offset_with_zero_momentum(ctl, standing):
    p, q = standing
    x = ctl.alip_state(q, np.zeros(p.core.nu), 1, 0.0, 0.0)
    toe, heel = p.contact_position("left-toe", q), p.contact_position("left-heel", q)
    f = ctl.cfg.foot_point_fraction
    rel = rot_z(ctl.heading(q)).T @ (p.com(q, np.zeros(p.core.nu)) - (heel + f * (toe - heel) - [0.0, 0.0, 0.02]))
    np.testing.assert_allclose(x[:2], rel[:2], atol=1e-12)
    assert np.abs(x[2:]).max() < 1e-12


def test_foot_point_lies_under_the_foot_joint_axis(cfg, ctl, standing):
    """The law's foot point ('under_joint'): the point of the toe-heel line nearest the passive foot joint's
    axis, where a flat stance foot's ground force acts (the joint carries no torque). In the world at the
    standing pose: the line from the joint axis to the point is perpendicular to the toe-heel line and to the
    axis (both feet); Cassie's point is 0.375 of the line from the heel."""
    from models.kinematics import Kinematics
    from models.robot_file import read_robot_file

    p, q = standing
    k = Kinematics("cassie")
    data = read_robot_file("cassie")
    assert cfg.foot_point_fraction == pytest.approx(0.375, abs=1e-4)
    for sigma, leg in ((1, "left"), (-1, "right")):
        toe, heel = ctl.foot_points(sigma, q)
        point = ctl.foot_point(toe, heel)
        body = f"{leg}-foot"
        joint = np.array(k.function(f"j_{leg}", {"p": k.position(body, np.zeros(3))})(q=q)["p"]).ravel()
        R = np.array(k.function(f"R_{leg}", {"R": k.rotation(body)})(q=q)["R"])
        axis = R @ data.body(body).axis
        d = point - joint
        assert abs(d @ (toe - heel)) < 1e-12 and abs(d @ axis) < 1e-12
        assert np.linalg.norm(d) > 0.02  # the axis is above the line (0.037 m on Cassie): a real offset


def test_foot_point_midpoint_rule_and_bad_rule(tmp_path):
    from controllers.walking import DATA_DIR
    text = (DATA_DIR / "walking_cassie.toml").read_text()
    bad = tmp_path / "walking_cassie.toml"
    bad.write_text(text.replace('foot_point = "under_joint"', 'foot_point = "midpoint"'))
    assert load_walking_config("cassie", bad).foot_point_fraction == 0.5
    bad.write_text(text.replace('foot_point = "under_joint"', 'foot_point = "ankle"'))
    with pytest.raises(ParameterError, match=r"walking_cassie.toml: \[robot\] foot_point: expected"):
        load_walking_config("cassie", bad)


def test_step_ends_on_a_swing_touchdown_after_the_minimum_time_or_at_the_guard(cfg, standing):
    p, q = standing
    c = walking_controller("cassie")
    c.start(0.0, q, stance=1)
    u = np.zeros(p.core.nu)
    T = cfg.alip.T_s
    down = {n: True for n in p.contact_names}
    out = c.step(0.4 * T, q, u, down, np.zeros(2))  # swing foot still touching before step_time_min: no switch
    assert out.stance == 1 and not out.step_ended
    out = c.step(0.6 * T, q, u, down, np.zeros(2))
    assert out.stance == -1 and out.step_ended and not out.step_end_by_guard and out.t_in_step == 0.0
    air = {n: n.startswith("right") for n in p.contact_names}  # new swing foot (left) in the air
    out = c.step(0.6 * T + 1.2 * T, q, u, air, np.zeros(2))
    assert out.stance == -1 and not out.step_ended
    out = c.step(0.6 * T + cfg.step_time_max * T, q, u, air, np.zeros(2))
    assert out.stance == 1 and out.step_end_by_guard and c.guard_steps == 1 and c.steps == 2


def _yawed(q, psi):
    """``q`` with the pelvis quaternion turned by ``psi`` about the vertical."""
    q = q.copy()
    qt = q[0:4]
    w, x, y, z = math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)
    q[0:4] = [w * qt[0] - z * qt[3], w * qt[1] - z * qt[2], w * qt[2] + z * qt[1], w * qt[3] + z * qt[0]]
    return q


def _with_heading_feedback(gain=0.5, cap=0.15):
    """The law with the heading feedback on (the data file's default is off, docs/walking.md)."""
    from dataclasses import replace
    c = walking_controller("cassie")
    c.cfg = replace(c.cfg, heading_gain=gain, heading_correction_max=cap)
    return c


def test_step_turn_is_the_commanded_turn_plus_the_clipped_heading_feedback(standing):
    p, q = standing
    c = _with_heading_feedback()
    cfg = c.cfg
    c.start(0.0, q, stance=1)
    T, g, cmax = cfg.alip.T_s, cfg.heading_gain, cfg.heading_correction_max
    assert c.step_turn(q, 0.3) == pytest.approx(0.3 * T, abs=1e-12)  # on the desired heading: (3.23)'s turn
    for e in (0.05, -0.05, 1.0, -1.0):  # the pelvis behind/ahead of psi_des by e
        expected = 0.3 * T + min(max(g * e, -cmax), cmax)
        assert c.step_turn(_yawed(q, -e), 0.3) == pytest.approx(expected, abs=1e-9)


def test_desired_heading_advances_by_the_turn_rate_times_each_steps_duration(standing):
    p, q = standing
    c = _with_heading_feedback()
    cfg = c.cfg
    c.start(0.0, q, stance=1)
    down, u = {n: True for n in p.contact_names}, np.zeros(p.core.nu)
    c.step(0.0, q, u, down, np.zeros(2), turn_rate=0.4)
    assert c.dpsi == pytest.approx(0.4 * cfg.alip.T_s, abs=1e-12)
    t_end = 0.7 * cfg.alip.T_s  # a touchdown-ended step shorter than T_s
    out = c.step(t_end, q, u, down, np.zeros(2), turn_rate=0.4)
    assert out.step_ended
    assert c.psi_des == pytest.approx(c.heading(q) + 0.4 * t_end, abs=1e-12)
    # the heading did not move: the next step's turn adds the feedback on the lag 0.4 t_end
    assert c.dpsi == pytest.approx(0.4 * cfg.alip.T_s + cfg.heading_gain * 0.4 * t_end, abs=1e-12)
    # the hip yaw references of the new step end at -+ dpsi / 2
    hd, _ = references(cfg, cfg.alip.T_s, 5.0, c.h_init, np.zeros(2), 0.0, 0.0, c.dpsi, 0.0, 0.9)
    assert hd[2] == pytest.approx(-c.dpsi / 2) and hd[3] == pytest.approx(c.dpsi / 2)


def test_heading_frame_is_the_desired_heading_continuous_across_step_ends(standing):
    """Module docstring, "Heading frame": with heading_frame = "desired" the ALIP state is measured in the frame
    psi_des + turn_rate t_in, whatever the pelvis yaw; the frame's yaw at a step end equals the new step's."""
    from dataclasses import replace
    from controllers.walking import rot_z
    p, q = standing
    c = walking_controller("cassie")
    assert c.cfg.desired_heading_frame  # the data file's choice
    qy = _yawed(q, 0.2)  # the pelvis 0.2 rad off the desired heading (that of q at the start)
    down, u = {n: True for n in p.contact_names}, np.zeros(p.core.nu)
    c.start(0.0, q, stance=1)
    t = 0.1
    out = c.step(t, qy, u, down, np.zeros(2), turn_rate=0.4)
    psi = c.heading(q) + 0.4 * t
    assert c.frame_heading(qy, t, 0.4) == pytest.approx(psi, abs=1e-12)
    assert np.allclose(out.alip, c.alip_state(qy, u, 1, 0.0, 0.0, psi), atol=1e-12)
    assert not np.allclose(out.alip[:2], c.alip_state(qy, u, 1, 0.0, 0.0)[:2], atol=1e-3)  # not the pelvis frame
    t_end = 0.8 * c.cfg.alip.T_s
    before = c.frame_heading(qy, t_end, 0.4)
    assert c.step(t_end, qy, u, down, np.zeros(2), turn_rate=0.4).step_ended
    assert c.frame_heading(qy, 0.0, 0.4) == pytest.approx(before, abs=1e-12)
    c.cfg = replace(c.cfg, desired_heading_frame=False)  # the law before: the pelvis yaw
    assert c.frame_heading(qy, t, 0.4) == pytest.approx(c.heading(qy), abs=1e-12)


def test_stance_toe_gets_no_torque(ctl, standing):
    p, q = standing
    c = walking_controller("cassie")
    c.start(0.0, q, stance=-1)
    out = c.step(0.01, q, np.zeros(p.core.nu), {n: True for n in p.contact_names}, np.array([0.0, 0.3]))
    assert out.tau[c.motor_joints.index("right-foot")] == 0.0
    assert np.all(np.isfinite(out.tau))


def test_bad_configuration_names_the_file_and_the_key(tmp_path):
    """Every key goes through models.robot_file.Table: a bad, missing or unknown key names the file, table, key."""
    from controllers.walking import DATA_DIR
    text = (DATA_DIR / "walking_cassie.toml").read_text()
    bad = tmp_path / "walking_cassie.toml"
    cases = [("s_cl = 0.6666666666666666", "s_cl = 1.5", r"walking_cassie.toml: \[reference\]: key 's_cl': expected a phase"),
             ("z_cl = 0.15\n", "", r"\[reference\]: missing key 'z_cl'"),
             ('heading_frame = "desired"', 'heading_frame = "torso"',
              r"walking_cassie.toml: \[reference\]: key 'heading_frame': expected 'desired' or 'pelvis'"),
             ("knee = [500.0, 500.0, 15.0]", "knee = [500.0]", r"\[gains\]: key 'knee': expected \[kp swing, kp stance"),
             ("z_cl = 0.15\n", "z_cl = 0.15\nz_cl_typo = 1.0\n", r"\[reference\]: unknown key\(s\) \['z_cl_typo'\]"),
             ('method = "pinned_newton"', 'method = "jacobian"', r"\[ik\]: key 'method': expected 'pinned_newton' or"),
             ("\n[fall]\n", "\n[falls]\n", r"unknown table\(s\) \['falls'\]")]
    for old, new, message in cases:
        assert old in text
        bad.write_text(text.replace(old, new, 1))
        with pytest.raises(RobotFileError, match=message):
            load_walking_config("cassie", bad)