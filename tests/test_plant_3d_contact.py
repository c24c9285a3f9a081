"""Contact of the 3D plant (Cassie, Digit): the load distribution of a statically indeterminate sole, the impact
energy record, and the standing pose shared with the MuJoCo benchmarks. The impact-map invariants for Cassie and
Digit (plant.{cassie,digit}.impact.*) run through tests/test_verification_checks.py."""
import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from controllers.standing import standing_state  # noqa: E402
from controllers.standing_pd import StandingPD  # noqa: E402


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
