"""The generated MJCF: written to a file and compiled by MuJoCo, it carries every number of the robot file."""
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from models import mjcf  # noqa: E402

ROBOTS = ("cassie", "digit", "digit_no_rods")


def _jid(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)


@pytest.mark.parametrize("robot", ROBOTS)
def test_mjcf_file_round_trip_keeps_every_number(tmp_path, robot):
    data = mjcf.load_robot_data(robot)
    path = mjcf.write_mjcf(data, tmp_path / f"{robot}.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nbody == len(data.bodies) + 1 and m.nu == len(data.actuators)
    # exact: the MJCF holds repr() of every float, and MuJoCo keeps body masses, positions and CoMs as given
    for b in data.bodies:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b.name)
        assert m.body_mass[i] == b.mass
        np.testing.assert_array_equal(m.body_ipos[i], b.com)
        if b.parent != "world":
            np.testing.assert_array_equal(m.body_pos[i], b.origin)
            # MuJoCo normalises the quaternion as the reader does; 1e-15: one rounding of the division
            np.testing.assert_allclose(m.body_quat[i], b.quat, rtol=0, atol=1e-15)
    acts = {a.joint: a for a in data.actuators}
    springs = {s.joint: s for s in data.springs}
    for b in data.joints:
        j = _jid(m, b.joint)
        dof = m.jnt_dofadr[j]
        if b.joint_type == "revolute":
            np.testing.assert_allclose(m.jnt_axis[j], b.axis, rtol=0, atol=1e-15)
            if b.range is not None:
                assert m.jnt_limited[j] and tuple(m.jnt_range[j]) == b.range
            else:
                assert not m.jnt_limited[j]
        damping = b.damping + (springs[b.joint].damping if b.joint in springs else 0.0)
        assert m.dof_damping[dof] == damping
        assert m.dof_frictionloss[dof] == b.frictionloss
        assert m.jnt_stiffness[j] == (springs[b.joint].stiffness if b.joint in springs else 0.0)
        assert m.dof_armature[dof] == (acts[b.joint].armature if b.joint in acts else 0.0)
    for k, a in enumerate(data.actuators):
        assert m.actuator_trnid[k, 0] == _jid(m, a.joint) and m.actuator_gear[k, 0] == 1.0
        assert tuple(m.actuator_ctrlrange[k]) == (-a.torque_limit, a.torque_limit)
    assert m.neq == len(data.loops)
    assert m.ngeom == len(data.contacts) + 1  # contact spheres and the floor


@pytest.mark.parametrize("robot", ROBOTS)
def test_open_chain_without_armature_has_no_equalities_and_no_rotor_inertia(robot):
    m, data = mjcf.load_mujoco(robot, loops=False, armature=False, contacts=False)
    assert m.neq == 0 and m.ntendon == 0 and m.ngeom == 0
    assert not m.dof_armature.any()
    m_full, _ = mjcf.load_mujoco(robot)
    assert m_full.dof_armature.any()
    # same tree either way
    np.testing.assert_array_equal(m.body_mass, m_full.body_mass)


@pytest.mark.parametrize("robot, tol", [("cassie", 1e-6), ("digit", 1e-6), ("digit_no_rods", 1e-9)])
def test_mujoco_loops_close_at_the_reference_keyframe(robot, tol):
    # tol: the derived loop points have 6 significant digits (cassie, digit); the distance loops were computed
    # from the file's own frames (digit_no_rods), so they close to the 9 digits they are written with
    m, data = mjcf.load_mujoco(robot, contacts=False)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    assert d.ne == sum(3 if lp.kind == "point" else 1 for lp in data.loops)
    assert np.abs(d.efc_pos[:d.ne]).max() < tol


def test_loops_are_not_satisfied_away_from_the_reference_pose():
    # guards the check above against a vacuous constraint: bend Cassie's knee by 0.2 rad
    m, data = mjcf.load_mujoco("cassie", contacts=False)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[m.jnt_qposadr[_jid(m, "left-knee")]] += 0.2
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos[:d.ne]).max() > 1e-2
    res = mjcf.loop_closure_residuals(data, mjcf.forward_kinematics(data, joints={"left-knee": -0.785398 + 0.2}))
    assert res["left-achilles-rod"] > 1e-2 and res["right-achilles-rod"] < 1e-6


@pytest.mark.parametrize("robot", ["cassie", "digit"])
def test_standing_pose_closes_loops_and_flattens_the_feet(robot):
    from controllers.standing_pd import STANDING

    cfg = STANDING[robot]
    data = mjcf.load_robot_data(robot)
    qj, qb, base, res = mjcf.standing_pose(data, cfg["fixed"], cfg["solve"], cfg["feet"], cfg["mirror"],
                                           guess=cfg["guess"])
    assert res < 1e-10  # m: loop and flat-foot residuals at the solution
    poses = mjcf.forward_kinematics(data, base, [1, 0, 0, 0], qj, qb)
    assert max(mjcf.loop_closure_residuals(data, poses).values()) < 1e-10
    bottoms = [(poses[c.body][1] + poses[c.body][0] @ c.pos)[2] - c.radius for c in data.contacts]
    assert min(bottoms) == pytest.approx(0.0, abs=1e-12) and max(bottoms) < 1e-10
    com = mjcf.body_com(data, poses)
    feet_x = [(poses[c.body][1] + poses[c.body][0] @ c.pos)[0] for c in data.contacts]
    assert com[0] == pytest.approx(np.mean(feet_x), abs=1e-10)


@pytest.mark.parametrize("robot", ["cassie", "digit"])
def test_robot_stands_one_second_in_mujoco_under_pd(robot):
    from cosim.benchmarks.robots_bench import standing_sim

    sim = standing_sim(robot)
    h0 = sim.base_height()
    sim.run(2000)  # 1 s at 0.5 ms
    d, m = sim.data, sim.model
    # still up: base within 7 cm of its start height (the leaf springs settle by ~4 cm and bounce once), tilted
    # less than 0.1 rad (measured at most 0.04 rad), and each foot still touching the floor
    assert abs(sim.base_height() - h0) < 0.07
    w, x, y, z = d.qpos[3:7]
    assert 2 * np.arcsin(np.hypot(x, y)) < 0.1
    touching = {m.body(m.geom_bodyid[d.contact[k].geom2]).name for k in range(d.ncon)}
    touching |= {m.body(m.geom_bodyid[d.contact[k].geom1]).name for k in range(d.ncon)}
    feet = {c.body for c in sim.robot.contacts}
    assert feet <= touching, f"feet {sorted(feet - touching)} are off the ground"
