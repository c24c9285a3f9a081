"""The 3D plant (Cassie, Digit): loader keys, frame conventions, ball joints, saturation, armature, radius,
distance loops. The MuJoCo cross-checks are the verification checks plant.*.dynamics_vs_mujoco etc."""
import math

import numpy as np
import pytest

plant = pytest.importorskip("plant")
from models import mjcf  # noqa: E402
from plant import robot  # noqa: E402

SIZES = {"cassie": (35, 32, 4), "digit": (61, 54, 6), "digit_no_rods": (31, 30, 2)}


@pytest.mark.parametrize("name", sorted(SIZES))
def test_robot_files_load_with_their_coordinates(name):
    p = plant.Plant(name)
    nq, nu, nloops = SIZES[name]
    assert (p.nq, p.core.nu, len(p.spec.loops)) == (nq, nu, nloops)
    data = mjcf.load_robot_data(name)
    assert list(p.core.coordinate_names) == list(data.coordinates)
    assert p.total_mass == pytest.approx(data.total_mass, abs=1e-12)


def _toy(tmp_path, body_extra="", extra=""):
    f = tmp_path / "toy.toml"
    f.write_text('[meta]\nname = "toy"\nkind = "3d"\n[base]\nbody = "a"\ntype = "fixed"\n'
                 '[[body]]\nname = "a"\nparent = "world"\nmass = 1.0\ninertia = [0.1, 0.1, 0.1]\n'
                 '[[body]]\nname = "b"\nparent = "a"\njoint = "j"\njoint_origin = [0.1, 0.2, 0.3]\n'
                 'mass = 2.0\ncom = [0.1, 0.0, 0.0]\ninertia = [0.01, 0.02, 0.03]\n' + body_extra + extra)
    return f


def test_joint_quaternion_and_child_frame_axis(tmp_path):
    quat = np.array([0.9, 0.1, -0.3, 0.2])
    quat /= np.linalg.norm(quat)
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    f = _toy(tmp_path, f"joint_quat_wxyz = {[float(x) for x in quat]}\njoint_axis = {[float(x) for x in axis]}\n")
    p = plant.Plant(f)
    q = 0.7
    R, o, _, _ = p.core.body_frames(np.array([q]), np.zeros(1))[1]
    expected = mjcf.quat_to_matrix(quat) @ mjcf.axis_angle_matrix(axis, q)
    assert np.abs(R - expected).max() < 1e-14
    assert np.abs(o - [0.1, 0.2, 0.3]).max() < 1e-15
    # the child-frame axis is the rotation axis: a point on it through the joint origin does not move
    w = p.core.body_frames(np.array([q]), np.ones(1))[1][2]
    assert np.abs(w - R @ axis).max() < 1e-14


def test_rabbit_convention_unchanged_without_quaternion(tmp_path):
    f = _toy(tmp_path, "joint_axis = [0.0, 1.0, 0.0]\n")
    R = plant.Plant(f).core.body_frames(np.array([0.4]), np.zeros(1))[1][0]
    assert np.abs(R - mjcf.axis_angle_matrix(np.array([0.0, 1.0, 0.0]), 0.4)).max() < 1e-15


def test_ball_joint_quaternion_coordinates_and_damping(tmp_path):
    f = _toy(tmp_path, 'joint_type = "ball"\njoint_damping = 0.5\njoint_quat_wxyz = [0.0, 1.0, 0.0, 0.0]\n')
    p = plant.Plant(f)
    assert list(p.core.coordinate_names) == ["j:qw", "j:qx", "j:qy", "j:qz"]
    assert list(p.core.speed_names) == ["j:wx", "j:wy", "j:wz"]
    qb = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])
    R = p.core.body_frames(qb, np.zeros(3))[1][0]
    assert np.abs(R - mjcf.quat_to_matrix([0.0, 1.0, 0.0, 0.0]) @ mjcf.quat_to_matrix(qb)).max() < 1e-14
    # damping -c omega: with gravity balanced out (a fixed base, no external torque) the damping power is -c |w|^2
    p.set_state(qb, np.array([0.2, -0.1, 0.4]))
    f_damp = p.core.dynamics()["udot"]
    M = p.core.mass_matrix(qb)
    h = p.core.bias(qb, np.array([0.2, -0.1, 0.4]))
    tau = M @ f_damp + h  # generalised force other than gravity/bias = damping
    assert np.abs(tau - (-0.5 * np.array([0.2, -0.1, 0.4]))).max() < 1e-12


def _rod(tmp_path, rod_spin_damping: bool, extra=""):
    """A rod of length 0.4 m on a ball joint of a fixed base, its far end closed on the base by a point loop: it can
    only spin about its own axis (body x). Inertia axisymmetric about that axis, CoM on it."""
    f = tmp_path / "rod.toml"
    f.write_text('[meta]\nname = "rod"\nkind = "3d"\n[base]\nbody = "a"\ntype = "fixed"\n'
                 '[[body]]\nname = "a"\nparent = "world"\nmass = 1.0\ninertia = [0.1, 0.1, 0.1]\n'
                 '[[body]]\nname = "rod"\nparent = "a"\njoint = "j"\njoint_type = "ball"\n'
                 'joint_origin = [0.1, 0.2, 0.3]\njoint_quat_wxyz = [0.8, 0.0, 0.6, 0.0]\njoint_damping = 0.01\n'
                 f'rod_spin_damping = {str(rod_spin_damping).lower()}\n'
                 'mass = 0.1\ncom = [0.2, 0.0, 0.0]\ninertia = [2e-6, 1e-3, 1e-3]\n'
                 '[[loop]]\nname = "tip"\nbody_a = "rod"\npoint_a = [0.4, 0.0, 0.0]\nbody_b = "a"\n'
                 f'point_b = [{0.1 + 0.4 * 0.28}, 0.2, {0.3 - 0.4 * 0.96}]\n' + extra)
    return f


def test_rod_joint_damping_leaves_the_spin_about_the_rod_axis_undamped():
    """rod_spin_damping = false on Cassie's achilles rods: the generalised damping force of a rod's ball joint is
    -c (w - (e.w) e), e the rod axis (ball centre to loop point) in the joint's F frame; every other joint's force
    is unchanged."""
    rod_names = ("left-achilles-rod", "right-achilles-rod")
    spec = robot.load_robot("cassie")
    # the file's choice since issue 17 (docs/plant.md, "Rod spin"): the two achilles rods only
    assert [b.name for b in spec.bodies if not b.rod_spin_damping] == list(rod_names)
    rods = [b for b in spec.bodies if b.name in rod_names]
    p = plant.Plant(spec)
    damped_spec = robot.load_robot("cassie")
    for b in damped_spec.bodies:
        b.rod_spin_damping = True
    damped = plant.Plant(damped_spec)
    names = list(p.core.coordinate_names)
    snames = list(p.core.speed_names)
    rng = np.random.default_rng(17)
    for _ in range(5):
        q = p.q.copy()
        q += 0.2 * rng.normal(size=q.size)
        for i, n in enumerate(names):
            if n == "qw" or n.endswith(":qw"):
                q[i:i + 4] /= np.linalg.norm(q[i:i + 4])
        u = rng.normal(size=p.core.nu)
        f, f_all = p.core.spring_force(q, u), damped.core.spring_force(q, u)
        expected = f_all.copy()
        for b in rods:
            lp = next(lp for lp in spec.loops if b.name in (lp.body_a, lp.body_b))
            point = np.array(lp.point_a if lp.body_a == b.name else lp.point_b)
            i, k = names.index(f"{b.joint}:qw"), snames.index(f"{b.joint}:wx")
            e = mjcf.quat_to_matrix(q[i:i + 4]) @ (point / np.linalg.norm(point))  # R_FM: the ball quaternion
            expected[k:k + 3] += b.damping * (e @ u[k:k + 3]) * e
            assert abs(e @ f[k:k + 3]) < 1e-15
        assert np.abs(f - expected).max() < 1e-15


@pytest.mark.parametrize("rod_spin_damping", [False, True])
def test_rod_spin_keeps_its_rate_only_without_spin_damping(tmp_path, rod_spin_damping):
    """A pinned rod spinning about its axis at 3 rad/s: undamped (rod_spin_damping = false) its rate stays, damped
    it decays as exp(-c t / I_axis) (c = 0.01 N m s/rad, I = 2e-6 kg m^2, 0.4 ms)."""
    p = plant.Plant(_rod(tmp_path, rod_spin_damping), rtol=1e-10, atol=1e-12)
    e = np.array([1.0, 0.0, 0.0])  # the rod axis in F at q = identity (F = the rod's q = 0 frame)
    p.set_state(np.array([1.0, 0.0, 0.0, 0.0]), 3.0 * e)
    p.advance(1e-3)
    spin = float(p.u @ (mjcf.quat_to_matrix(p.q) @ e))
    assert np.abs(p.u - spin * (mjcf.quat_to_matrix(p.q) @ e)).max() < 1e-9  # a pure spin stays a pure spin
    if rod_spin_damping:
        assert spin == pytest.approx(3.0 * math.exp(-0.01 * 1e-3 / 2e-6), rel=1e-5)
    else:
        assert spin == pytest.approx(3.0, rel=1e-9)


def test_loader_rejects_rod_spin_damping_off_a_two_ball_rod(tmp_path):
    with pytest.raises(plant.RobotFileError, match=r"key 'rod_spin_damping': expected true \(the default\) on a "
                                                  r"joint that is not a ball joint"):
        plant.load_robot(_toy(tmp_path, "rod_spin_damping = false\n"))
    with pytest.raises(plant.RobotFileError, match=r"'rod'\): key 'rod_spin_damping': expected a two-ball rod "
                                                  r"\(exactly one point loop on it\), got loops \[\]"):
        text = _rod(tmp_path, False).read_text()
        (tmp_path / "r.toml").write_text(text[:text.index("[[loop]]")])
        plant.load_robot(tmp_path / "r.toml")
    with pytest.raises(plant.RobotFileError, match=r"two-ball rod \(no contacts\), got \['c'\]"):
        plant.load_robot(_rod(tmp_path, False, '[[contact]]\nname = "c"\nbody = "rod"\n'))
    text = _rod(tmp_path, False).read_text()
    (tmp_path / "off.toml").write_text(text.replace("com = [0.2, 0.0, 0.0]", "com = [0.2, 1e-6, 0.0]"))
    with pytest.raises(plant.RobotFileError, match=r"'rod'\): key 'rod_spin_damping': expected a two-ball rod \(its "
                                                  r"CoM on the line from the ball centre to the loop point within "
                                                  r"1e-09 m\), got 1e-06 m off it"):
        plant.load_robot(tmp_path / "off.toml")
    spec = robot.load_robot(_rod(tmp_path, False))  # the C++ model checks the spec again (an edited spec)
    spec.loops = []
    with pytest.raises(ValueError, match=r"rod_spin_damping = false needs a two-ball rod \(exactly one loop on it"):
        plant.Plant(spec)


def test_loader_rejects_bad_new_keys(tmp_path):
    with pytest.raises(plant.RobotFileError, match="joint_quat_wxyz.*unit quaternion"):
        plant.load_robot(_toy(tmp_path, "joint_quat_wxyz = [1.0, 0.1, 0.0, 0.0]\n"))
    with pytest.raises(plant.RobotFileError, match="joint_range.*no range on a ball"):
        plant.load_robot(_toy(tmp_path, 'joint_type = "ball"\njoint_range = [-1.0, 1.0]\n'))
    with pytest.raises(plant.RobotFileError, match="joint_range.*lower < upper"):
        plant.load_robot(_toy(tmp_path, "joint_range = [1.0, -1.0]\n"))
    with pytest.raises(plant.RobotFileError, match="never both"):
        plant.load_robot(_toy(tmp_path, "joint_damping = 1.0\n", '[[spring]]\njoint = "j"\nstiffness = 1.0\n'))
    loop = '[[loop]]\nname = "l"\nbody_a = "b"\nbody_b = "b"\npoint_b = [0.0, 0.0, 1.0]\n'
    with pytest.raises(plant.RobotFileError, match=r"length.*a length for kind = 'distance' and none for kind = "
                                                  r"'point'"):
        plant.load_robot(_toy(tmp_path, "", loop + "length = 1.0\n"))
    with pytest.raises(plant.RobotFileError, match=r"length.*a length for kind = 'distance' and none for kind = "
                                                  r"'point'"):
        plant.load_robot(_toy(tmp_path, "", loop + 'kind = "distance"\n'))
    with pytest.raises(plant.RobotFileError, match="torque_limit"):
        plant.load_robot(_toy(tmp_path, "", '[[actuator]]\njoint = "j"\ntorque_limit = -1.0\n'))


def test_torque_limit_saturates_the_input(tmp_path):
    f = _toy(tmp_path, "joint_axis = [0.0, 0.0, 1.0]\n", '[[actuator]]\njoint = "j"\ntorque_limit = 3.0\n')
    p = plant.Plant(f)
    p.set_state(np.zeros(1), np.zeros(1))
    acc = {}
    for t in (3.0, 50.0, -50.0):
        p.set_torques([t])
        acc[t] = p.core.dynamics()["udot"][0]
    assert acc[50.0] == acc[3.0] != 0 and acc[-50.0] == -acc[3.0]


def test_reflected_inertia_is_the_armature_on_the_diagonal():
    spec = robot.load_robot("cassie")
    p1, p0 = plant.Plant("cassie", reflected_inertia=True), plant.Plant("cassie", reflected_inertia=False)
    rng = np.random.default_rng(1)
    q = np.asarray(p1.core.q) + rng.normal(scale=0.2, size=p1.nq)
    D = p1.core.mass_matrix(q) - p0.core.mass_matrix(q)
    arm = np.zeros(p1.core.nu)
    for a in spec.actuators:
        arm[list(p1.core.speed_names).index(a.joint)] = a.rotor_inertia * a.gear_ratio ** 2
    assert np.abs(D - np.diag(arm)).max() < 1e-15
    assert arm.max() == pytest.approx(0.09344, rel=1e-12)  # the MJCF armature of the knee


def test_contact_radius_offsets_the_gap():
    p = plant.Plant("cassie")
    q = np.asarray(p.core.q)
    d = p.core.dynamics()
    for k, c in enumerate(p.spec.contacts):
        z = p.core.station_position(q, p.core.body_index(c.body), np.array(c.pos))[2]
        assert d["gap"][k] == pytest.approx(z - 0.02, abs=1e-14)


def test_distance_loop_holds_its_length():
    from cosim.verification.plant_3d_checks import _loop_errors, _pd_motion, _settled
    p, q0, gap0 = _settled("digit_no_rods", rtol=1e-10, atol=1e-12)
    assert gap0 < 1e-6
    p.reset_constraint_drift()
    _pd_motion(p, q0, 0.3, 0.01)
    assert p.max_constraint_drift < 1e-9
    assert max(_loop_errors(p, np.asarray(p.core.q))) < 1e-9


def test_shortened_loop_drift_check_fails_without_constraint_stabilisation():
    """The 1 s default of plant.cassie.loop_closure_drift still sees a broken stabilisation: with Baumgarte off
    the loop-closure error exceeds 100 times the check's 1e-9 m (measured 4.6e-7 m)."""
    from cosim.verification import all_checks
    from cosim.verification.plant_3d_checks import loop_drift

    tolerance = next(c.tolerance for c in all_checks() if c.name == "plant.cassie.loop_closure_drift")
    broken, _ = loop_drift("cassie", baumgarte_omega=0.0)
    assert broken > 100 * tolerance, broken


def _random_configurations(p, rng, n):
    """n configurations about the default one (every coordinate perturbed by N(0, 0.3), quaternions normalised)."""
    names = p.core.coordinate_names
    out = []
    for _ in range(n):
        q = np.array(p.q, dtype=float) + rng.normal(0.0, 0.3, len(names))
        for i, name in enumerate(names):
            if name == "qw" or name.endswith(":qw"):
                q[i:i + 4] /= np.linalg.norm(q[i:i + 4])
        out.append(q)
    return out


@pytest.mark.parametrize("robot", ["rabbit", "cassie", "digit", "digit_no_rods"])
def test_tree_factored_mass_matrix_equals_simbody_calc_m(robot):
    """The solve's composite-rigid-body mass matrix, factorised along the tree (D = L^T L), reproduces Simbody's
    calcM (plus the reflected rotor inertia) at random configurations."""
    p = plant.Plant(robot)
    for q in _random_configurations(p, np.random.default_rng(1), 10):
        M = p.core.mass_matrix(q)
        assert np.abs(p.core.factored_mass_matrix(q) - M).max() <= 1e-13 * np.abs(M).max()


@pytest.mark.parametrize("robot", ["rabbit", "cassie", "digit"])
def test_hinge_column_station_jacobians_equal_simbody_station_jacobians(robot):
    """The solve's station Jacobians (built from Simbody's hinge columns) equal calcStationJacobian for every
    contact point and loop point at random configurations."""
    p = plant.Plant(robot)
    pts = [(c.body, c.pos) for c in p.spec.contacts]
    pts += [(l.body_a, l.point_a) for l in p.spec.loops] + [(l.body_b, l.point_b) for l in p.spec.loops]
    bodies = [p.core.body_index(b) for b, _ in pts]
    points = [np.array(x, dtype=float) for _, x in pts]
    for q in _random_configurations(p, np.random.default_rng(2), 10):
        J = p.core.stations_jacobian(q, bodies, points)
        ref = np.vstack([p.core.station_jacobian(q, b, x) for b, x in zip(bodies, points)])
        assert np.abs(J - ref).max() <= 1e-13 * max(1.0, np.abs(ref).max())


_REPRODUCIBLE_RUN = """
import hashlib, numpy as np, plant
from cosim.benchmarks.plant_3d_bench import _standing_plant
p = _standing_plant("cassie")  # every point in stick at the reference pose, zero torques: it sags and rocks
for k in range(20):
    p.set_torques(np.full(len(p.actuated_joints), 5.0 * np.sin(k)))
    p.advance(p.t + 1e-3)
print(hashlib.sha256(np.asarray(p.core.serialize()).tobytes()).hexdigest(), len(p.core.event_log))
"""


def test_cassie_run_gives_the_same_bits_in_a_new_process():
    """The plant is deterministic: 20 ms of Cassie under changing torques (restarts, memo of solves, events) end
    in the same complete hybrid state, bit for bit, in two fresh processes."""
    import subprocess
    import sys
    runs = [subprocess.run([sys.executable, "-c", _REPRODUCIBLE_RUN], capture_output=True, text=True, check=True).stdout
            for _ in range(2)]
    assert runs[0] == runs[1] and len(runs[0].split()[0]) == 64
