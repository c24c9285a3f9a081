"""Behaviour of the built ALIP FMUs through fmpy: event timing, refusals, FMU state, independent instances."""
import math

import numpy as np
import pytest

from fmus import build
from fmus.toolchain.harness import FmpySession, FMURunError

PARAMS = {"m": 31.8852, "z_H": 0.8, "T_s": 0.3, "g": 9.81, "impact_model": 1, "x_c0": -0.05, "y_c0": 0.1,
          "L_x0": 3.0, "L_y0": 8.0, "stance0": 1}
INPUTS = {"u_x": 0.2, "u_y": -0.25, "k_x": 0.05, "k_y": 0.1}
OUT = ["x_c", "y_c", "L_x", "L_y", "t_in_step", "stance", "impact_count", "p_st_x", "p_st_y"]


@pytest.fixture
def plant():
    s = FmpySession(build.ensure_built("alip_model"), build.load_declaration("alip_model"))
    yield s
    s.close()


def _run(s, h, t_stop):
    s.start(PARAMS, INPUTS)
    n = int(round(t_stop / h))
    for k in range(n):
        s.call(s.fmu.doStep, k * h, h)
    return s.get(OUT)


def test_impact_inside_a_communication_step_equals_fine_stepping(plant):
    # Closed-form flow: splitting at the exact impact time makes the result independent of the step size.
    coarse = _run(plant, 0.25, 1.0)   # impacts at 0.3, 0.6, 0.9 fall inside steps
    fine = _run(plant, 0.001, 1.0)
    assert coarse["impact_count"] == fine["impact_count"] == 3
    assert coarse["stance"] == fine["stance"] == -1
    for k in ("x_c", "y_c", "L_x", "L_y", "t_in_step", "p_st_x", "p_st_y"):
        # 1e-12 relative: rounding of the split flows only
        assert coarse[k] == pytest.approx(fine[k], rel=1e-12, abs=1e-12), k


def test_impact_on_a_communication_point_is_applied_in_the_step_ending_there(plant):
    out = _run(plant, 0.1, 0.3)
    assert out["impact_count"] == 1 and out["stance"] == -1
    assert 0.0 <= out["t_in_step"] < 1e-12  # never negative: controllers require t_in_step >= 0
    assert out["p_st_x"] == pytest.approx(INPUTS["u_x"], abs=0) and out["p_st_y"] == INPUTS["u_y"]


def test_time_in_step_is_never_negative_over_many_impacts(plant):
    plant.start(PARAMS, INPUTS)
    h, worst = 0.005, 1.0
    for k in range(2000):  # 10 s, 33 impacts on communication points (0.3 s = 60 steps of 5 ms)
        plant.call(plant.fmu.doStep, k * h, h)
        worst = min(worst, plant.get(["t_in_step"])["t_in_step"])
    assert plant.get(["impact_count"])["impact_count"] == 33
    assert worst >= 0.0


def test_com_position_is_continuous_across_the_impact(plant):
    before = _run(plant, 0.3 - 1e-9, 0.3 - 1e-9)
    after = _run(plant, 0.3 + 1e-9, 0.3 + 1e-9)
    assert before["impact_count"] == 0 and after["impact_count"] == 1
    # CoM = stance contact + (x_c, y_c); 2e-9 s of motion at < 1 m/s: 1e-8 m
    assert after["p_st_x"] + after["x_c"] == pytest.approx(before["p_st_x"] + before["x_c"], abs=1e-8)
    assert after["p_st_y"] + after["y_c"] == pytest.approx(before["p_st_y"] + before["y_c"], abs=1e-8)


def test_invalid_stance_is_refused_with_a_message_naming_the_valid_values():
    s = FmpySession(build.ensure_built("alip_1step"), build.load_declaration("alip_1step"))
    try:
        s.start({})
        with pytest.raises(FMURunError, match=r"fmi2SetInteger returned Error") as exc:
            s.set({"stance": 0})
        assert exc.value.status == 3
        assert any("variable 'stance' = 0 is invalid; valid values: [-1, 1]" in m[2] for m in s.messages)
        s.start({})  # fmi2Reset recovers the instance
        s.set({"stance": -1, "L_y": 5.0})
        assert all(math.isfinite(v) for v in s.get(["u_x", "u_y"]).values())
    finally:
        s.close()


def test_nan_input_is_refused_and_leaves_the_value_unchanged(plant):
    plant.start(PARAMS, INPUTS)
    with pytest.raises(FMURunError):
        plant.set({"u_x": float("nan")})
    assert any("variable 'u_x' must be finite, got nan" in m[2] for m in plant.messages)
    assert plant.get(["u_x"])["u_x"] == INPUTS["u_x"]


def test_out_of_range_parameter_names_the_range(plant):
    plant.start(PARAMS)
    plant.call(plant.fmu.reset)
    plant.call(plant.fmu.setupExperiment, None, 0.0)
    plant.call(plant.fmu.enterInitializationMode)
    with pytest.raises(FMURunError):
        plant.set({"z_H": -0.8})
    assert any("variable 'z_H' = -0.80000000000000004 m is out of its range [1e-06, inf]" in m[2]
               for m in plant.messages)


def test_t_in_step0_must_be_shorter_than_the_step(plant):
    with pytest.raises(FMURunError, match="fmi2ExitInitializationMode"):
        plant.start({**PARAMS, "t_in_step0": 0.3})
    assert any("t_in_step0 = 0.3 s must be < T_s = 0.3 s" in m[2] for m in plant.messages)


def test_wrong_communication_point_is_refused_with_expected_and_actual(plant):
    plant.start(PARAMS, INPUTS)
    with pytest.raises(FMURunError):
        plant.call(plant.fmu.doStep, 0.5, 0.01)
    assert any("expected currentCommunicationPoint = 0 but was 0.5" in m[2] for m in plant.messages)


def test_fmu_state_rewind_and_serialisation_reproduce_the_run_bitwise(plant):
    plant.start(PARAMS, INPUTS)
    fmu = plant.fmu
    for k in range(7):
        fmu.doStep(k * 0.05, 0.05)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    for k in range(7, 20):
        fmu.doStep(k * 0.05, 0.05)
    first = plant.get(OUT)
    fmu.setFMUstate(state)
    for k in range(7, 20):
        fmu.doStep(k * 0.05, 0.05)
    assert plant.get(OUT) == first
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    for k in range(7, 20):
        fmu.doStep(k * 0.05, 0.05)
    assert plant.get(OUT) == first
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)


def test_instances_in_one_process_are_independent():
    decl, path = build.load_declaration("alip_model"), build.ensure_built("alip_model")
    other = {**PARAMS, "m": 46.2104, "z_H": 0.95, "T_s": 0.38}
    alone = []
    for params in (PARAMS, other):
        s = FmpySession(path, decl)
        s.start(params, INPUTS)
        for k in range(40):
            s.call(s.fmu.doStep, k * 0.02, 0.02)
        alone.append(s.get(OUT))
        s.close()
    a, b = FmpySession(path, decl, instance_name="a"), FmpySession(path, decl, instance_name="b")
    try:
        a.start(PARAMS, INPUTS)
        b.start(other, INPUTS)
        for k in range(40):  # interleaved
            a.call(a.fmu.doStep, k * 0.02, 0.02)
            b.call(b.fmu.doStep, k * 0.02, 0.02)
        assert a.get(OUT) == alone[0] and b.get(OUT) == alone[1]
    finally:
        a.close()
        b.close()


def test_alip_1step_flat_output_equals_the_closed_form_of_models_alip():
    from models import alip

    p = alip.load_alip_params("cassie")
    s = FmpySession(build.ensure_built("alip_1step"), build.load_declaration("alip_1step"))
    try:
        s.start({"m": p.m, "z_H": p.z_H, "T_s": p.T_s, "W": p.W, "g": p.g})
        x = np.array([0.03, -0.08, 2.0, 9.0])
        s.set({"x_c": x[0], "y_c": x[1], "L_x": x[2], "L_y": x[3], "t_in_step": 0.12, "stance": -1,
               "v_x_des": 0.6, "v_y_des": -0.1})
        u = s.get(["u_x", "u_y", "status", "iterations"])
    finally:
        s.close()
    ref = alip.one_step_foot_placement(p, x, p.T_s - 0.12, -1, 0.6, -0.1)
    # 1e-12 m: two algebraically equal closed forms (Cramer's rule vs the explicit formula)
    assert u["u_x"] == pytest.approx(ref[0], abs=1e-12) and u["u_y"] == pytest.approx(ref[1], abs=1e-12)
    assert u["status"] == 0 and u["iterations"] == 0


def test_all_fmus_coexist_in_one_process_with_global_symbol_binding(tmp_path):
    """Every FMU binary loaded RTLD_GLOBAL into one process still computes its own reference outputs."""
    import ctypes
    import zipfile

    from fmus.toolchain.harness import compare_outputs

    names = ["alip_model", "impact_map", "alip_1step"]
    sessions, libs = {}, []
    for n in names:
        unz = tmp_path / n
        with zipfile.ZipFile(build.ensure_built(n)) as z:
            z.extractall(unz)
        libs.append(ctypes.CDLL(str(unz / "binaries" / "linux64" / f"{n}.so"), mode=ctypes.RTLD_GLOBAL))
        sessions[n] = FmpySession(build.ensure_built(n), build.load_declaration(n), unzipdir=str(unz))
    try:
        for n, s in sessions.items():
            decl = build.load_declaration(n)
            cases = decl.random_cases(np.random.default_rng(7), 20)
            worst, where = compare_outputs([s.run_case(c) for c in cases], [decl.reference(c) for c in cases])
            assert worst <= 1e-12, (n, where)  # the matches_reference tolerance
    finally:
        for s in sessions.values():
            s.close()
