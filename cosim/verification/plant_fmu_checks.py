"""Checks of the plant FMU against the Python plant (``plant.Plant``, pybind11 module over the same C++ core).

- ``plant.fmu.matches_python_plant``: RABBIT dropped from 6 cm onto flat ground under a PD joint controller
  closed through the importer (fmpy, 1 ms communication steps, 0.6 s: touchdowns, impacts, stance), against
  ``plant.Plant`` driven by the same PD law; max |q_fmu - q_py| and |dq_fmu - dq_py| over every step (absolute,
  rad or m and rad/s or m/s). Also requires the same impact count and per-point modes at every step.
- ``plant.fmu.cassie_matches_python_plant``, ``plant.fmu.digit_matches_python_plant``: the same for the 3D plant
  FMUs, dropped at 0.5 m/s from 1 cm above flat ground under a joint PD law on every motor (40 ms, 1 ms steps).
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


# ---- the 3D plant FMUs in a closed loop ------------------------------------------------------------------

PD_3D_STEPS = 40
PD_3D_H = 1e-3


def pd_drop_3d(robot: str, n_steps: int = PD_3D_STEPS, h: float = PD_3D_H, kp: float = 300.0,
               kd: float = 10.0) -> dict:
    """``plant_<robot>.fmu`` (fmpy, ``h`` communication steps) from its default state (the reference pose 1 cm
    above flat ground) falling at 0.5 m/s, under a joint PD law toward the initial posture on every motor closed
    through the importer, against ``plant.Plant`` driven by the same law; max errors over every step."""
    import plant

    from fmus import build
    from fmus.plant_common.plant_fmu import MODE_CODE, sanitise
    from fmus.toolchain import harness

    name = f"plant_{robot}"
    decl, path = build.load_declaration(name), build.ensure_built(name)
    opts = {"rtol": 1e-9, "atol": 1e-10}
    py = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0}, **opts)
    qn, un = py.coordinate_names, list(py.core.speed_names)
    q0 = np.array([decl.var(f"q0_{sanitise(c)}").start for c in qn])
    u0 = np.zeros(len(un))
    u0[un.index("vz")] = -0.5
    py.set_state(q0, u0)
    iq = [qn.index(j) for j in py.actuated_joints]
    iu = [un.index(j) for j in py.actuated_joints]
    taus = [f"tau_{sanitise(j)}" for j in py.actuated_joints]
    q_names = [f"q_{sanitise(c)}" for c in qn]
    u_names = [f"qd_{sanitise(c)}" for c in un]
    m_names = [f"mode_{sanitise(c)}" for c in py.contact_names]

    def pd(q, u):
        return kp * (q0[iq] - q[iq]) - kd * u[iu]

    s = harness.FmpySession(path, decl, instance_name="pd3d")
    err_q = err_u = 0.0
    mismatches = 0
    t = 0.0
    try:
        s.start({**opts, "qd0_vz": -0.5})
        for _ in range(n_steps):
            o = s.get(q_names + u_names)
            tau = pd(np.array([o[n] for n in q_names]), np.array([o[n] for n in u_names]))
            s.set(dict(zip(taus, (float(x) for x in tau))))
            s.step(h)
            py.set_torques(pd(py.q, py.u))
            py.push(py.body_names[0], [0.0, 0.0, 0.0])
            t = t + h
            py.advance(t)
            o = s.get(q_names + u_names + m_names + ["impact_count"])
            err_q = max(err_q, float(np.max(np.abs(np.array([o[n] for n in q_names]) - py.q))))
            err_u = max(err_u, float(np.max(np.abs(np.array([o[n] for n in u_names]) - py.u))))
            modes = py.modes()
            mismatches += int(o["impact_count"] != py.impact_count)
            mismatches += sum(int(o[m] != MODE_CODE[modes[c]]) for m, c in zip(m_names, py.contact_names))
    finally:
        s.close()
    return {"max_q_error": err_q, "max_dq_error": err_u, "mode_or_impact_mismatches": mismatches,
            "impacts": py.impact_count, "contacts_at_end": sum(m != "free" for m in py.modes().values()),
            "steps": n_steps, "h": h}


def _pd_3d_value(robot: str):
    r = pd_drop_3d(robot)
    value = max(r["max_q_error"], r["max_dq_error"])
    if r["mode_or_impact_mismatches"] or r["impacts"] < 1:  # must land, or the events are not covered
        value = float("inf")
    return value, r


@check("plant.fmu.cassie_matches_python_plant", tolerance=1e-12, unit="m|rad, m/s|rad/s")
def cassie_matches_python_plant():
    """plant_cassie.fmu through fmpy reproduces plant.Plant for a PD-controlled Cassie drop (40 ms, 1 ms steps,
    touchdown and stance on the heels): max |q_fmu - q_py|, |dq_fmu - dq_py|."""
    return _pd_3d_value("cassie")


@check("plant.fmu.digit_matches_python_plant", tolerance=1e-12, unit="m|rad, m/s|rad/s")
def digit_matches_python_plant():
    """plant_digit.fmu through fmpy reproduces plant.Plant for a PD-controlled Digit drop (40 ms, 1 ms steps,
    touchdown on the sole corners): max |q_fmu - q_py|, |dq_fmu - dq_py|."""
    return _pd_3d_value("digit")
