"""Stepping semantics of the master (Gauss-Seidel vs Jacobi, multi-rate, schedules, stop rules, events) and
the results folder, on the algebraic impact_map.fmu (x_c_plus = x_c - u_x) and the ALIP closed loop."""
import math
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.master import SimulationError
from cosim.results import read_events, read_metrics, read_timeseries
from cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
pytestmark = pytest.mark.skipif(not all((FMUS / f).is_file() for f in ("impact_map.fmu", "alip_model.fmu",
                                                                        "alip_1step.fmu")),
                                reason="FMUs not built (cosim fmus build)")
H = 0.01


def chain(algorithm="gauss-seidel", order=("a", "b"), b_step=H, schedule_time=0.05, **extra):
    """a -> b: b.x_c = a.x_c_plus; a.x_c is stepped from 0 to 1 at ``schedule_time``."""
    doc = {
        "scenario": {"stop_time": 0.2, "step": H, "algorithm": algorithm, "order": list(order)},
        "components": {"a": {"fmu": str(FMUS / "impact_map.fmu")},
                       "b": {"fmu": str(FMUS / "impact_map.fmu"), "step": b_step}},
        "connections": [{"from": "a.x_c_plus", "to": "b.x_c"}],
        "schedule": [{"time": schedule_time, "set": "a.x_c", "value": 1.0}],
        "logging": {"interval": H, "variables": ["a.x_c_plus", "b.x_c_plus"]},
    }
    doc.update(extra)
    return doc


def first_time(r, name, value=1.0):
    i = int(np.argmax(np.isclose(r[name], value)))
    assert np.isclose(r[name][i], value), f"{name} never reached {value}"
    return r.time[i]


@pytest.mark.parametrize("algorithm, order, lag_steps", [
    ("gauss-seidel", ("a", "b"), 0),  # b steps after a within the same base step and sees its new output
    ("gauss-seidel", ("b", "a"), 1),  # b steps first: it sees a's output one step later
    ("jacobi", ("a", "b"), 1),        # everyone reads the outputs of the previous communication point
])
def test_coupling_algorithm_sets_the_delay_between_components(algorithm, order, lag_steps):
    r = cosim.run(chain(algorithm, order), out=False)
    t_a, t_b = first_time(r, "a.x_c_plus"), first_time(r, "b.x_c_plus")
    assert t_a == pytest.approx(0.06, abs=1e-12)  # set at t = 0.05, visible after the step to 0.06
    assert (t_b - t_a) / H == pytest.approx(lag_steps, abs=1e-9)


@pytest.mark.parametrize("schedule_time, lag_steps", [(0.04, 0), (0.05, 1)])
def test_a_slow_component_reads_its_inputs_only_at_its_own_steps(schedule_time, lag_steps):
    # b steps every 2 base steps (n even); the change at n = 5 waits for n = 6, the one at n = 4 does not
    r = cosim.run(chain(b_step=2 * H, schedule_time=schedule_time), out=False)
    t_a, t_b = first_time(r, "a.x_c_plus"), first_time(r, "b.x_c_plus")
    assert (t_b - t_a) / H == pytest.approx(lag_steps, abs=1e-9)
    # the communication points of the slow FMU were accepted (the FMU checks t against its own time)
    assert r.metrics["complete"] and r.time[-1] == pytest.approx(0.2, abs=1e-12)


def test_logged_times_are_t0_plus_n_h_without_drift():
    doc = chain()
    doc["scenario"].update(stop_time=50.0, step=0.001)
    doc["logging"]["interval"] = 0.1
    doc["schedule"] = []
    r = cosim.run(doc, out=False)
    assert np.array_equal(r.time, np.array([n * 100 * 0.001 for n in range(501)]))  # exact, not accumulated


def test_a_timed_push_is_restored_after_its_duration():
    doc = chain(schedule=[{"time": 0.03, "set": "a.u_x", "value": 0.5, "duration": 0.02}])
    r = cosim.run(doc, out=False)
    x = r["a.x_c_plus"]
    pushed = np.isclose(x, -0.5)
    assert np.allclose(r.time[pushed], [0.04, 0.05])
    kinds = [(e["kind"], e["source"], round(e["time"], 9)) for e in r.events]
    assert ("schedule", "a.u_x", 0.03) in kinds and ("schedule", "a.u_x", 0.05) in kinds


def test_a_fall_rule_stops_the_run_and_is_reported():
    doc = chain(stop=[{"signal": "b.x_c_plus", "above": 0.5, "reason": "b too high"}])
    r = cosim.run(doc, out=False)
    m = r.metrics
    assert m["fell"] and not m["complete"]
    assert m["fell_time"] == pytest.approx(0.06) and r.time[-1] == pytest.approx(0.06)
    assert "stop rule: b too high" in m["stop_reason"]
    assert [e["kind"] for e in r.events].count("stop") == 1


def test_a_rule_that_is_not_a_fall_ends_the_run_normally():
    doc = chain(stop=[{"signal": "b.x_c_plus", "above": 0.5, "fall": False}])
    m = cosim.run(doc, out=False).metrics
    assert m["complete"] and not m["fell"] and m["fell_time"] is None


def test_watched_signals_are_logged_as_events_of_their_kind():
    doc = chain(events=[{"signal": "a.x_c_plus", "kind": "mode"}])
    r = cosim.run(doc, out=False)
    modes = [e for e in r.events if e["kind"] == "mode"]
    assert len(modes) == 1 and modes[0]["time"] == pytest.approx(0.06) and modes[0]["value"] == 1.0
    assert r.metrics["mode_changes"] == 1


def test_an_equals_watch_logs_only_changes_to_its_value():
    doc = chain(schedule=[{"time": 0.05, "set": "a.x_c", "value": 1.0}, {"time": 0.1, "set": "a.x_c", "value": 2.0},
                          {"time": 0.15, "set": "a.x_c", "value": 1.0}],
                events=[{"signal": "a.x_c_plus", "kind": "slip", "on": "equals", "value": 1.0}])
    r = cosim.run(doc, out=False)
    assert [round(e["time"], 9) for e in r.events if e["kind"] == "slip"] == [0.06, 0.16]
    assert r.metrics["slip_events"] == 2


def test_gain_and_offset_are_applied_to_real_connections():
    doc = chain()
    doc["connections"][0].update(gain=-2.0, offset=0.25)
    r = cosim.run(doc, out=False)
    assert r["b.x_c_plus"][-1] == pytest.approx(-2.0 * 1.0 + 0.25, abs=1e-15)


def test_derived_signals_and_terrain_outputs():
    doc = chain(signals={"twice": {"signal": "a.x_c_plus", "gain": 2.0}},
                terrain={"patches": [{"angle_y_deg": 5.0, "mu": 0.7}]},
                connections=[{"from": "a.x_c_plus", "to": "b.x_c"}, {"from": "terrain.k_y", "to": "b.k_y"}])
    doc["schedule"].append({"time": 0.1, "set": "terrain.mu", "value": 0.2})
    r = cosim.run(doc, out=False)
    assert r["signals.twice"][-1] == pytest.approx(2.0)
    assert r["terrain.k_y"][0] == pytest.approx(math.tan(math.radians(5.0)), rel=1e-15)
    mu = r["terrain.mu"]
    assert mu[r.time < 0.1 - 1e-9].max() == 0.7 and mu[-1] == 0.2


def test_results_folder_is_complete_and_the_resolved_scenario_runs_again(tmp_path):
    out = tmp_path / "run"
    r = cosim.run("alip_closed_loop_flat", out=out, stop_time=2.0)
    for name in ("timeseries.csv", "events.csv", "metrics.json", "scenario.resolved.toml", "fmus.json",
                 "plots/alip_states.png", "plots/foot_placement.png", "plots/velocity.png"):
        assert (out / name).is_file(), name
    names, data = read_timeseries(out)
    assert names[1:] == r.names and np.array_equal(data[:, 0], r.time)
    assert np.array_equal(data[:, 1:], r.values)  # %.17g round-trips doubles exactly
    assert read_metrics(out)["impacts"] == len([e for e in read_events(out) if e["kind"] == "impact"]) == 6
    again = load_scenario(out / "scenario.resolved.toml")
    assert again.data == load_scenario("alip_closed_loop_flat", ["stop_time=2.0"]).data
    r2 = cosim.run(again, out=False)
    assert np.array_equal(r2.values, r.values)


def test_a_failing_fmu_leaves_partial_results_and_the_reason(tmp_path):
    out = tmp_path / "run"
    doc = {"scenario": {"stop_time": 1.0, "step": H},
           "components": {"c": {"fmu": str(FMUS / "alip_1step.fmu")}},
           "schedule": [{"time": 0.5, "set": "c.t_in_step", "value": -1.0}]}
    with pytest.raises(SimulationError, match=r"the run failed at t = 0.5000 s: .*t_in_step.*partial results"):
        cosim.run(doc, out=out)
    m = read_metrics(out)
    assert m["complete"] is False and m["stop_reason"].startswith("error at t = 0.5000 s")
    names, data = read_timeseries(out)
    assert data[-1, 0] == pytest.approx(0.5) and data.shape[0] == 51  # every row up to the failing step


def test_python_api_shorthand_overrides():
    r = cosim.run("alip_closed_loop_flat", out=False, stop_time=1.5, controller__v_x_des=0.3,
                  set={"metrics.settle_time": 0.0})
    assert r.time[-1] == pytest.approx(1.5)
    assert r["controller.v_x_des"][0] == 0.3
    assert r.metrics["velocity_tracking_error"]["samples"] == 301  # every base step (5 ms) from t = 0
    assert r.metrics["overrides"] and not r.metrics["fell"]


#: Bundled scenarios that end before 1.5 s, with what they show (measured on main, session 8). The ALIP-1step
#: baseline of R2, told flat ground in placement and virtual constraints, asks for a foot placement outside the
#: walking law's input range in its second step: the thesis's own result (Fig 3.4b: the 1-step fails on 11 deg).
EXPECTED_EARLY_STOP = {
    "cassie_r2_lateral_slope11_1step": r"the run failed at t = 0\.5720 s: .*'u_y' = .* out of its range"}
#: Bundled scenarios that fall before 1.5 s although the thesis's controller walks them (known failures of the
#: walking issue; strict: the test fails once they walk).
KNOWN_EARLY_FALL = {"cassie_r5_lateral_slope22": "issue 19: 0.3 m/s sideways up 22 deg falls at 1.253 s "
                                                 "(walking.cassie.r5_steep)"}


@pytest.mark.parametrize("path", sorted((ROOT / "cosim" / "scenarios").glob("*.toml")), ids=lambda p: p.stem)
def test_every_bundled_scenario_runs_without_falling(path, request):
    import tomllib

    with open(path, "rb") as fh:
        missing = [c["fmu"] for c in tomllib.load(fh)["components"].values() if not (FMUS / c["fmu"]).is_file()]
    if missing:
        pytest.skip(f"FMUs not built: {missing}")
    if path.stem in EXPECTED_EARLY_STOP:
        with pytest.raises(SimulationError, match=EXPECTED_EARLY_STOP[path.stem]):
            cosim.run(path, out=False, stop_time=1.5)
        return
    if path.stem in KNOWN_EARLY_FALL:
        request.applymarker(pytest.mark.xfail(strict=True, reason=KNOWN_EARLY_FALL[path.stem]))
    r = cosim.run(path, out=False, stop_time=1.5)
    assert r.metrics["complete"] and not r.metrics["fell"], r.metrics["stop_reason"]
    assert r.time[-1] == pytest.approx(1.5)


@pytest.mark.parametrize("path", sorted((ROOT / "cosim" / "scenarios" / "sweeps").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_every_bundled_sweep_loads(path):
    from cosim.sweep import load_sweep

    sw = load_sweep(path)
    assert len(sw.runs) >= 2 and len({r.run_id for r in sw.runs}) == len(sw.runs)


@pytest.mark.skipif(not (FMUS / "plant_rabbit.fmu").is_file() or not (FMUS / "joint_pd.fmu").is_file(),
                    reason="plant_rabbit.fmu / joint_pd.fmu not built")
def test_rabbit_drop_lands_and_logs_its_contact_events(tmp_path):
    r = cosim.run("rabbit_drop", out=tmp_path / "run", stop_time=1.0)
    touchdown = min(e["time"] for e in r.events if e["kind"] == "impact")
    # free fall from rest until the first touchdown: the CoM drops g t^2 / 2 (rtol 1e-3: the plant's
    # integration and its initial contact projection, not the master, set the last digits)
    com_z = r["plant.com_z"]
    before = (r.time > 0.02) & (r.time < touchdown - 0.01)
    assert before.sum() > 10
    drop = com_z[0] - com_z[before]
    assert np.allclose(drop, 0.5 * 9.81 * r.time[before] ** 2, rtol=1e-3)
    # touchdown, impacts, contact mode changes in the event log; the robot stays up
    assert r.metrics["impacts"] >= 2
    assert {e["source"] for e in r.events if e["kind"] == "mode"} >= {"mode_right_foot", "mode_left_foot"}
    assert not r.metrics["fell"] and com_z[-1] > 0.6
    assert r.metrics["worst_friction_ratio"] is not None
    for name in ("torques.png", "friction.png", "com_height.png", "joints.png"):
        assert (tmp_path / "run" / "plots" / name).is_file()
