"""Contact of the 3D plant (Cassie, Digit): the load distribution of a statically indeterminate sole, the impact
energy record, and the standing pose shared with the MuJoCo benchmarks. The impact-map invariants for Cassie and
Digit (plant.{cassie,digit}.impact.*) run through tests/test_verification_checks.py."""
import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from cosim.verification.plant_3d_contact_checks import StandingPD, standing_state  # noqa: E402


def _com_acceleration_times_mass(p, q, udot):
    """sum_k m_k a_com,k at u = 0 (no centripetal terms): a_origin + alpha x (R c_k)."""
    u = np.zeros(p.core.nu)
    acc = p.core.body_accelerations(q, u, udot)
    frames = p.core.body_frames(q, u)
    total = np.zeros(3)
    for b, A, (R, _, _, _) in zip(p.spec.bodies, acc, frames):
        A = np.asarray(A)
        total += b.mass * (A[3:] + np.cross(A[:3], np.asarray(R) @ np.asarray(b.com)))
    return total


@pytest.mark.parametrize("robot", ["digit", "cassie"])
def test_contact_forces_satisfy_newton_for_the_whole_robot(robot):
    """The standing robot with its contact points set to stick (the plant settles the modes: pulling points are
    released, forces outside the cone slip), under the standing PD law at rest: the contact forces reported
    (for Digit's soles redistributed among the corners of a foot within the null space of the foot wrench)
    satisfy Newton's law for the whole robot, sum f = sum m a_com - m g (loop forces are internal)."""
    p = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0})
    q, u = standing_state(p, robot)
    p.set_state(q, u, modes={c: "stick" for c in p.contact_names})
    p.set_torques(StandingPD(p, robot, q).torques(q, u))
    d = p.core.dynamics()
    assert sum(m != "free" for m in p.modes().values()) >= 3
    F = np.sum(np.asarray(d["force"]), axis=0)
    ma = _com_acceleration_times_mass(p, q, np.asarray(d["udot"]))
    g = np.array([0.0, 0.0, -p.spec.gravity])
    np.testing.assert_allclose(F, ma - p.total_mass * g, atol=1e-8 * p.total_mass * 9.81)


def test_impact_energies_record_every_reset():
    """core.impact_energies: one (t, T-, T+) per impact reset, T+ <= T- for plastic impacts, times increasing."""
    p = plant.Plant("rabbit")
    p.set_state([0.0, 0.9, 0.0, np.pi - 0.2, 0.2, np.pi + 0.2, 0.2], np.zeros(7))
    p.advance(0.6)
    rec = np.asarray(p.core.impact_energies)
    assert len(rec) == p.impact_count >= 1
    assert np.all(np.diff(rec[:, 0]) >= 0)
    assert np.all(rec[:, 2] <= rec[:, 1] * (1 + 1e-12))


@pytest.mark.parametrize("robot", ["digit", "cassie"])
def test_multi_point_strike_impulses_are_complementary(robot):
    """Every contact point of the flat-footed standing robot strikes the ground at once (base moving down at
    0.3 m/s, random loop-consistent joint and base rates): the impact map's normal impulses and post-impact
    normal velocities solve the complementarity problem of the whole touching set, P_n >= 0, v_n^+ >= 0,
    P_n v_n^+ = 0 (a striking point whose impulse would pull is released and separates). Before the set was
    decided together, a striking point was never released: Digit's corners got pulling impulses up to -0.34 N s."""
    from cosim.verification.plant_3d_contact_checks import _loop_rows
    p = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0})
    q, _ = standing_state(p, robot)
    names = p.core.speed_names
    iv, iw = names.index("vz"), names.index("wx")
    A = _loop_rows(p, q)
    _, sv, Vt = np.linalg.svd(A)
    N = Vt[int(np.sum(sv > 1e-9 * sv[0])):].T
    rng = np.random.default_rng(1)
    released = 0
    for _ in range(10):
        u = np.zeros(p.core.nu)
        u[[names.index(j) for j in p.actuated_joints]] = rng.normal(scale=0.5, size=len(p.actuated_joints))
        u[iw:iw + 3] = rng.normal(scale=0.2, size=3)
        u = N @ (N.T @ u)
        u[iv] -= 0.3
        u = N @ (N.T @ u)
        touching = [c for c in p.contact_names if (p.contact_jacobian(c, q) @ u)[2] < 0]
        r = p.impact_map(q, u, touching)
        released += len(r["released"])
        Pn = np.array([np.asarray(r["impulse"][i])[2] for i in range(len(p.contact_names))])
        vn = np.array([(p.contact_jacobian(c, q) @ r["u_plus"])[2] for c in p.contact_names])
        scale = np.max(np.abs(Pn))
        assert Pn.min() >= -1e-10 * scale
        assert vn.min() >= -1e-9
        assert np.max(np.abs(Pn * vn)) <= 1e-12 * scale
    assert released > 0  # the sample must contain separating striking points
