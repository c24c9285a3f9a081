"""Scenario files: schema errors name the file, the key and what was expected; overrides; FMU resolution."""
import copy
from pathlib import Path

import pytest

from cosim.scenario import ScenarioError, load_scenario
from cosim.wiring import build_plan

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
needs_fmus = pytest.mark.skipif(not (FMUS / "alip_model.fmu").is_file() or not (FMUS / "alip_1step.fmu").is_file(),
                                reason="FMUs not built (cosim fmus build)")


def base_doc():
    return {
        "scenario": {"stop_time": 1.0, "step": 0.01},
        "components": {"alip": {"fmu": str(FMUS / "alip_model.fmu")},
                       "controller": {"fmu": str(FMUS / "alip_1step.fmu"), "role": "foot_placement"}},
        "connections": [{"from": "alip.x_c", "to": "controller.x_c"},
                        {"from": "controller.u_x", "to": "alip.u_x"}],
    }


def with_(change):
    d = base_doc()
    change(d)
    return d


@needs_fmus
def test_a_valid_document_loads_with_defaults_filled_in():
    sc = load_scenario(base_doc())
    assert sc.settings["algorithm"] == "gauss-seidel"
    assert sc.settings["order"] == ["alip", "controller"]
    assert sc.components["alip"]["role"] == "alip" and sc.components["alip"]["decimation"] == 1
    assert sc.data["logging"]["interval"] == pytest.approx(0.01)
    assert sc.patches()[0].mu == 1.0


@needs_fmus
@pytest.mark.parametrize("change, key, expected", [
    (lambda d: d["scenario"].pop("step"), "scenario.step", "missing"),
    (lambda d: d["scenario"].update(step=0), "scenario.step", "expected a positive number, got 0"),
    (lambda d: d["scenario"].update(stop_tme=3), "scenario.stop_tme", "did you mean 'stop_time'"),
    (lambda d: d["components"]["alip"].update(step=0.015), "components.alip.step", "integer multiple"),
    (lambda d: d["connections"].append({"from": "alip.x_c"}), "connections[2].to", "missing"),
    (lambda d: d["connections"].append({"from": "terrain.slope", "to": "alip.k_x"}), "connections[2].from",
     "terrain has no output 'slope'"),
    (lambda d: d.update(terrain={"patches": [{"k_x": 0.1, "angle_x_deg": 5}]}), "terrain.patches[0].k_x",
     "either k_x or angle_x_deg"),
    (lambda d: d.update(stop=[{"signal": "alip.x_c", "below": "low"}]), "stop[0].below", "expected a number"),
    (lambda d: d.update(events=[{"signal": "alip.stance", "kind": "impakt"}]), "events[0].kind",
     "did you mean 'impact'"),
    (lambda d: d["scenario"].update(order=["alip"]), "scenario.order", "missing ['controller']"),
])
def test_schema_errors_name_the_key_and_what_was_expected(change, key, expected):
    with pytest.raises(ScenarioError, match=r"<scenario>: key '" + key.replace("[", r"\[").replace("]", r"\]")
                       + r"': .*" + expected.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")):
        build_plan(load_scenario(with_(change)))


@needs_fmus
def test_unknown_fmu_variable_lists_the_closest_names():
    d = with_(lambda d: d["connections"].append({"from": "alip.Lx", "to": "controller.L_x"}))
    with pytest.raises(ScenarioError, match=r"has no variable 'Lx'; closest: L_x"):
        build_plan(load_scenario(d))


@needs_fmus
def test_integer_to_real_connection_is_a_type_mismatch():
    d = with_(lambda d: d["connections"].append({"from": "alip.impact_count", "to": "controller.y_c"}))
    with pytest.raises(ScenarioError, match=r"type mismatch: 'alip.impact_count' is Integer but 'controller.y_c' "
                                            r"is Real"):
        build_plan(load_scenario(d))


@needs_fmus
def test_gain_on_an_integer_connection_is_refused():
    d = with_(lambda d: d["connections"].append({"from": "alip.stance", "to": "controller.stance", "gain": 2.0}))
    with pytest.raises(ScenarioError, match=r"gain and offset apply to Real connections"):
        build_plan(load_scenario(d))


@needs_fmus
def test_scheduling_a_connected_input_is_refused():
    d = with_(lambda d: d.update(schedule=[{"time": 0.5, "set": "alip.u_x", "value": 0.1}]))
    with pytest.raises(ScenarioError, match=r"schedule\[0\].set': input 'alip.u_x' is driven by connections\[1\]"):
        load_scenario(d)


@needs_fmus
def test_set_overrides_by_path_and_by_shorthand():
    sc = load_scenario(base_doc(), sets=["scenario.stop_time=2.5", "alip.z_H=0.9", "stop_time=3",
                                         "terrain.patches.0.mu=0.4", ("components.controller.parameters.W", 0.3)])
    assert sc.settings["stop_time"] == 3.0
    assert sc.components["alip"]["parameters"]["z_H"] == 0.9
    assert sc.components["controller"]["parameters"]["W"] == 0.3
    assert sc.patches()[0].mu == 0.4
    assert len(sc.overrides) == 5


@needs_fmus
def test_a_bad_override_key_names_the_key():
    with pytest.raises(ScenarioError, match=r"--set nosuch.x: expected a key path"):
        load_scenario(base_doc(), sets=["nosuch.x=1"])
    with pytest.raises(ScenarioError, match=r"--set 'scenario': expected key=value"):
        load_scenario(base_doc(), sets=["scenario"])


@needs_fmus
def test_controller_swap_replaces_the_fmu_of_the_role_and_is_recorded():
    sc = load_scenario(base_doc(), controllers=[f"foot_placement={FMUS / 'impact_map.fmu'}"])
    assert Path(sc.components["controller"]["fmu"]) == (FMUS / "impact_map.fmu").resolve()
    assert any("controller foot_placement=" in o for o in sc.overrides)
    # the wiring is checked against the new FMU, whose u_x is an input
    with pytest.raises(ScenarioError, match=r"connections\[1\].from': 'controller.u_x' has causality 'input'; "
                                            r"expected an output"):
        build_plan(sc)


@needs_fmus
def test_swapping_an_unknown_role_lists_the_roles():
    with pytest.raises(ScenarioError, match=r"no component plays role 'foot_placment'; did you mean "
                                            r"'foot_placement'\? Roles: alip, foot_placement"):
        load_scenario(base_doc(), controllers=["foot_placment=alip_1step.fmu"])


def test_bundled_scenario_names_and_unknown_names():
    assert load_scenario  # import works without FMUs
    with pytest.raises(ScenarioError, match=r"no bundled scenario of that name; did you mean "
                                            r"'alip_closed_loop_flat'"):
        load_scenario("alip_closed_loop_fla")


@needs_fmus
def test_reloading_a_loaded_scenario_keeps_its_overrides():
    sc = load_scenario(base_doc(), sets=["stop_time=2"])
    again = load_scenario(sc, sets=["alip.z_H=0.7"])
    assert again.settings["stop_time"] == 2.0 and again.components["alip"]["parameters"]["z_H"] == 0.7
    assert sc.components["alip"]["parameters"] == {}  # the original is not modified
    assert copy.deepcopy(again.data) == again.data


def test_every_schema_key_is_documented_in_the_scenario_reference():
    from cosim import scenario as s

    doc = (ROOT / "docs" / "scenarios.md").read_text()
    tables = {"scenario": s.SCHEMA_SCENARIO, "components.<name>": s.SCHEMA_COMPONENT,
              "connections": s.SCHEMA_CONNECTION, "terrain": s.SCHEMA_TERRAIN, "schedule": s.SCHEMA_SCHEDULE,
              "stop": s.SCHEMA_STOP, "logging": s.SCHEMA_LOGGING, "events": s.SCHEMA_EVENT,
              "metrics": s.SCHEMA_METRICS, "terrain.patches": s.SCHEMA_PATCH, "signals": s.SCHEMA_DERIVED}
    missing = [f"{t}.{k}" for t, schema in tables.items() for k in schema if f"`{k}`" not in doc]
    assert not missing, f"undocumented keys in docs/scenarios.md: {missing}"
    assert all(f"`{t}`" in doc for t in s.EVENT_KINDS)


def test_unit_conversion_uses_the_fmus_unit_definitions():
    from types import SimpleNamespace as NS

    from cosim.wiring import unit_conversion

    def base(factor=1.0, offset=0.0, **dims):
        d = {k: 0 for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")} | dims
        return NS(**d, factor=factor, offset=offset)

    def info(*units):
        return NS(md=NS(unitDefinitions=[NS(name=n, baseUnit=b) for n, b in units]))

    deg = ("deg", base(factor=0.017453292519943295, rad=1))
    rad = ("rad", base(rad=1))
    deg_c = ("degC", base(offset=273.15, K=1))
    kelvin = ("K", base(K=1))
    var = lambda u: NS(unit=u, declaredType=None)  # noqa: E731
    f, o, _ = unit_conversion(info(deg), var("deg"), info(rad), var("rad"))
    assert f * 90.0 + o == pytest.approx(1.5707963267948966, rel=1e-15)
    f, o, _ = unit_conversion(info(deg_c), var("degC"), info(kelvin), var("K"))
    assert f * 20.0 + o == pytest.approx(293.15, rel=1e-15)
    assert unit_conversion(info(rad), var("rad"), info(rad), var(None))[:2] == (1.0, 0.0)
    with pytest.raises(ValueError, match="'deg' and 'K' have different dimensions"):
        unit_conversion(info(deg), var("deg"), info(kelvin), var("K"))
