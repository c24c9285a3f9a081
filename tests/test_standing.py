"""controllers/standing.py: the static equilibrium solver, the standing starts and the standing PD law (the
plant-level checks plant.cassie.standing_equilibrium and plant.cassie.stands_{flat,slope5} run through
tests/test_verification_checks.py)."""
import math

import numpy as np
import pytest

pytest.importorskip("plant._plant")
from controllers.standing import StandingController, cassie_standing_on_plane, standing_guess  # noqa: E402
from controllers.standing_pd import standing_controller  # noqa: E402
from cosim.verification.plant_3d_contact_checks import equilibrium  # noqa: E402


@pytest.fixture(scope="module")
def cassie_eq():
    return equilibrium("cassie", 0.0)


def test_equilibrium_balances_the_weight_and_centres_each_foot(cassie_eq):
    """Sum of the contact forces = m g (up), and toe and heel of each foot carry the same normal force (the CoP
    row), to 1e-6 N."""
    p, eq = cassie_eq
    total = eq.forces.sum(axis=0)
    np.testing.assert_allclose(total, [0.0, 0.0, p.total_mass * p.spec.gravity], atol=1e-6)
    n = eq.forces[:, 2]
    assert abs(n[0] - n[1]) < 1e-6 and abs(n[2] - n[3]) < 1e-6


def test_equilibrium_keeps_the_soles_on_their_anchors(cassie_eq):
    """Every contact sphere of q* touches the ground (gap 0 within 1e-10 m)."""
    p, eq = cassie_eq
    for c, s in zip(p.contact_names, p.spec.contacts):
        assert abs(p.contact_position(c, eq.q)[2] - s.radius) < 1e-10


def test_load_fraction_is_zero_in_the_air_and_one_at_the_equilibrium(cassie_eq):
    p, eq = cassie_eq
    guess = standing_guess(p, "cassie")
    ctl = standing_controller(p, "cassie", eq, q_unloaded=guess)
    p.set_state(eq.q, np.zeros(p.core.nu))
    p.set_torques(eq.tau)
    assert abs(ctl.load_fraction() - 1.0) < 1e-9
    q = eq.q.copy()
    q[p.core.coordinate_names.index("z")] += 0.05
    p.set_state(q, np.zeros(p.core.nu))
    assert ctl.load_fraction() == 0.0
    # unloaded: the targets are the free-fall pose, no feedforward (the knees also get the pelvis-roll term,
    # measured from the equilibrium's roll)
    tau = ctl.torques(guess, np.zeros(p.core.nu))
    others = [k for k, j in enumerate(p.actuated_joints) if not j.endswith("-knee")]
    assert np.max(np.abs(tau[others])) < 1e-9


def test_controller_rejects_gains_of_the_wrong_size(cassie_eq):
    p, eq = cassie_eq
    with pytest.raises(ValueError, match="one gain per actuator"):
        StandingController(p, eq, kp=[1.0, 2.0], kd=[1.0, 2.0])


def test_standing_on_a_lateral_slope_is_a_static_equilibrium_with_every_sphere_on_the_plane():
    """Cassie's standing start on a 5 deg lateral slope (R1's ground, the bundled scenarios' start): equilibrium
    residual, every contact sphere touching z = k_y y and carrying load, the pelvis near upright (the toe joints
    take the slope; the whole robot turned onto the plane would roll by the slope, 0.087 rad)."""
    from controllers.walking import euler_zyx, quat_matrix

    k_y = math.tan(math.radians(5.0))
    p, eq = cassie_standing_on_plane(0.0, k_y)
    assert eq.residual < 1e-9
    _, pitch, roll = euler_zyx(quat_matrix(eq.q[0:4]))
    assert abs(pitch) < 0.01 and abs(roll) < 0.03  # measured 0.0045 and 0.0225 rad
    n = np.array([0.0, -k_y, 1.0]) / math.hypot(1.0, k_y)
    for c, spec in zip(p.contact_names, p.spec.contacts):
        assert abs(n @ p.contact_position(c, eq.q) - spec.radius) < 1e-9
    assert np.all(eq.forces[:, 2] > 10.0)  # every sphere carries load (measured 75-87 N)


def test_standing_on_flat_ground_is_the_flat_standing_equilibrium(cassie_eq):
    """On flat ground the standing start of the walks is the equilibrium of the standing checks (friction does
    not enter it). The solve is not bitwise reproducible between calls (the kinematic guess's least squares runs
    on BLAS kernels whose rounding depends on the arrays' alignment; measured over 40 processes: three outcomes,
    pelvis pose and 1-DoF joints within 2.3e-8, the achilles rods' ball joints (their spin about their own axis
    is a neutral direction of the equilibrium) within 2.5e-5), so the pelvis pose is compared to 1e-7 and every
    coordinate to 1e-4."""
    _, eq = cassie_eq
    _, flat = cassie_standing_on_plane(0.0, 0.0)
    np.testing.assert_allclose(flat.q[:7], eq.q[:7], rtol=0.0, atol=1e-7)
    np.testing.assert_allclose(flat.q, eq.q, rtol=0.0, atol=1e-4)
