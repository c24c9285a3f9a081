"""plant_rabbit.fmu behaviour beyond the generic fmu.* checks: bad torques, integrator failure, FMU state."""
import math

import numpy as np
import pytest

pytest.importorskip("fmpy")

from fmus import build  # noqa: E402
from fmus.toolchain import harness  # noqa: E402
from fmus.toolchain.harness import FMURunError  # noqa: E402


@pytest.fixture(scope="module")
def session():
    decl, path = build.load_declaration("plant_rabbit"), build.ensure_built("plant_rabbit")
    s = harness.FmpySession(path, decl, instance_name="test")
    yield s
    s.close()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_torque_is_refused_and_instance_recovers(session, bad):
    session.start({})
    session.step(0.01)
    n = len(session.messages)
    with pytest.raises(FMURunError) as exc:
        session.set({"tau_left_knee": bad})
    assert exc.value.status == 3  # fmi2Error
    assert any("tau_left_knee" in m[2] for m in session.messages[n:])
    session.start({})  # fmi2Reset + initialisation: usable again
    session.step(0.01)
    assert math.isfinite(session.get(["q_z"])["q_z"])


def test_integrator_failure_reports_time_and_keeps_importer_alive(session):
    # the step budget is lowered so that the failure comes after 2000 steps, not the default 500000
    session.start({"rtol": 1e-12, "atol": 1e-14, "max_num_steps": 2000}, {"tau_right_hip": 1e6, "tau_left_knee": -1e6})
    with pytest.raises(FMURunError) as exc:
        for _ in range(20):
            session.step(0.05)
    assert exc.value.status == 3
    msg = session.messages[-1][2]
    assert "plant integration failed at t = " in msg and "max_num_steps" in msg
    session.start({})
    session.step(0.01)
    assert session.get(["impact_count"])["impact_count"] == 0


def test_a_step_budget_below_one_is_refused_with_its_name(session):
    with pytest.raises(FMURunError):
        session.start({"max_num_steps": 0})
    assert any("max_num_steps" in m[2] for m in session.messages[-3:])
    session.start({})
    session.step(0.01)


def test_fmu_state_restore_continues_bit_identically(session):
    """fmi2GetFMUstate in flight, run through the landing, fmi2SetFMUstate, rerun: identical outputs."""
    fmu = session.fmu
    session.start({})
    for _ in range(20):
        session.step(0.005)
    t0 = session.time
    state = fmu.getFMUstate()
    names = ["q_x", "q_z", "qd_left_knee", "F_n_right_foot", "impact_count", "mode_left_foot"]
    first = []
    for _ in range(40):
        session.step(0.005)
        first.append(session.get(names))
    assert first[-1]["impact_count"] >= 1  # the rerun covers touchdown and impact events
    fmu.setFMUstate(state)
    session.time = t0
    again = []
    for _ in range(40):
        session.step(0.005)
        again.append(session.get(names))
    fmu.freeFMUstate(state)
    assert first == again


def test_serialized_state_restores_into_another_instance(session):
    decl, path = build.load_declaration("plant_rabbit"), build.ensure_built("plant_rabbit")
    session.start({"terrain_kind": 1, "k_x": 0.05})
    for _ in range(30):
        session.step(0.005)
    blob = session.fmu.serializeFMUstate(session.fmu.getFMUstate())
    other = harness.FmpySession(path, decl, instance_name="other")
    try:
        other.start({})  # flat terrain: the restored state carries the slope parameters with it
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
        other.time = session.time
        for _ in range(30):
            session.step(0.005)
            other.step(0.005)
        a, b = session.get(["q_x", "q_z", "qd_pitch"]), other.get(["q_x", "q_z", "qd_pitch"])
        assert a == b
    finally:
        other.close()


def test_outputs_consistent_with_contact_modes(session):
    session.start({})
    rows = []
    for _ in range(150):
        session.step(0.002)
        rows.append(session.get(["stance", "n_contacts", "mode_right_foot", "mode_left_foot", "F_n_right_foot",
                                 "friction_ratio", "p_st_z", "impact_count"]))
    assert rows[-1]["impact_count"] >= 1
    assert rows[0]["n_contacts"] == 0 and rows[0]["p_st_z"] > 0.01  # in flight: the lower foot, above ground
    for r in rows:
        assert r["stance"] in (-1, 1)
        assert r["n_contacts"] == (r["mode_right_foot"] != 0) + (r["mode_left_foot"] != 0)
        if r["n_contacts"]:
            stance_mode = r["mode_right_foot"] if r["stance"] == -1 else r["mode_left_foot"]
            assert stance_mode != 0  # the stance point is one in contact
            assert abs(r["p_st_z"]) < 1e-6  # on flat ground the stance point is on z = 0
        if r["mode_right_foot"] == 0:
            assert r["F_n_right_foot"] == 0.0
        assert np.isfinite(r["friction_ratio"]) and r["friction_ratio"] <= 1.0 + 1e-9


def test_method_parameter_runs_the_one_step_method_as_the_python_plant(session):
    """The Integer parameter method = 2 runs the plant's explicit Runge-Kutta pair (plant option method "erk"):
    four of the random RABBIT drops (touchdowns, impacts, stairs) give every output bit for bit as plant.Plant with
    method "erk" driven the same way, and differ from the default method's run; a method outside 0..2 is refused
    (fmi2Error: its declared range)."""
    from fmus.plant_rabbit import declaration as rabbit
    rng = np.random.default_rng(7)
    differs = False
    for case in rabbit.random_cases(rng, 4):
        case.params.pop("init_step", None)
        erk = type(case)(dict(case.params, method=2), case.inputs, case.h, case.start_time)
        got = session.run_case(erk)
        assert got == rabbit.reference(erk)
        differs = differs or got != session.run_case(case)
    assert differs
    with pytest.raises(FMURunError, match=r"fmi2SetInteger returned Error") as exc:
        session.start({"method": 3})
    assert exc.value.status == 3
    session.start({})
    session.step(0.01)
