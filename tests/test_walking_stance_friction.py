"""The walking checks' stance friction measure (``cosim.verification.walking_checks.stance_friction``): the law's
stance foot only, single support only, the foot's resultant ratio apart from its largest point ratio, and the
ALIP demand split on the ground plane."""
import numpy as np
import pytest

from cosim.verification.walking_checks import stance_friction

POINTS = ("left_toe", "left_heel", "right_toe", "right_heel")


def _columns(forces: dict, stance: int, rel=(0.1, 0.0, 0.8), k=(0.0, 0.0)) -> dict:
    """One logged sample: ``forces[point] = (F_n, F_t1, F_t2)`` for the points in contact (others free)."""
    col = {"walking.stance": np.array([stance])}
    for c in POINTS:
        f = forces.get(c)
        col[f"plant.mode_{c}"] = np.array([0 if f is None else 1])
        for name, v in zip(("F_n", "F_t1", "F_t2"), f or (0.0, 0.0, 0.0)):
            col[f"plant.{name}_{c}"] = np.array([v])
    for a, v in zip("xyz", rel):
        col[f"plant.com_rel_{a}"] = np.array([v])
    col["terrain.k_x"], col["terrain.k_y"] = np.array([k[0]]), np.array([k[1]])
    return col


def test_torsion_raises_the_point_ratio_but_not_the_foots():
    # equal loads, the same forward share (0.1) plus opposite lateral forces (a yaw moment about the normal)
    d = stance_friction(_columns({"left_toe": (150.0, 15.0, 30.0), "left_heel": (150.0, 15.0, -30.0)}, stance=1))
    assert d["single"][0]
    assert d["foot"][0] == pytest.approx(0.1, abs=1e-12)
    assert d["point"][0] == pytest.approx(np.hypot(15.0, 30.0) / 150.0, abs=1e-12)


def test_double_support_and_the_swing_foot_are_left_out():
    # the right (swing) foot lands with a ratio at mu: not single support, and the stance figures ignore it
    d = stance_friction(_columns({"left_toe": (150.0, 15.0, 0.0), "left_heel": (150.0, 15.0, 0.0),
                                  "right_toe": (5.0, 5.0, 0.0)}, stance=1))
    assert not d["single"][0]
    assert d["foot"][0] == pytest.approx(0.1, abs=1e-12) and d["point"][0] == pytest.approx(0.1, abs=1e-12)
    d = stance_friction(_columns({"right_toe": (100.0, 0.0, 20.0)}, stance=-1))
    assert d["single"][0] and d["point"][0] == pytest.approx(0.2, abs=1e-12)


def test_alip_demand_is_the_leg_force_split_on_the_slope():
    # (3.18): the ALIP's leg force is along r; on a slope k_x its friction ratio is tan(angle of r to the normal)
    k = 0.2
    r = np.array([0.3, 0.0, 0.8])
    n = np.array([-k, 0.0, 1.0]) / np.hypot(k, 1.0)
    expect = np.linalg.norm(r - (r @ n) * n) / (r @ n)
    d = stance_friction(_columns({"left_toe": (100.0, 0.0, 0.0)}, stance=1, rel=tuple(r), k=(k, 0.0)))
    assert d["alip"][0] == pytest.approx(expect, rel=1e-12)
    # the same, by (3.17)-(3.18): F_x/F_z = x_c / z_c rotated into the slope frame
    fx, fz = r[0], r[2]
    c, s = 1 / np.hypot(1, k), k / np.hypot(1, k)
    assert d["alip"][0] == pytest.approx(abs((c * fx + s * fz) / (-s * fx + c * fz)), rel=1e-12)
    assert stance_friction(_columns({"left_toe": (100.0, 0.0, 0.0)}, stance=1))["alip"][0] == pytest.approx(0.125)


def test_moment_balance_closes_on_a_logged_walk(tmp_path):
    """experiments.friction_demand on 1 s of the flat walk logged every base step: the stance foot's friction
    ratio equals the ALIP term about its centre of pressure plus the centroidal momentum term (the moment balance
    about the CoM) to the numerical differentiation of L_G; a wrong sign or axis in that term leaves ~0.1."""
    import cosim
    from experiments.friction_demand import decompose

    out = tmp_path / "walk"
    cosim.run("cassie_walk_flat", out=out, plots=False, set={"scenario.stop_time": 1.0, "logging.interval": 0.001})
    d = decompose(out)
    res = d["residual"][d["single"]]
    assert d["single"].sum() > 300
    assert np.median(res) < 0.02
    assert np.all(d["point"][d["single"]] >= d["foot"][d["single"]] - 1e-12)   # a point never below its foot
