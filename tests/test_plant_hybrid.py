"""Properties of the hybrid plant beyond the registered checks: import from anywhere, events and modes,
terrain features, pushes, simultaneous impacts, closed chains and springs."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "plant"


def test_module_imports_from_another_directory(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", "import plant, plant._plant; print(plant.Plant('rabbit').nq)"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "7"


def test_rabbit_landing_logs_touchdown_impact_and_stance():
    p = plant.Plant("rabbit")
    p.set_state([0.0, 0.9, 0.0, math.pi - 0.2, 0.2, math.pi + 0.2, 0.2], np.zeros(7))
    ev = p.advance(0.5)
    kinds = [e.kind for e in ev]
    assert "touchdown" in kinds and "impact" in kinds
    assert p.impact_count >= 1
    out = p.outputs()
    assert out["stance_contact"] in ("right_foot", "left_foot")
    # feet in contact carry the weight-ish normal forces, pointing up
    f = sum(out["forces"].values())
    assert f[2] > 0


def test_friction_change_at_a_time_starts_slip_then():
    a, t_change = 0.3, 0.4
    terrain = {"kind": "slope", "k_x": math.tan(a), "mu": 0.8, "friction_change": [{"time": t_change, "mu": 0.1}]}
    p = plant.Plant("block", terrain=terrain, rtol=1e-10, atol=1e-12)
    p.set_state([0, 0, 0], [0, 0, 0])
    assert p.modes()["bottom"] == "stick"
    ev = p.advance(1.0)
    fc = [e for e in ev if e.kind == "friction_change"]
    sl = [e for e in ev if e.kind == "stick_to_slip"]
    assert len(fc) == 1 and fc[0].t == pytest.approx(t_change, abs=1e-12)
    assert sl and sl[0].t == pytest.approx(t_change, abs=1e-12)
    assert p.modes()["bottom"] == "slip"


def test_ball_lands_on_the_tread_of_stairs():
    terrain = {"kind": "stairs", "rise": 0.1, "run": 0.3, "count": 3, "direction": "up", "start_x": 0.0}
    spec = plant.load_robot("bouncing_ball")
    spec.contacts[0].restitution = 0.0
    p = plant.Plant(spec, terrain=terrain)
    p.set_state([0.45, 1.0, 0.0], [0.0, 0.0, 0.0])  # above the second tread, height 0.2 m
    p.advance(1.0)
    assert p.modes()["bottom"] == "stick"
    assert p.q[1] == pytest.approx(0.2, abs=1e-8)


def test_push_changes_momentum_by_the_impulse():
    p = plant.Plant("rabbit")
    for c in p.contact_names:
        p.set_contact_enabled(c, False)
    p.set_state([0.0, 1.0, 0.0, math.pi, 0.0, math.pi, 0.0], np.zeros(7))
    m = p.total_mass
    p.push("torso", force=[50.0, 0.0, 0.0], point=[0.0, 0.0, 0.24])
    p.advance(0.2)
    assert p.com_velocity()[0] * m == pytest.approx(50.0 * 0.2, rel=1e-8)


def test_simultaneous_impact_of_two_points_sticks_both():
    # a bar-shaped body (rimless wheel hub with two spokes touching at once: pitch chosen symmetric)
    p = plant.Plant("rimless_wheel", terrain={"kind": "flat", "mu": 5.0})
    a = math.pi / 8
    # spokes 0 and 1 at -a and +a... rotate so spokes 0 and 1 are symmetric about the vertical
    q = np.array([0.0, math.cos(a) + 0.05, a])
    p.set_state(q, np.zeros(3))
    ev = p.advance(0.2, stop_on=["impact"])
    imp = {e.contact for e in ev if e.kind == "impact"}
    assert len(imp) == 2


def _four_bar_state(p, crank):
    q = np.array([crank, -1.0, 1.0])
    for _ in range(50):  # Newton on (coupler, rocker) for the loop closure
        pa = p.core.station_position(q, p.core.body_index("coupler"), np.array([0, 0, 1.0]))
        pb = p.core.station_position(q, p.core.body_index("rocker"), np.array([0, 0, 0.8]))
        r = (pa - pb)[[0, 2]]
        J = np.zeros((2, 2))
        for k, i in enumerate((1, 2)):
            dq = np.zeros(3)
            dq[i] = 1e-7
            pa2 = p.core.station_position(q + dq, p.core.body_index("coupler"), np.array([0, 0, 1.0]))
            pb2 = p.core.station_position(q + dq, p.core.body_index("rocker"), np.array([0, 0, 0.8]))
            J[:, k] = ((pa2 - pb2)[[0, 2]] - r) / 1e-7
        q[1:] -= np.linalg.solve(J, r)
    return q


def test_closed_chain_with_spring_conserves_energy_and_closure():
    p = plant.Plant(DATA / "four_bar.toml", rtol=1e-11, atol=1e-11)
    q = _four_bar_state(p, 0.6)
    p.set_state(q, np.zeros(3))
    E0 = p.energy()
    p.reset_constraint_drift()
    p.advance(2.0)
    assert abs(p.energy() - E0) / abs(E0) < 1e-7  # rtol 1e-11 over 2 s
    assert p.max_constraint_drift < 1e-8  # loop closure (m)
    assert abs(p.q[0] - q[0]) > 1e-3  # it moved


def test_save_restore_continues_bit_identically():
    p = plant.Plant("rabbit")
    p.set_state([0.0, 0.9, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2], np.zeros(7))
    p.set_torques([5.0, -3.0, 2.0, 1.0])
    p.advance(0.25)  # through the landing: modes and anchors are set
    snap = p.save()
    p.advance(0.6)
    q1, u1, n1 = p.q, p.u, p.impact_count
    p.restore(snap)
    assert p.t == pytest.approx(0.25, abs=0)
    p.advance(0.6)
    assert np.array_equal(p.q, q1) and np.array_equal(p.u, u1) and p.impact_count == n1
    with pytest.raises(ValueError, match=r"not a snapshot of this model"):
        p.restore(snap[:-1])


def test_fixed_first_step_takes_one_cvode_step_per_quiet_input_and_restores_bit_identically():
    """init_step: CVODE's first step after every restart. A block resting on the ground (sticking), restarted at
    every 1 ms input (continue_tol = 0), needs one 1 ms step per input with init_step = 1 ms, three with CVODE's
    own estimate; a RABBIT landing run with a fixed first step, saved between inputs, continues bit-identically
    (the option is all the first step depends on)."""
    def rest(**opt):
        p = plant.Plant("block", continue_tol=0, **opt)
        p.set_state([0.0, 0.0, 0.0], np.zeros(3), modes={"bottom": "stick"})
        s0 = p.core.integrator_stats()
        for _ in range(20):
            p.advance(p.t + 1e-3)
        s1 = p.core.integrator_stats()
        return {k: s1[k] - s0[k] for k in s1}
    fixed, estimated = rest(init_step=1e-3), rest()
    assert fixed["steps"] == 20 and fixed["err_test_fails"] == 0 and fixed["reinits"] == 20
    assert estimated["steps"] == 60
    p = plant.Plant("rabbit", init_step=2e-4)
    p.set_state([0.0, 0.9, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2], np.zeros(7))
    p.set_torques([5.0, -3.0, 2.0, 1.0])
    for _ in range(100):
        p.advance(p.t + 1e-3)
    snap = p.save()
    for _ in range(300):  # through the landing
        p.advance(p.t + 1e-3)
    q1, u1, n1 = p.q, p.u, p.impact_count
    assert n1 > 0
    p.restore(snap)
    for _ in range(300):
        p.advance(p.t + 1e-3)
    assert np.array_equal(p.q, q1) and np.array_equal(p.u, u1) and p.impact_count == n1
    with pytest.raises(ValueError, match=r"init_step must be a finite number >= 0"):
        plant.Plant("rabbit", init_step=-1e-3)


def test_small_input_jumps_continue_the_integrator_history_and_anything_else_restarts_it():
    """continue_tol (default 0.1): an advance after which only the torques changed, by a jump whose error estimate
    h |udot+ - udot-| is within continue_tol, continues CVODE (no restart); large jumps, a new state or a snapshot
    restart it. RABBIT in flight under torques that change by about 1e-7 N m every 1 ms: every input continues, at
    less than half the solves (measured 618 against 4162), and q stays within 2e-8 (rad or m) of an rtol 1e-11 run
    (the run restarted at every input, at order 1, within 2e-6); under torques that jump by 1-2 N m
    every 1 ms every input restarts, bit for bit as continue_tol = 0; a saving plant and a restored one continue
    bit-identically."""
    q0 = [0.0, 1.5, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2]

    def run(p, n, torques, save_at=None):
        snap = None
        for k in range(n):
            p.set_torques(torques(p.t, k))
            if k == save_at:
                snap = p.save()
            p.advance(p.t + 1e-3)
        return snap

    smooth = lambda t, k: [5.0 + 5e-5 * math.sin(3 * t), -3.0, 2.0, 1.0 + 1e-5 * t]  # jumps of about 1e-7 N m
    jumpy = lambda t, k: [5.0 * math.sin(30 * t), -3.0, 2.0 + k % 3, 1.0]
    out = {}
    for name, opt in (("default", {}), ("restarted", {"continue_tol": 0}),
                      ("tight", {"rtol": 1e-11, "atol": 1e-12, "continue_tol": 0})):
        p = plant.Plant("rabbit", **opt)
        p.set_state(q0, np.zeros(7))
        run(p, 200, smooth)  # in flight
        assert p.impact_count == 0
        out[name] = (p.q, p.core.integrator_stats())
    stats = out["default"][1]
    assert stats["continuations"] == 199 and stats["reinits"] == 1
    assert out["restarted"][1]["continuations"] == 0 and out["restarted"][1]["reinits"] == 200
    assert out["default"][1]["solves"] < 0.5 * out["restarted"][1]["solves"]
    assert np.max(np.abs(out["default"][0] - out["tight"][0])) < 2e-8     # measured 3.9e-9
    assert np.max(np.abs(out["restarted"][0] - out["tight"][0])) < 2e-6   # measured 9.6e-7: order 1 every 1 ms
    jumps = []
    for opt in ({}, {"continue_tol": 0}):
        p = plant.Plant("rabbit", **opt)
        p.set_state(q0, np.zeros(7))
        run(p, 200, jumpy)
        jumps.append((p.q, p.u, p.core.integrator_stats()["continuations"]))
    assert jumps[0][2] == 0 and np.array_equal(jumps[0][0], jumps[1][0]) and np.array_equal(jumps[0][1], jumps[1][1])
    p = plant.Plant("rabbit")
    p.set_state(q0, np.zeros(7))
    run(p, 10, smooth)
    n = p.core.integrator_stats()["reinits"]
    p.set_state(p.q, p.u)  # a new state restarts
    run(p, 1, smooth)
    assert p.core.integrator_stats()["reinits"] == n + 1
    a = plant.Plant("rabbit")
    a.set_state(q0, np.zeros(7))
    snap = run(a, 200, smooth, save_at=120)
    b = plant.Plant("rabbit")
    b.restore(snap)
    for k in range(120, 200):
        b.set_torques(smooth(b.t, k))
        b.advance(b.t + 1e-3)
    assert np.array_equal(b.q, a.q) and np.array_equal(b.u, a.u)
    with pytest.raises(ValueError, match=r"continue_tol must be a finite number >= 0"):
        plant.Plant("rabbit", continue_tol=-1.0)


def test_a_zero_push_leaves_the_dynamics_bit_identical():
    """The plant FMUs hold a push on the base at every step (zero when their inputs are): the accelerations with
    a zero push are bitwise those without one."""
    q = [0.0, 0.9, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2]
    out = []
    for push in (False, True):
        p = plant.Plant("rabbit")
        p.set_state(q, np.linspace(-0.5, 0.5, 7))
        p.set_torques([5.0, -3.0, 2.0, 1.0])
        if push:
            p.push("torso", force=[0.0, 0.0, 0.0])
        out.append(p.core.eval_rhs(1))
    assert np.array_equal(out[0], out[1])


@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_3d_block_on_a_compound_slope_slides_down_the_steepest_line(mu):
    # free (quaternion) base, 3D contact frame (n, t1, t2): a = g (sin a - mu cos a) along the steepest descent
    kx, ky = 0.2, -0.25
    a = math.atan(math.hypot(kx, ky))
    p = plant.Plant(DATA / "block3d.toml", terrain={"kind": "slope", "k_x": kx, "k_y": ky, "mu": mu},
                    rtol=1e-12, atol=1e-12)
    assert (p.nq, p.nu) == (7, 6)
    p.set_state([1.0, 0, 0, 0, 0, 0, 0], np.zeros(6))
    p.advance(1.0)
    x = p.q[4:]
    if mu < math.tan(a):
        assert p.modes()["bottom"] == "slip"
        assert 2 * np.linalg.norm(x) == pytest.approx(9.81 * (math.sin(a) - mu * math.cos(a)), abs=1e-10)
        down = np.array([-kx, -ky]) / math.hypot(kx, ky)
        assert x[:2] / np.linalg.norm(x[:2]) == pytest.approx(down, abs=1e-10)
    else:
        assert p.modes()["bottom"] == "stick"
        assert np.linalg.norm(x) < 1e-12


def test_reflected_rotor_inertia_adds_i_r_n_squared_to_the_joint_diagonal():
    q = np.array([0.1, 0.8, 0.1, math.pi - 0.2, 0.3, math.pi + 0.2, 0.1])
    D0 = plant.Plant("rabbit").mass_matrix(q)
    D1 = plant.Plant("rabbit", reflected_inertia=True).mass_matrix(q)
    expected = np.zeros((7, 7))
    expected[range(3, 7), range(3, 7)] = 0.000332 * 50.0 ** 2  # 0.83 kg m^2 per actuated joint
    assert np.abs(D1 - D0 - expected).max() < 1e-14
    try:
        from models.rabbit_symbolic import RabbitModel
    except ImportError:
        return
    Ds = RabbitModel.from_toml(reflected_rotor_inertia=True).mass_matrix(q)
    assert np.abs(D1 - Ds).max() < 1e-12


def test_rabbit_drop_stick_contacts_never_pull():
    """Regression: in cosim/scenarios/rabbit_drop.toml (RABBIT dropped, 1 kHz joint PD) a foot that came to
    sustained contact after a Zeno sequence stayed in stick with a normal force down to -1.9 N (friction ratio
    131): the new torques of a control step made the lift-off guard jump below zero at the start of the step,
    which CVODE never sees as a crossing. advance() now makes the modes consistent first. The same run here
    through the Python plant: every stick contact pushes (lambda_n >= -1e-9 m g) and stays in the cone."""
    import tomllib
    sc = tomllib.loads((ROOT / "cosim" / "scenarios" / "rabbit_drop.toml").read_text())
    pp, pd = sc["components"]["plant"]["parameters"], sc["components"]["pd"]["parameters"]
    p = plant.Plant("rabbit", terrain={"kind": "flat", "mu": pp["mu"]}, rtol=pp["rtol"], atol=pp["atol"])
    joints = p.actuated_joints
    q0 = np.array([0.0, pp["q0_z"], pp["q0_pitch"]] + [pp[f"q0_{j}"] for j in joints])
    q_ref = np.array([pd[f"q_ref_{j}"] for j in joints])
    p.set_state(q0, np.zeros(7))
    tol = 1e-9 * p.total_mass * 9.81
    worst_n, worst_ratio, zeno = math.inf, 0.0, 0
    dt = sc["scenario"]["step"]
    for k in range(round(sc["scenario"]["stop_time"] / dt)):
        q, u = p.q, p.u
        p.set_torques(np.clip(pd["K_p"] * (q_ref - q[3:] - pd["T_d"] * u[3:]), -pd["tau_max"], pd["tau_max"]))
        # the chattering sequence ends at a flat apex: a Zeno event, or (since issue 18, a plastic contact) a resting
        # contact judged by the settle (at 0.3933 s: the left foot starts as slip, then sticks)
        zeno += sum(e.kind in ("zeno", "contact") for e in p.advance((k + 1) * dt))
        d = p.core.dynamics()
        for i, m in enumerate(p.modes().values()):
            if m == "stick":
                f = np.asarray(d["force"][i])
                worst_n = min(worst_n, d["lambda_n"][i])
                worst_ratio = max(worst_ratio, abs(f[0]) / max(f[2], 1e-300))
    assert zeno >= 1  # the run goes through the Zeno sequence that exposed the bug
    assert worst_n >= -tol, worst_n
    assert worst_ratio <= pp["mu"] * (1 + 1e-9), worst_ratio
