"""The Cassie and Digit robot files: contents that the issue pins, and bad files rejected by file and key."""
import math
import re

import numpy as np
import pytest

from models import mjcf
from models.mjcf import RobotDataError, load_robot_data


@pytest.fixture(scope="module")
def cassie():
    return load_robot_data("cassie")


@pytest.fixture(scope="module")
def digit():
    return load_robot_data("digit")


@pytest.fixture(scope="module")
def digit_no_rods():
    return load_robot_data("digit_no_rods")


def test_total_masses_are_the_source_sums(cassie, digit, digit_no_rods):
    # atol 1e-9 kg: a sum of ~40 six-digit masses in float64
    assert cassie.total_mass == pytest.approx(33.312, abs=1e-9)
    assert digit.total_mass == pytest.approx(47.925414, abs=1e-9)
    assert digit_no_rods.total_mass == pytest.approx(46.209874, abs=1e-9)
    # the thesis' Digit mass (Table 4.1) is within 0.6 g of the model without the loop-chain bodies
    assert abs(digit_no_rods.total_mass - 46.2104) < 6e-4


def test_cassie_has_the_issue_structure(cassie):
    one_dof = {b.joint for b in cassie.joints if b.joint_type == "revolute"}
    for side in ("left", "right"):
        for j in ("hip-roll", "hip-yaw", "hip-pitch", "knee", "shin", "tarsus", "heel-spring", "foot"):
            assert f"{side}-{j}" in one_dof
        assert cassie.body_of_joint(f"{side}-achilles-rod").joint_type == "ball"
    assert len(cassie.actuators) == 10 and len(cassie.loops) == 4 and len(cassie.contacts) == 4
    assert {s.joint for s in cassie.springs} == {f"{s}-{j}" for s in ("left", "right") for j in ("shin", "heel-spring")}
    # armature on the actuated joints = rotor inertia * gear^2 = the MJCF values (exact decimals)
    arm = {a.joint.split("-", 1)[1]: a.armature for a in cassie.actuators}
    assert arm == pytest.approx({"hip-roll": 0.038125, "hip-yaw": 0.038125, "hip-pitch": 0.09344,
                                 "knee": 0.09344, "foot": 0.01225}, abs=1e-15)
    lim = {a.joint: a.torque_limit for a in cassie.actuators}
    assert lim["left-hip-roll"] == 112.5 and lim["right-knee"] == pytest.approx(195.2, abs=1e-12)
    assert lim["left-foot"] == 45.0
    assert all(b.range is not None for b in cassie.joints if b.joint in lim)


def test_digit_has_the_issue_structure(digit, digit_no_rods):
    n_dof = sum({"revolute": 1, "ball": 3}[b.joint_type] for b in digit.joints)
    assert 6 + n_dof == 54 and len(digit.loops) == 6 and len(digit.actuators) == 20
    assert sum(c.body.endswith("toe-roll") for c in digit.contacts) == 8
    assert 6 + len(digit_no_rods.joints) == 30  # the thesis' 30-DoF Digit
    assert len(digit_no_rods.actuators) == 20
    gone = {b.name for b in digit.bodies} - {b.name for b in digit_no_rods.bodies}
    assert len(gone) == 12
    assert all(re.search(r"-(achilles-rod|heel-spring|toe-[ab](-rod)?)$", n) for n in gone)
    # the bodies kept are identical in both files
    for b in digit_no_rods.bodies:
        a = digit.body(b.name)
        assert (a.mass, a.parent, a.joint_type) == (b.mass, b.parent, b.joint_type)
        np.testing.assert_array_equal(a.inertia, b.inertia)


def test_digit_no_rods_achilles_length_is_the_rod_length(digit, digit_no_rods):
    # the MuJoCo-derived far end of the achilles rod is 0.501194 m from its ball centre
    rod_end = [lp.point_b for lp in digit.loops if lp.name == "left-achilles-rod"][0]
    for lp in digit_no_rods.loops:
        assert lp.kind == "distance"
        assert lp.length == pytest.approx(np.linalg.norm(rod_end), abs=1e-6)  # 6-digit source rounding


def test_sole_corners_span_the_source_box(digit):
    # the sole is the -z face of a 0.08 x 0.235 m box: corners are 0.08 and 0.235 m apart
    for side in ("left", "right"):
        p = np.array([c.pos for c in digit.contacts if c.name.startswith(side)])
        d = sorted(np.linalg.norm(p[0] - p[k]) for k in (1, 2, 3))
        assert d[:2] == pytest.approx([0.08, 0.235], abs=1e-6)


def test_rabbit_file_is_read_too():
    r = load_robot_data("rabbit")
    assert r.total_mass == pytest.approx(32.0) and r.base_type == "planar"
    with pytest.raises(RobotDataError, match=r"rabbit\.toml: to_mjcf needs kind = '3d' and a free base"):
        mjcf.to_mjcf(r)


# ---------------------------------------------------------------------------------------------------------------
# Bad files: the message names the file and the key


def _edit(tmp_path, robot, old, new, count=1):
    text = mjcf.resolve_path(robot).read_text()
    assert old in text, old
    p = tmp_path / f"bad_{robot}.toml"
    p.write_text(text.replace(old, new, count))
    return p


BAD = [
    ("cassie", 'joint_quat_wxyz = [0.707107, 0.0, 0.707107, 0.0]', 'joint_quat_wxyz = [0.7, 0.0, 0.7, 0.0]',
     r"\[\[body\]\] #2 \('left-hip-roll'\): key 'joint_quat_wxyz': expected a unit quaternion"),
    ("cassie", "mass = 10.33", "mass = -10.33", r"\[\[body\]\] #1 \('pelvis'\): key 'mass': expected a number >= 0"),
    ("cassie", 'joint_type = "ball"', 'joint_type = "spherical"',
     r"key 'joint_type': expected one of \['ball', 'fixed', 'prismatic', 'revolute'\], got 'spherical'"),
    ("cassie", "joint_damping = 0.01\n", "joint_damping = 0.01\njoint_range = [-1.0, 1.0]\n",
     r"\('left-achilles-rod'\): key 'joint_range': expected no range on a ball or fixed joint"),
    ("cassie", "joint_range = [-0.2617993877991494, 0.39269908169872414]",
     "joint_range = [0.39269908169872414, -0.2617993877991494]",
     r"key 'joint_range': expected \[lower, upper\] with lower < upper"),
    ("cassie", "torque_limit = 112.5", "torque_limt = 112.5",
     r"\[\[actuator\]\] #1: unknown key\(s\) \['torque_limt'\]"),
    ("cassie", 'joint = "left-hip-roll"\ngear_ratio', 'joint = "left-achilles-rod"\ngear_ratio',
     r"\[\[actuator\]\] #1: key 'joint': expected one of the 1-DoF joints"),
    ("cassie", '"left-achilles-rod:qw", ', "", r"\[meta\] key 'coordinates': expected \["),
    ("cassie", "inertia = [0.085821, 0.049222, 0.08626]", "inertia = [0.085821, 0.049222, 0.2]",
     r"\('pelvis'\): keys 'inertia', 'inertia_products': expected a positive definite central inertia"),
    ("cassie", '"left-knee" = -0.7853981633974483', '"left-knees" = -0.7853981633974483',
     r"\[reference_pose.joints\] key 'left-knees': expected one of the 1-DoF joints"),
    ("cassie", "radius = 0.02", "radius = -0.02", r"\[\[contact\]\] #1: key 'radius': expected a number >= 0"),
    ("digit_no_rods", "length = 0.501194297\n", "\n",
     r"\[\[loop\]\] #1: key 'length': expected a length for kind = 'distance'"),
    ("digit", 'body_b = "left-achilles-rod"', 'body_b = "left-achilles"',
     r"\[\[loop\]\] #1: key 'body_b': expected one of the bodies"),
    ("digit", "[options]", "[option]", r"unknown top-level key\(s\) \['option'\]"),
    ("cassie", 'joint = "left-shin"\nstiffness = 1500.0\nrest = 0.0\ndamping = 0.1',
     'joint = "left-hip-roll"\nstiffness = 1500.0\nrest = 0.0\ndamping = 0.1',
     r"\[\[spring\]\] #1: key 'damping': expected no spring damping on 'left-hip-roll', which has joint_damping"),
]


@pytest.mark.parametrize("robot, old, new, message", BAD, ids=[f"{b[0]}-{k}" for k, b in enumerate(BAD)])
def test_bad_file_error_names_file_and_key(tmp_path, robot, old, new, message):
    p = _edit(tmp_path, robot, old, new)
    with pytest.raises(RobotDataError, match=re.escape(str(p)) + ".*" + message):
        load_robot_data(p)


def test_missing_file_lists_the_known_robots():
    message = r"cassy\.toml: cannot read the file .*; robots in .*: \[.*'cassie'.*'digit'"
    with pytest.raises(RobotDataError, match=message):
        load_robot_data("cassy")


def test_invalid_toml_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[meta\nname = 'x'\n")
    with pytest.raises(RobotDataError, match=re.escape(str(p)) + ": not valid TOML"):
        load_robot_data(p)


def test_quaternions_are_normalised_on_read(cassie):
    for b in cassie.bodies:
        assert math.isclose(np.linalg.norm(b.quat), 1.0, abs_tol=1e-15)
        assert math.isclose(np.linalg.norm(b.axis), 1.0, abs_tol=1e-15)
