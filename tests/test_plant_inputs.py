"""Bad input to the plant: malformed robot/terrain files name the key, non-finite inputs are refused, an
integrator failure is reported with its time and the last good state is kept."""
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402

DATA = Path(__file__).parent / "data" / "plant"


def test_negative_mass_names_file_body_and_key():
    with pytest.raises(plant.RobotFileError, match=r"bad_mass\.toml: \[\[body\]\] #1 \('ball'\): key 'mass': "
                                                   r"expected a number >= 0 \(kg\), got -1\.0"):
        plant.load_robot(DATA / "bad_mass.toml")


def test_every_loader_of_a_robot_file_raises_the_one_error_naming_file_and_key(tmp_path):
    from models import mjcf, robot_file
    from models.rabbit_symbolic import DEFAULT_TOML, RabbitParameterError, RabbitParameters

    bad = tmp_path / "rabbit.toml"
    bad.write_text(DEFAULT_TOML.read_text().replace("mass = 6.8", "mass = -6.8", 1))
    assert plant.RobotFileError is robot_file.RobotFileError is mjcf.RobotDataError is RabbitParameterError
    messages = []
    for load in (plant.load_robot, mjcf.load_robot_data, RabbitParameters.from_toml):
        with pytest.raises(robot_file.RobotFileError) as info:
            load(bad)
        messages.append(str(info.value))
    assert messages == [f"{bad}: [[body]] #2 ('right_femur'): key 'mass': expected a number >= 0 (kg), got -6.8"] * 3


def test_missing_key_is_named(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text('[meta]\nname = "r"\n[base]\nbody = "b"\ntype = "planar"\n[[body]]\nname = "b"\nparent = "world"\n'
                 'inertia_yy = 1.0\n')
    with pytest.raises(plant.RobotFileError, match=r"r\.toml: \[\[body\]\] #1 \('b'\): missing key 'mass'"):
        plant.load_robot(f)


def test_unknown_key_lists_valid_keys(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text('[meta]\nname = "r"\nkind = "planar"\ngravty = 9.8\n[base]\nbody = "b"\ntype = "planar"\n')
    with pytest.raises(plant.RobotFileError, match=r"\[meta\]: unknown key\(s\) \['gravty'\]; valid: .*'gravity'"):
        plant.load_robot(f)


def test_bad_parent_and_joint_are_named(tmp_path):
    base = ('[meta]\nname = "r"\n[base]\nbody = "a"\ntype = "planar"\n[[body]]\nname = "a"\nparent = "world"\n'
            'mass = 1.0\ninertia_yy = 1.0\n')
    f = tmp_path / "r.toml"
    f.write_text(base + '[[body]]\nname = "b"\nparent = "nope"\njoint = "j"\nmass = 1.0\ninertia_yy = 1.0\n')
    with pytest.raises(plant.RobotFileError, match=r"key 'parent': expected 'world' or a body listed before it"):
        plant.load_robot(f)
    f.write_text(base + '[[actuator]]\njoint = "knee"\n')
    with pytest.raises(plant.RobotFileError,
                       match=r"\[\[actuator\]\] #1: key 'joint': expected one of the 1-DoF joints"):
        plant.load_robot(f)


def test_invalid_toml_names_the_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[meta\nname = 1\n")
    with pytest.raises(plant.RobotFileError, match=r"broken\.toml: not valid TOML"):
        plant.load_robot(f)


def test_missing_robot_file_names_the_path():
    with pytest.raises(plant.RobotFileError, match=r"no_such_robot\.toml: cannot read the file"):
        plant.load_robot("no_such_robot")


def test_malformed_terrain_names_the_key():
    with pytest.raises(plant.RobotFileError, match=r"bad_terrain\.toml: \[terrain\]: key 'count': expected an "
                                                   r"integer > 0, got 'three'"):
        plant.terrain_spec(DATA / "bad_terrain.toml")
    with pytest.raises(plant.RobotFileError, match=r"key 'kind': expected one of 'flat', 'slope', 'stairs', "
                                                   r"'patches', got 'hills'"):
        plant.terrain_spec({"kind": "hills"})
    with pytest.raises(plant.RobotFileError, match=r"\[\[terrain.friction_change\]\] #1: key 'patch'"):
        plant.terrain_spec({"kind": "flat", "friction_change": [{"time": 1.0, "mu": 0.2, "patch": 4}]})


def test_unknown_option_is_a_type_error():
    with pytest.raises(TypeError, match=r"unrecognized option\(s\) \['rtoll'\]"):
        plant.Plant("rabbit", rtoll=1e-6)


def test_nan_torque_is_refused_and_names_the_actuator():
    p = plant.Plant("rabbit")
    with pytest.raises(ValueError, match=r"torque 2 \('left_hip'\) is not finite"):
        p.set_torques([0.0, 0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"expected 4 torques"):
        p.set_torques([0.0, 1.0])
    with pytest.raises(ValueError, match=r"not finite"):
        p.set_torques([np.inf, 0.0, 0.0, 0.0])
    assert np.all(p.core.torques == 0.0)  # the held torques are unchanged


def test_state_size_and_finiteness_are_checked():
    p = plant.Plant("rabbit")
    with pytest.raises(ValueError, match=r"expected q of size 7 and u of size 7, got 3 and 7"):
        p.set_state(np.zeros(3), np.zeros(7))
    with pytest.raises(ValueError, match=r"must be finite"):
        p.set_state(np.full(7, np.nan), np.zeros(7))


def test_integrator_failure_reports_time_and_keeps_last_good_state():
    p = plant.Plant("rabbit", max_num_steps=20)
    q0 = np.array([0.0, 1.2, 0.1, np.pi - 0.3, 0.4, np.pi + 0.2, 0.1])
    p.set_state(q0, np.array([0.4, -0.3, 0.5, -1.0, 0.8, 0.6, -0.5]))
    with pytest.raises(plant.IntegratorError, match=r"integrator failure.*the last good state \(t = [0-9.e-]+ s\) "
                                                    r"is kept"):
        p.advance(5.0)
    t_fail = p.t
    assert 0.0 < t_fail < 5.0
    assert np.all(np.isfinite(p.q)) and np.all(np.isfinite(p.u))
    # the plant stays usable from the kept state
    p.advance(t_fail + 1e-3)
    assert p.t == pytest.approx(t_fail + 1e-3, abs=1e-12)
