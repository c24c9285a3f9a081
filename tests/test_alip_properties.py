"""Properties of the ALIP maps beyond the registered checks."""
import numpy as np

from models import alip
from models.alip import load_alip_params


def test_printed_symmetric_slip_bound_is_not_conservative_downhill():
    # (3.20) as printed: |x_c| <= (mu - k) z_H / (1 + k^2). For k < 0 its lower end exceeds the exact one.
    mu, z_H = 0.6, 0.8
    k = np.tan(np.radians(-8.0))
    lo, hi = alip.slip_bounds(mu, k, z_H)
    printed = (mu - k) * z_H / (1 + k * k)
    assert np.isclose(hi, printed, rtol=0, atol=1e-15)
    assert -printed < lo - 0.05               # the printed lower end lies 5 cm or more beyond the exact one
    assert abs(alip.friction_ratio(-printed, k, z_H)) > mu   # and there the foot slips


def test_sampled_trajectory_hits_the_step_map():
    p = load_alip_params("digit")
    rng = np.random.default_rng(0)
    x0 = np.array([0.05, -0.1, 3.0, 10.0])
    U = rng.uniform(-0.3, 0.3, size=(4, 2))
    X = alip.sampled_trajectory(p, x0, U, 0.019)
    A4, B4 = alip.periodic_step_system(p, 4)
    n = int(round(p.T_s / 0.019))
    assert X.shape == (4 * n + 1, 4)
    np.testing.assert_allclose(X[-1], A4 @ x0 + B4 @ U.ravel(), rtol=1e-12, atol=1e-12)


def test_impact_412_reduces_to_312_on_flat_ground_without_vertical_velocity():
    B = alip.impact_B_412(40.0, 0.0, 0.0, (0.7, -0.2, 0.0))
    np.testing.assert_array_equal(B, alip.impact_B_312())


def test_impact_412_transfers_momentum_about_the_new_contact():
    # L_new = L_old + (p_old - p_new) x m v with the new contact on the slope, checked by a cross product.
    m, kx, ky = 46.2104, 0.1, -0.05
    v = np.array([0.4, -0.2, 0.1])
    u = np.array([0.2, -0.3])
    dp = np.array([u[0], u[1], kx * u[0] + ky * u[1]])
    dL = np.cross(-dp, m * v)
    B = alip.impact_B_412(m, kx, ky, v)
    np.testing.assert_allclose((B @ u)[2:], dL[:2], rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal((B @ u)[:2], -u)
