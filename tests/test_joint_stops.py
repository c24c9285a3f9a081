"""Joint stops (robot file [options] joint_stop_stiffness / joint_stop_damping at every joint_range): a
one-sided spring-damper -k (q - bound) - c qdot outside the range that never pulls the joint outward."""
import textwrap

import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from plant.robot import RobotFileError, load_robot, write_flat_spec  # noqa: E402

K, C = 200.0, 5.0


def _pendulum(tmp_path, options=f"joint_stop_stiffness = {K}\njoint_stop_damping = {C}\n", gravity=0.0):
    """A fixed-base arm on a hinge with range [-0.5, 0.5] rad and a gear-1 actuator, no gravity by default."""
    f = tmp_path / "arm.toml"
    f.write_text(textwrap.dedent(f"""\
        [meta]
        name = "arm"
        kind = "planar"
        gravity = {gravity}
        coordinates = ["hinge"]
        [base]
        body = "base"
        type = "fixed"
        [options]
        """) + options + textwrap.dedent("""\
        [[body]]
        name = "base"
        parent = "world"
        mass = 1.0
        inertia_yy = 0.1
        [[body]]
        name = "arm"
        parent = "base"
        joint = "hinge"
        joint_range = [-0.5, 0.5]
        mass = 1.0
        com = [0.5, 0.0, 0.0]
        inertia_yy = 0.02
        [[actuator]]
        joint = "hinge"
        """))
    return f


def test_stop_holds_a_constant_torque_at_the_deflection_tau_over_k(tmp_path):
    """10 N m pushes the arm into its upper stop: at rest q = 0.5 + 10 / k within 1e-9 rad (after 5 s)."""
    p = plant.Plant(str(_pendulum(tmp_path)))
    p.set_state([0.0], [0.0])
    p.set_torques([10.0])
    p.advance(5.0)
    assert abs(p.q[0] - (0.5 + 10.0 / K)) < 1e-9
    assert abs(p.u[0]) < 1e-9


def test_inside_the_range_the_stop_does_nothing(tmp_path):
    """Free swing inside the range: identical accelerations with and without stops."""
    with_stops = plant.Plant(str(_pendulum(tmp_path)))
    without = plant.Plant(load_robot(str(_pendulum(tmp_path)), joint_stops=False))
    for q, u in ((0.0, 1.0), (0.49, -3.0), (-0.3, 2.0)):
        for p in (with_stops, without):
            p.set_state([q], [u])
            p.set_torques([1.5])
        assert with_stops.accelerations()[0] == without.accelerations()[0]


def test_stop_never_pulls_the_joint_outward(tmp_path):
    """Past the upper bound and leaving it fast (u < 0): -k x - c u > 0 would pull outward; the stop gives 0, so
    the acceleration is that of the free arm (no torque, no gravity: 0)."""
    p = plant.Plant(str(_pendulum(tmp_path)))
    x = 0.01
    u = -(K * x) / C * 3.0  # |c u| = 3 k x: the unclipped law would pull with 2 k x
    p.set_state([0.5 + x], [u])
    p.set_torques([0.0])
    assert p.accelerations()[0] == 0.0
    p.set_state([0.5 + x], [0.0])  # at rest past the bound: pushed back with k x
    I = 0.02 + 1.0 * 0.5 ** 2
    assert abs(p.accelerations()[0] + K * x / I) < 1e-9 * K * x / I


def test_rebound_from_the_stop_loses_energy(tmp_path):
    """The arm swung into the stop at 2 rad/s comes back out slower (the damper dissipates)."""
    p = plant.Plant(str(_pendulum(tmp_path)))
    p.set_state([0.4], [2.0])
    p.set_torques([0.0])
    p.advance(0.5)
    assert p.q[0] < 0.5 and p.u[0] < 0
    assert 0 < -p.u[0] < 2.0


def test_stop_options_are_checked_and_carried_by_the_flat_spec(tmp_path):
    with pytest.raises(RobotFileError, match="joint_stop_stiffness"):
        load_robot(str(_pendulum(tmp_path, options="joint_stop_stiffness = -1.0\n")))
    with pytest.raises(RobotFileError, match="joint_stops requested"):
        load_robot(str(_pendulum(tmp_path, options="")), joint_stops=True)
    out = tmp_path / "arm.spec"
    write_flat_spec(out, str(_pendulum(tmp_path)))
    robot_line = next(line for line in out.read_text().splitlines() if line.startswith("robot "))
    assert robot_line.split()[-2:] == [repr(K), repr(C)]


def test_robot_files_choose_the_stops():
    """Digit: on; Cassie: off by default (its reference pose is outside the foot ranges), on when asked; RABBIT:
    none (no ranges, no stiffness)."""
    spec = load_robot("digit")
    assert spec.joint_stop_stiffness > 0 and spec.joint_stop_damping > 0
    assert load_robot("cassie").joint_stop_stiffness == 0
    assert load_robot("cassie", joint_stops=True).joint_stop_stiffness == 2000.0
    assert load_robot("digit", joint_stops=False).joint_stop_stiffness == 0
    assert load_robot("rabbit").joint_stop_stiffness == 0


def test_cassie_stands_with_stops_on():
    """The standing equilibrium is inside every range: with stops on, the plant's accelerations there are those
    without (identical)."""
    from cosim.verification.plant_3d_contact_checks import equilibrium
    p0, eq = equilibrium("cassie")
    p1 = plant.Plant(load_robot("cassie", joint_stops=True))
    for p in (p0, p1):
        p.set_torques(eq.tau)
        p.set_state(eq.q, np.zeros(p.nu), modes={c: "stick" for c in p.contact_names})
    np.testing.assert_array_equal(p0.accelerations(), p1.accelerations())
