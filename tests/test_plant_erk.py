"""The plant's one-step method (option method = "erk": ARKODE's explicit Runge-Kutta pairs, docs/plant.md "A
one-step method"): accuracy against a tight CVODE run, event location, continuation at every input, snapshots,
counters and option errors."""
import math

import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from cosim.benchmarks.plant_bench import rabbit_walk  # noqa: E402

TIGHT = {"method": "adams", "rtol": 1e-11, "atol": 1e-12, "continue_tol": 0.0}


def _rabbit(seconds, **opt):
    """RABBIT's benchmark run (landing, stance, foot lifts: touchdowns, impacts and lift-offs) with 1 ms inputs:
    the plant, q after every input, and the contact events (time, kind, contact)."""
    qs = []
    p = rabbit_walk(seconds, on_step=lambda p: qs.append(p.q.copy()), **opt)
    events = [(e.t, e.kind, e.contact) for e in p.event_log if e.kind in ("touchdown", "impact", "liftoff")]
    return p, np.array(qs), events


@pytest.mark.parametrize("table", ["dp5", "bs3"])
def test_erk_reproduces_the_tight_reference_trajectory_and_its_events(table):
    """0.8 s of RABBIT's benchmark run (two touchdowns with impacts, lift-offs) at the default rtol 1e-8 / atol
    1e-9: q stays within 5e-8 (m or rad) of an rtol 1e-11 CVODE run at every 1 ms sample (measured 5.9e-9 for
    both pairs; CVODE Adams at the default tolerances 5.9e-7), and every touchdown is located within 5e-9 s of
    the reference's (measured 1.7e-9 s)."""
    _, q_ref, ev_ref = _rabbit(0.8, **TIGHT)
    p, q, ev = _rabbit(0.8, method="erk", erk_table=table)
    assert np.max(np.abs(q - q_ref)) < 5e-8
    td = lambda evs: [(t, c) for t, k, c in evs if k == "touchdown"]
    # the reference's touchdowns are found in order (bs3 adds a grazing re-touchdown 1.6e-7 s after a lift-off)
    ref_td = td(ev_ref)
    assert len(ref_td) >= 3
    for t_ref, c in ref_td:
        assert min(abs(t - t_ref) for t, cc in td(ev) if cc == c) < 5e-9
    if table == "dp5":
        assert [(k, c) for _, k, c in ev] == [(k, c) for _, k, c in ev_ref]


def test_erk_continues_every_input_counts_its_guards_and_restores_bit_identically():
    """Method erk continues at its step size after every input (continue_tol is a CVODE estimate; erk needs
    none): RABBIT in flight under torques that jump by 1-2 N m every 1 ms continues all 199 later inputs where
    CVODE restarts all of them, at fewer right-hand sides; the guards are counted (one at least per step); a
    saving plant and a restored one continue bit-identically through a landing; continue_tol = 0 restarts at
    every input."""
    q0 = [0.0, 0.9, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2]
    jumpy = lambda t, k: [5.0 * math.sin(30 * t), -3.0, 2.0 + k % 3, 1.0]

    def run(p, k0, n, save_at=None):
        snap = None
        for k in range(k0, k0 + n):
            p.set_torques(jumpy(p.t, k))
            if k == save_at:
                snap = p.save()
            p.advance(p.t + 1e-3)
        return snap

    stats = {}
    for name, opt in (("erk", {"method": "erk"}), ("adams", {}), ("erk restarted", {"method": "erk",
                                                                                    "continue_tol": 0})):
        p = plant.Plant("rabbit", **opt)
        p.set_state([0.0, 1.5] + q0[2:], np.zeros(7))
        run(p, 0, 200)
        assert p.impact_count == 0
        stats[name] = p.core.integrator_stats()
    assert stats["erk"]["continuations"] == 199 and stats["erk"]["reinits"] == 1
    assert stats["adams"]["continuations"] == 0 and stats["erk restarted"]["continuations"] == 0
    assert stats["erk restarted"]["reinits"] == 200
    assert stats["erk"]["rhs_evals"] < stats["adams"]["rhs_evals"]
    assert stats["erk"]["root_evals"] >= stats["erk"]["steps"] >= 200
    a = plant.Plant("rabbit", method="erk")
    a.set_state(q0, np.zeros(7))
    snap = run(a, 0, 400, save_at=50)  # lands at about 0.1 s
    assert a.impact_count > 0
    b = plant.Plant("rabbit", method="erk")
    b.restore(snap)
    run(b, 50, 350)
    assert np.array_equal(b.q, a.q) and np.array_equal(b.u, a.u) and b.impact_count == a.impact_count


def test_bad_integrator_options_name_the_option():
    with pytest.raises(ValueError, match=r"method 'rk4' unknown; valid: adams, bdf, erk"):
        plant.Plant("rabbit", method="rk4")
    with pytest.raises(ValueError, match=r"erk_table 'rk4' unknown; valid: bs3, dp5, verner6, fehlberg8"):
        plant.Plant("rabbit", method="erk", erk_table="rk4")
