"""Digit's walking data (models/data/walking_digit.toml, controllers/walking_digit_data.py): the thesis' numbers
(Tables 4.1 and 4.3, Algorithm B.1) as read, errors that name the file and the key, and the standing start
(models/data/walking_digit_standing.toml) as a static equilibrium of the plant."""
from pathlib import Path

import numpy as np
import pytest

from controllers.walking import DATA_DIR, load_walking_config
from controllers.walking_digit_data import load_digit_standing
from models.robot_file import RobotFileError

TEXT = (DATA_DIR / "walking_digit.toml").read_text()


def test_table_4_1_constants_as_printed():
    """Table 4.1: m 46.2104 kg, T_s 0.38 s, z_H 0.95 m, W 0.31 m (alip_digit.toml), mu 0.6, clearance 0.1 m,
    command limits 0.5 (exact decimal values)."""
    d = load_walking_config("digit")
    assert (d.alip.m, d.alip.T_s, d.alip.z_H, d.alip.W) == (46.2104, 0.38, 0.95, 0.31)
    assert (d.mu, d.z_cl, d.v_x_max, d.v_y_max, d.turn_rate_max) == (0.6, 0.1, 0.5, 0.5, 0.5)


def test_table_4_3_gains_with_the_damping_multiplier():
    """Table 4.3: K_d = rho x the printed value, rho = 0.9; swing/stance K_p; stance toes passive (K_p 0)."""
    d = load_walking_config("digit")
    rho = 0.9
    sw = {"hip-roll": (800, 66.849), "hip-yaw": (400, 26.1129), "hip-pitch": (800, 38.05), "knee": (500, 38.05),
          "toe": (500, 28.5532)}
    st_kp = {"hip-roll": 800, "hip-yaw": 400, "hip-pitch": 400, "knee": 500, "toe": 0}
    for k, (kp, kd) in sw.items():
        assert d.gains[k] == pytest.approx((kp, rho * kd), rel=1e-15)
        assert d.stance_gains[k] == pytest.approx((st_kp[k], rho * kd), rel=1e-15)
    arms = {"shoulder-roll": 66.849, "shoulder-pitch": 66.849, "shoulder-yaw": 26.1129, "elbow": 66.849}
    for k, kd in arms.items():
        assert d.arm_gains[k] == pytest.approx((100.0, rho * kd), rel=1e-15)
    assert d.stance_toes_passive
    # the public code's stance-knee 150 N m is replaced by the ALIP-force feed-forward (walking_digit.toml)
    assert (d.ik_iterations, d.ik_tolerance, d.stance_knee_torque, d.alip_force) == (20, 1e-4, 0.0, True)


@pytest.mark.parametrize("old, new, message", [
    ("tolerance = 1.0e-4", "tolerance = -1.0", r"walking_digit\.toml: \[ik\]: key 'tolerance': expected a tolerance > 0"),
    ("knee = [500.0, 500.0, 38.05]", "knee = [500.0, 38.05]", r"\[gains\]: key 'knee': expected \[kp swing, kp stance"),
    ("mu = 0.6 ", "mu = 0.6\nmu_typo = 1.0 ", r"\[table_4_1\]: unknown key\(s\) \['mu_typo'\]"),
    ("\n[feedforward]\n", "\n[feed_forward]\n", r"unknown table\(s\) \['feed_forward'\]"),
    ("hand_body = \"elbow\"", "", r"\[robot\]: missing key 'hand_body'"),
])
def test_bad_key_is_an_error_naming_the_file_and_the_key(tmp_path, old, new, message):
    """A malformed, missing or unknown key raises RobotFileError naming the file, the table and the key."""
    assert old in TEXT
    path = tmp_path / "walking_digit.toml"
    path.write_text(TEXT.replace(old, new, 1))
    with pytest.raises(RobotFileError, match=message):
        load_walking_config("digit", path)


@pytest.mark.parametrize("case", ["flat", "slope5"])
def test_standing_start_is_a_static_equilibrium_of_the_plant(case):
    """The stored standing start (static equilibrium (A.1) at rest, controllers/standing.py) handed to the plant
    with its torques and every sole corner sticking: every point sticks and the largest |udot| outside the rods'
    speeds is below 1e-2 1/s^2 (measured 3.7e-3 flat, 2.0e-3 on the slope, on the heel springs: the solver leaves
    the rods' spin about their own axes neutral, a torque ~2e-4 N m on ~1e-6 kg m^2, which spins them at ~200
    rad/s^2 and leaks into the springs through the loops; an equilibrium off by 1 mrad gives ~1 1/s^2); the CoM
    stands within 0.03 m of z_H = 0.95 m from the ground along its normal (the walking pose's kinematic CoM height,
    sagged by the springs: measured 0.945 m flat, 0.926 m on the 5 deg slope)."""
    import plant

    st = load_digit_standing(case)
    assert st.residual < 1e-5
    k = np.tan(np.radians(st.slope_deg))
    terrain = {"kind": "slope", "k_x": k, "mu": st.mu} if st.slope_deg else {"kind": "flat", "mu": st.mu}
    p = plant.Plant("digit", terrain=terrain)
    q = np.array([st.q[n] for n in p.core.coordinate_names])
    p.set_torques(np.array([st.tau[j] for j in p.actuated_joints]))
    p.set_state(q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    assert all(m == "stick" for m in p.modes().values())
    udot = np.asarray(p.core.dynamics()["udot"])
    rods = [i for i, n in enumerate(p.core.speed_names) if "-rod:" in n]
    keep = np.setdiff1d(np.arange(p.core.nu), rods)
    assert np.max(np.abs(udot[keep])) < 1e-2
    com = np.asarray(st.com)
    assert abs((com[2] - k * com[0]) * np.cos(np.arctan(k)) - 0.95) < 0.03


def test_unknown_standing_case_lists_the_cases():
    with pytest.raises(RobotFileError, match=r"no standing case \[slope7\]; cases: \['flat', 'slope5'\]"):
        load_digit_standing("slope7")
