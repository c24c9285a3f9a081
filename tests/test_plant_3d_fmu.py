"""plant_cassie.fmu beyond the generic fmu.* checks: the stance contact outputs and the FMU state (the same shared
model file runs plant_digit.fmu and plant_rabbit.fmu)."""
import numpy as np
import pytest

pytest.importorskip("fmpy")

from fmus import build  # noqa: E402
from fmus.toolchain import harness  # noqa: E402

FEET = {-1: ("right_toe", "right_heel"), 1: ("left_toe", "left_heel")}


@pytest.fixture(scope="module")
def session():
    decl, path = build.load_declaration("plant_cassie"), build.ensure_built("plant_cassie")
    s = harness.FmpySession(path, decl, instance_name="test3d")
    yield s
    s.close()


def test_stance_contact_point_and_frames(session):
    """Cassie dropped 1 cm onto flat ground: the stance foot is a foot in contact whenever one is; the stance
    point is on the ground then (z = 0: the mean of ground points c - r n); com_rel = com - p_st."""
    session.start({"qd0_vz": -0.6})
    names = ["stance", "n_contacts", "impact_count", *[f"p_st_{a}" for a in "xyz"], *[f"com_{a}" for a in "xyz"],
             *[f"com_rel_{a}" for a in "xyz"], *[f"mode_{c}" for f in FEET.values() for c in f]]
    rows = []
    for _ in range(20):
        session.step(0.002)
        rows.append(session.get(names))
    assert rows[-1]["impact_count"] >= 1 and rows[-1]["n_contacts"] >= 1
    assert rows[0]["n_contacts"] == 0 and rows[0]["p_st_z"] > 1e-3  # in flight: the foot above the ground
    for r in rows:
        assert r["stance"] in (-1, 1)
        assert r["n_contacts"] == sum(r[f"mode_{c}"] != 0 for f in FEET.values() for c in f)
        if r["n_contacts"]:
            assert any(r[f"mode_{c}"] != 0 for c in FEET[r["stance"]])  # the stance foot touches
            assert abs(r["p_st_z"]) < 1e-6
        for a in "xyz":
            assert r[f"com_rel_{a}"] == r[f"com_{a}"] - r[f"p_st_{a}"]


def test_fmu_state_restore_continues_bit_identically(session):
    fmu = session.fmu
    session.start({"qd0_vz": -0.6}, {"tau_left_knee": 5.0, "tau_right_hip_pitch": -3.0})
    for _ in range(3):
        session.step(0.002)
    t0 = session.time
    state = fmu.getFMUstate()
    names = ["q_z", "q_qx", "qd_wy", "qd_left_knee", "L_x", "L_y", "F_n_left_heel", "impact_count"]
    first = []
    for _ in range(8):
        session.step(0.002)
        first.append(session.get(names))
    assert first[-1]["impact_count"] >= 1  # the rerun covers the touchdown
    fmu.setFMUstate(state)
    session.time = t0
    again = []
    for _ in range(8):
        session.step(0.002)
        again.append(session.get(names))
    fmu.freeFMUstate(state)
    assert first == again


def test_libcosim_and_fmpy_give_the_same_bits_at_the_same_communication_points():
    """libcosim's clock counts nanoseconds: its third 3 ms step of this recorded slope case is 0.0029999999999999992 s
    (9e6/1e9 - 6e6/1e9), so the plant integrates to a time one ulp away from fmpy's t + 0.003 and the outputs
    differ by 8.7e-12. Driven at libcosim's communication points, fmpy gives the same bits."""
    import json
    from pathlib import Path

    from fmus.toolchain.spec import Case

    d = json.loads((Path(__file__).parent / "data" / "plant" / "cassie_libcosim_clock_case.json").read_text())
    decl, path = build.load_declaration("plant_cassie"), build.ensure_built("plant_cassie")
    case = Case(d["params"], d["inputs"], d["h"], start_time=d["t0"])
    lc = harness.run_case_libcosim(path, decl, case)
    s = harness.FmpySession(path, decl, instance_name="fmpy")
    try:
        on_libcosim_clock = s.run_case(case, ns_clock=True)
        on_case_h = s.run_case(case)
    finally:
        s.close()
    assert harness.bitwise_differences([lc], [on_libcosim_clock]) == 0
    assert harness.bitwise_differences([lc], [on_case_h]) > 0   # the recorded case does show the clock effect
