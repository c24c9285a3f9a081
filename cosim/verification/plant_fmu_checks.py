"""Checks of the plant FMU against the Python plant (``plant.Plant``, pybind11 module over the same C++ core).

- ``plant.fmu.matches_python_plant``: RABBIT dropped from 6 cm onto flat ground under a PD joint controller
  closed through the importer (fmpy, 1 ms communication steps, 0.6 s: touchdowns, impacts, stance), against
  ``plant.Plant`` driven by the same PD law; max |q_fmu - q_py| and |dq_fmu - dq_py| over every step (absolute,
  rad or m and rad/s or m/s). Also requires the same impact count and per-point modes at every step.
"""
from __future__ import annotations

import numpy as np

from cosim.verification.registry import check

DROP_STEPS = 600
DROP_H = 1e-3


def rabbit_drop(n_steps: int = DROP_STEPS, h: float = DROP_H) -> dict:
    """Run the PD-controlled RABBIT drop through plant_rabbit.fmu (fmpy) and plant.Plant; return the errors."""
    import plant

    from fmus import build
    from fmus.plant_rabbit.declaration import COORDS, CONTACTS, JOINTS, Q0, pd_torques
    from fmus.toolchain import harness

    decl, path = build.load_declaration("plant_rabbit"), build.ensure_built("plant_rabbit")
    params = {"rtol": 1e-9, "atol": 1e-10}
    s = harness.FmpySession(path, decl, instance_name="drop")
    py = plant.Plant("rabbit", terrain={"kind": "flat", "mu": 1.0}, rtol=1e-9, atol=1e-10)
    py.set_state(list(Q0), [0.0] * 7)
    err_q = err_u = 0.0
    mismatches = 0
    t = 0.0  # the communication points as the importer forms them (t + h, as FmpySession.step)
    try:
        s.start(params)
        names = [f"q_{c}" for c in COORDS] + [f"qd_{c}" for c in COORDS]
        for k in range(n_steps):
            o = s.get(names)
            q_f = np.array([o[f"q_{c}"] for c in COORDS])
            u_f = np.array([o[f"qd_{c}"] for c in COORDS])
            tau_f = pd_torques(q_f, u_f)
            s.set({f"tau_{j}": t for j, t in zip(JOINTS, tau_f)})
            s.step(h)
            py.set_torques(pd_torques(py.q, py.u))
            py.push("torso", [0.0, 0.0, 0.0])
            t = t + h
            py.advance(t)
            o = s.get(names + [f"mode_{c}" for c in CONTACTS] + ["impact_count"])
            err_q = max(err_q, float(np.max(np.abs(np.array([o[f"q_{c}"] for c in COORDS]) - py.q))))
            err_u = max(err_u, float(np.max(np.abs(np.array([o[f"qd_{c}"] for c in COORDS]) - py.u))))
            modes = py.modes()
            code = {"free": 0, "stick": 1, "slip": 2}
            mismatches += int(o["impact_count"] != py.impact_count)
            mismatches += sum(int(o[f"mode_{c}"] != code[modes[c]]) for c in CONTACTS)
    finally:
        s.close()
    return {"max_q_error": err_q, "max_dq_error": err_u, "mode_or_impact_mismatches": mismatches,
            "impacts": py.impact_count, "final_q": [float(x) for x in py.q], "steps": n_steps, "h": h}


@check("plant.fmu.matches_python_plant", tolerance=1e-12, unit="m|rad, m/s|rad/s")
def matches_python_plant():
    """plant_rabbit.fmu through fmpy reproduces plant.Plant for a PD-controlled RABBIT drop (q and dq)."""
    r = rabbit_drop()
    value = max(r["max_q_error"], r["max_dq_error"])
    if r["mode_or_impact_mismatches"]:
        value = float("inf")
    if r["impacts"] < 1:  # the drop must land, or the check would not cover the events
        value = float("inf")
    return value, r
