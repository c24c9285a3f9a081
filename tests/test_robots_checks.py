"""The robots checks detect the faults they are meant to detect (a faulty MJCF generator or robot file)."""
import re

import pytest

pytest.importorskip("mujoco")

from cosim.verification import robots_checks as rc  # noqa: E402
from cosim.verification.registry import all_checks  # noqa: E402
from models import mjcf  # noqa: E402

TOL = {c.name: c.tolerance for c in all_checks()}


def _faulty_generator(monkeypatch, edit):
    original = mjcf.to_mjcf
    monkeypatch.setattr(mjcf, "to_mjcf", lambda robot, **kw: edit(original(robot, **kw)))


def test_mass_check_detects_a_mass_lost_in_the_mjcf(monkeypatch):
    _faulty_generator(monkeypatch, lambda xml: xml.replace('mass="10.33"', 'mass="10.3299"'))
    value, details = rc.cassie_total_mass()
    assert value == pytest.approx(1e-4, rel=1e-6) and value > TOL["plant.cassie.total_mass"]
    assert details["cassie_mujoco_kg"] == pytest.approx(33.3119)


def test_kinematics_check_detects_a_flipped_joint_axis(monkeypatch):
    # a hinge axis written as -z instead of +z moves every body below it once the joint is away from 0
    good, bad = ('<joint name="left-knee" type="hinge" axis="0.0 0.0 1.0"',
                 '<joint name="left-knee" type="hinge" axis="0.0 0.0 -1.0"')
    _faulty_generator(monkeypatch, lambda xml: xml.replace(good, bad))
    value, _ = rc.cassie_mjcf_kinematics()
    assert value > 1e-2


def test_inertia_check_detects_the_urdf_product_sign(monkeypatch):
    # URDF-style products (+sum m x y) instead of tensor elements: negate the pelvis products
    def flip(xml):
        m = re.search(r'fullinertia="([^"]+)"', xml)
        v = m.group(1).split()
        v[3:] = [str(-float(x)) for x in v[3:]]
        return xml.replace(m.group(0), f'fullinertia="{" ".join(v)}"', 1)

    _faulty_generator(monkeypatch, flip)
    value, _ = rc.cassie_mjcf_inertia()
    assert value == pytest.approx(2 * 0.000414, rel=1e-9)  # twice the largest pelvis product |iyz|


def test_loop_gap_check_detects_a_mistyped_origin(tmp_path, monkeypatch):
    # one digit wrong in the left tarsus origin (0.43476 -> 0.43467) opens the achilles loop by ~0.1 mm
    text = mjcf.resolve_path("cassie").read_text().replace("joint_origin = [0.43476, 0.02, 0.0]",
                                                          "joint_origin = [0.43467, 0.02, 0.0]", 1)
    p = tmp_path / "cassie.toml"
    p.write_text(text)
    original = mjcf.load_robot_data
    monkeypatch.setattr(mjcf, "load_robot_data", lambda robot: original(p if robot == "cassie" else robot))
    value, details = rc.cassie_loop_gap()
    assert value > TOL["robots.cassie.loop_closure_gap_at_reference_pose"]
    assert details["right-achilles-rod"] < 1e-6  # the other leg is untouched


def test_dynamics_check_detects_a_misplaced_centre_of_mass(monkeypatch):
    # the pelvis CoM 1 mm off in x changes the mass matrix (and gravity) well above 1e-12 relative
    _faulty_generator(monkeypatch, lambda xml: xml.replace('<inertial pos="0.05066 ', '<inertial pos="0.05166 ', 1))
    value, details = rc.cassie_mjcf_dynamics()
    assert value > 1e-6 and details["gravity_rel"] > 1e-6
