"""Scenario files: schema errors name the file, the key and what was expected; overrides; FMU resolution."""
import copy
import re
from pathlib import Path

import pytest

from cosim.scenario import ScenarioError, load_scenario
from cosim.wiring import build_plan

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
needs_fmus = pytest.mark.skipif(not (FMUS / "alip_model.fmu").is_file() or not (FMUS / "alip_1step.fmu").is_file(),
                                reason="FMUs not built (cosim fmus build)")
needs_plant_cassie = pytest.mark.skipif(not (FMUS / "plant_cassie.fmu").is_file(),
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


ALIP_TO_CONTROLLER = ["x_c", "y_c", "L_x", "L_y", "t_in_step", "stance"]  # alip_model outputs = alip_1step inputs


def group_doc(*entries):
    d = base_doc()
    d["connections"] = list(entries)
    return d


def connected(sc):
    return [(c["from"], c["to"]) for c in sc.data["connections"]]


def error_of(doc, **kwargs) -> str:
    with pytest.raises(ScenarioError) as info:
        build_plan(load_scenario(doc, **kwargs))
    return str(info.value)


@needs_fmus
def test_a_group_connects_every_output_to_the_input_of_the_same_name():
    sc = load_scenario(group_doc({"from": "alip", "to": "controller"}, {"from": "controller", "to": "alip"}))
    assert connected(sc) == ([(f"alip.{v}", f"controller.{v}") for v in ALIP_TO_CONTROLLER]
                             + [("controller.u_x", "alip.u_x"), ("controller.u_y", "alip.u_y")])
    assert all(c["gain"] == 1.0 and c["offset"] == 0.0 for c in sc.data["connections"])
    assert sc.connection_keys == ["connections[0]"] * 6 + ["connections[1]"] * 2
    build_plan(sc)


@needs_fmus
def test_a_group_expands_to_the_same_plan_as_its_single_connections():
    singles = load_scenario(group_doc(*[{"from": f"alip.{v}", "to": f"controller.{v}"} for v in ALIP_TO_CONTROLLER]))
    group = load_scenario(group_doc({"from": "alip", "to": "controller"}))
    assert group.data == singles.data
    a, b = build_plan(singles), build_plan(group)
    assert a.signal_index == b.signal_index and a.log_names == b.log_names
    assert [v.name for v in a.components["controller"].inputs] == [v.name for v in b.components["controller"].inputs]


@needs_fmus
def test_match_selects_names_rename_maps_them_and_singles_mix_with_groups():
    sc = load_scenario(group_doc({"from": "alip", "to": "controller", "match": "L_*"},
                                 {"from": "alip", "to": "controller", "match": "p_st_x", "rename": {"p_st_x": "x_c"}},
                                 {"from": "terrain", "to": "controller", "gain": 0.5},
                                 {"from": "controller.u_x", "to": "alip.u_x"}))
    assert connected(sc) == [("alip.L_x", "controller.L_x"), ("alip.L_y", "controller.L_y"),
                             ("alip.p_st_x", "controller.x_c"), ("terrain.k_x", "controller.k_x"),
                             ("terrain.k_y", "controller.k_y"), ("terrain.mu", "controller.mu"),
                             ("controller.u_x", "alip.u_x")]
    assert [c["gain"] for c in sc.data["connections"][3:6]] == [0.5, 0.5, 0.5]
    build_plan(sc)


@needs_fmus
def test_an_override_of_a_group_applies_to_its_every_connection():
    sc = load_scenario(group_doc({"from": "terrain", "to": "controller", "match": "k_*"}),
                       sets=["connections.0.gain=0"])
    assert [(c["to"], c["gain"]) for c in sc.data["connections"]] == [("controller.k_x", 0.0),
                                                                       ("controller.k_y", 0.0)]


@needs_fmus
@pytest.mark.parametrize("entries, expected", [
    ([{"from": "alip", "to": "controller", "match": "q_*"}],
     r"<scenario>: key 'connections\[0\]': the group alip -> controller matches nothing: no output of 'alip' "
     r"matching 'q_\*' has an input of the same name \(or its 'rename'\) in 'controller'. Outputs matching: none; "
     r"inputs of 'controller': x_c, y_c, L_x"),
    ([{"from": "controller", "to": "alip", "match": "status"}],
     r"key 'connections\[0\]': the group controller -> alip matches nothing: .* Outputs matching: status; inputs "
     r"of 'alip': u_x, u_y, k_x, k_y"),
    ([{"from": "alip", "to": "controller", "rename": {"Lx": "L_x"}}],
     r"key 'connections\[0\].rename.Lx': 'alip' has no output 'Lx' matching '\*'; did you mean 'L_x'"),
    ([{"from": "alip", "to": "controller", "match": "L_*", "rename": {"x_c": "x_c"}}],
     r"key 'connections\[0\].rename.x_c': 'alip' has no output 'x_c' matching 'L_\*'. Its outputs matching "
     r"'L_\*': L_x, L_y"),
    ([{"from": "alip", "to": "controller", "rename": {"L_x": "Lx"}}],
     r"key 'connections\[0\].rename.L_x': 'controller' has no input 'Lx'; did you mean 'L_x'"),
    ([{"from": "alip", "to": "controller", "rename": {"p_st_x": "x_c"}}],
     r"key 'connections\[0\]': ambiguous group: outputs 'alip.x_c' and 'alip.p_st_x' both match the input "
     r"'controller.x_c'"),
    ([{"from": "alip", "to": "controller"}, {"from": "alip.p_st_x", "to": "controller.x_c"}],
     r"key 'connections\[1\].to': input 'controller.x_c' is already driven by connections\[0\]"),
    ([{"from": "alip", "to": "controller"}, {"from": "alip", "to": "controller", "match": "L_y"}],
     r"key 'connections\[1\].to': input 'controller.L_y' is already driven by connections\[0\]"),
    ([{"from": "alp", "to": "controller"}],
     r"key 'connections\[0\].from': unknown component 'alp'; did you mean 'alip'"),
    ([{"from": "alip", "to": "controller.x_c"}],
     r"key 'connections\[0\].to': expected a component name \(a group connects 'from' = 'alip' to a component"),
    ([{"from": "alip", "to": "terrain"}], r"key 'connections\[0\].to': the terrain is a source"),
    ([{"from": "alip", "to": "controller", "rename": {"x_c": 1}}],
     r"key 'connections\[0\].rename.x_c': expected a string, got an integer 1"),
    ([{"from": "alip.x_c", "to": "controller.x_c", "match": "*"}],
     r"key 'connections\[0\].match': 'match' belongs to a connection group, whose 'from' and 'to' are component "
     r"names; this entry connects the single variable 'alip.x_c'"),
    ([{"from": "alip", "to": "controller", "match": "stance", "gain": 2.0}],
     r"key 'connections\[0\].gain': gain and offset apply to Real connections; 'controller.stance' is Integer"),
])
def test_group_errors_name_the_file_the_entry_and_the_variables(entries, expected):
    assert re.search(expected, error_of(group_doc(*entries))), error_of(group_doc(*entries))


@needs_fmus
def test_scheduling_an_input_driven_by_a_group_names_the_group():
    d = group_doc({"from": "controller", "to": "alip"})
    d["schedule"] = [{"time": 0.5, "set": "alip.u_y", "value": 0.1}]
    assert "key 'schedule[0].set': input 'alip.u_y' is driven by connections[0]" in error_of(d)


def test_every_generated_scenario_file_equals_its_generators_output():
    from experiments.rabbit_scenarios import SCENARIO_DIR, generated_scenarios

    files = generated_scenarios()
    assert len(files) == 32
    stale = [name for name, text in files.items() if (SCENARIO_DIR / name).read_text() != text]
    assert not stale, f"regenerate with `python -m experiments.rabbit_scenarios`: {stale}"


def test_every_generated_cassie_scenario_file_equals_its_generators_output():
    # the generator solves Cassie's static equilibrium on each of the 7 start terrains (about 60 s); that solve is
    # not bitwise reproducible between processes (measured: coordinates differ by 3e-10 in the well-determined
    # directions, by 1e-5 in the neutral ones, a rod's spin about its own axis), so the numbers of a generated
    # file are compared to 1e-4 and everything else exactly
    import re

    from experiments.cassie_scenarios import WALKS, generated_scenarios

    number = re.compile(r"-?\d+\.\d+(?:e-?\d+)?")
    files = generated_scenarios()
    assert len(files) == len(WALKS) + 1 == 17
    stale = []
    for path, text in files.items():
        old = path.read_text()
        a, b = [float(v) for v in number.findall(old)], [float(v) for v in number.findall(text)]
        if number.sub("#", old) != number.sub("#", text) or len(a) != len(b) or \
                any(abs(x - y) > 1e-4 for x, y in zip(a, b)):
            stale.append(str(path))
    assert not stale, f"regenerate with `python -m experiments.cassie_scenarios`: {stale}"


def test_every_schema_key_is_documented_in_the_scenario_reference():
    from cosim import scenario as s

    doc = (ROOT / "docs" / "scenarios.md").read_text()
    tables = {"scenario": s.SCHEMA_SCENARIO, "components.<name>": s.SCHEMA_COMPONENT,
              "connections": s.SCHEMA_CONNECTION | s.SCHEMA_CONNECTION_GROUP, "terrain": s.SCHEMA_TERRAIN,
              "schedule": s.SCHEMA_SCHEDULE, "stop": s.SCHEMA_STOP, "logging": s.SCHEMA_LOGGING, "events": s.SCHEMA_EVENT,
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


def plant_terrain_doc(**component):
    """A scenario with a plant FMU component whose terrain comes from [terrain]: incline to flat, a slippery patch."""
    return {"scenario": {"stop_time": 0.01, "step": 0.001},
            "components": {"plant": {"fmu": str(FMUS / "plant_cassie.fmu"), "terrain_parameters": True,
                                     **component}},
            "terrain": {"patches": [{"x": [-1e9, 2.0], "angle_x_deg": 5.0},
                                    {"x": [2.0, 4.0], "y": [-0.5, 0.5], "z_0": 2.0 * 0.08748866352592401,
                                     "mu": 0.2}]}}


@needs_plant_cassie
def test_terrain_parameters_give_the_plant_the_scenarios_patches():
    sc = load_scenario(plant_terrain_doc())
    got = sc.data["components"]["plant"]["parameters"]
    assert got["terrain_kind"] == 3 and got["n_patches"] == 2
    assert got["patch_0_k_x"] == pytest.approx(0.08748866352592401, abs=1e-15)   # tan 5 deg
    assert got["patch_0_x_min"] == -1e9 and got["patch_0_x_max"] == 2.0
    assert "patch_0_y_min" not in got and "patch_0_k_y" not in got           # lateral keys only where used
    assert (got["patch_1_y_min"], got["patch_1_y_max"], got["patch_1_mu"]) == (-0.5, 0.5, 0.2)
    assert got["patch_1_z_0"] == pytest.approx(0.17497732705184802, abs=1e-15)


@needs_plant_cassie
@pytest.mark.parametrize("change, expected", [
    (lambda d: d["components"]["plant"]["parameters"].update(terrain_kind=1),
     r"components.plant.parameters.terrain_kind.*terrain_parameters = true"),
    (lambda d: d["terrain"]["patches"].extend([{"z_0": 0.0}] * 7),
     r"terrain.patches.*at most 8 patches, got 9"),
    (lambda d: d.update(schedule=[{"time": 0.005, "set": "terrain.patches.1.mu", "value": 0.1}]),
     r"schedule\[0\].set.*fixed at initialisation"),
])
def test_terrain_parameters_conflicts_name_the_key(change, expected):
    d = plant_terrain_doc(parameters={})
    change(d)
    with pytest.raises(ScenarioError, match=expected):
        load_scenario(d)
