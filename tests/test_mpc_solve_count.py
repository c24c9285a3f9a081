"""alip_mpc.fmu solves its QP once per distinct set of inputs (issue 16, defect 3).

The outputs are direct feedthrough: reading them after new inputs solves the MPC. A doStep (or another read) with
the same inputs must reuse that solve bit for bit, and the ``solves`` output counts the solves. The bundled
scenarios that run alip_mpc.fmu must cause exactly one solve per controller step.
"""
import struct
import tomllib

import numpy as np
import pytest

from controllers.alip_mpc import MpcInput
from fmus.alip_mpc_fmu import OUTPUTS, MpcFmu, fmu_params, input_values
from cosim.master import Master
from cosim.scenario import SCENARIO_DIR, load_scenario


def _bits(y: dict) -> dict:
    return {k: struct.pack("<d", float(v)) for k, v in y.items()}


def _input(L_y: float) -> MpcInput:
    return MpcInput(x=np.array([0.02, -0.1, 2.0, L_y]), t_in_step=0.1, stance=1, v_x_des=0.3,
                    terrain=np.tile([0.05, 0.0, 0.8], (8, 1)))


@pytest.mark.parametrize("robot", ["cassie", "digit"])
def test_read_then_do_step_with_the_same_inputs_solves_once(robot):
    with MpcFmu(fmu_params(robot), 4) as fmu:
        s = fmu.session
        n0 = s.get(["solves"])["solves"]
        assert n0 == 1                                      # the solve of fmi2ExitInitializationMode
        for k, L_y in enumerate((8.0, 9.0, 20.0)):          # the last one is hard-infeasible (slack path)
            s.set(input_values(_input(L_y)))
            first = s.get(OUTPUTS + ["solves"])
            again = s.get(OUTPUTS + ["solves"])
            s.call(s.fmu.doStep, k * 0.01, 0.01)
            after = s.get(OUTPUTS + ["solves"])
            assert first["solves"] == again["solves"] == after["solves"] == n0 + k + 1
            assert _bits(first) == _bits(again) == _bits(after)
        assert after["status"] == 1                         # the slack path was exercised
        s.set(input_values(_input(20.0)))                   # setting the same values again: still no solve
        s.call(s.fmu.doStep, 0.03, 0.01)
        assert s.get(["solves"])["solves"] == n0 + 3


def test_a_changed_input_is_solved_and_bad_inputs_keep_their_error():
    with MpcFmu(fmu_params("cassie"), 4) as fmu:
        s = fmu.session
        s.set(input_values(_input(8.0)))
        a = s.get(["u_x", "solves"])
        s.set({"L_y": np.nextafter(8.0, 9.0)})              # one ulp: a different input set
        b = s.get(["u_x", "solves"])
        assert b["solves"] == a["solves"] + 1
        s.set({"mu_0": 0.01})                               # mu_0 <= |k_x_0|: refused with its message
        with pytest.raises(Exception):
            s.get(["u_x"])
        assert any("mu > |k|" in m[2] for m in s.messages)


def _mpc_scenarios():
    """Bundled scenarios that run alip_mpc.fmu, directly or by the --controller swap their comments describe."""
    out = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        raw = tomllib.loads(path.read_text())
        comps = raw.get("components", {})
        mpc = [n for n, c in comps.items() if c.get("fmu", "").endswith("alip_mpc.fmu")]
        if mpc:
            out.append(pytest.param(path.stem, mpc[0], None, id=path.stem))
        elif "alip_mpc.fmu" in path.read_text():
            role, name = next((c["role"], n) for n, c in comps.items() if c.get("role") == "foot_placement")
            out.append(pytest.param(path.stem, name, f"{role}=alip_mpc.fmu", id=f"{path.stem}-swap"))
    return out


@pytest.mark.parametrize("name, comp, swap", _mpc_scenarios())
def test_bundled_scenarios_solve_once_per_controller_step(name, comp, swap):
    stop = 0.5
    sc = load_scenario(name, [f"scenario.stop_time={stop}"], [swap] if swap else [])
    res = Master(sc).run()
    h = sc.data["scenario"]["step"]
    h_ctrl = sc.data["components"][comp].get("step", h)
    n_ctrl = round(stop / h_ctrl)
    solves = res[f"{comp}.solves"]                          # every output is logged
    t = res["time"]
    started = np.ceil(t / h_ctrl - 1e-9)                    # controller steps started before each logged time
    # Initialisation solves for the initial inputs; the master sets the same values before step 0 (the plant has
    # not moved), so step 0 reuses that solve and every later step solves exactly once.
    np.testing.assert_array_equal(solves, np.maximum(started, 1.0))
    assert solves[-1] == n_ctrl
