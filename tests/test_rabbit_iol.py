"""IO-L control of RABBIT (A.8)-(A.11): output dynamics, closed-loop walking on stairs with the symbolic model."""
import numpy as np
import pytest

from controllers.rabbit_iol import IOLController, gait_parameters, pd_gains, simulate_stairs
from cosim.verification import full_runs
from models.hzd import load_library
from models.rabbit_symbolic import RabbitModel


@pytest.fixture(scope="module")
def library():
    return load_library()


@pytest.fixture(scope="module")
def ctrl():
    return IOLController(RabbitModel.from_toml())


def test_pd_gains_from_settling_time_and_damping():
    Kp, Kd = pd_gains(0.1, 1.0)
    assert Kp == pytest.approx(1600.0, rel=1e-15) and Kd == pytest.approx(80.0, rel=1e-15)
    with pytest.raises(ValueError, match="must be > 0"):
        pd_gains(0.0)


def test_output_acceleration_equals_the_commanded_linear_dynamics(library, ctrl):
    """(A.9)-(A.11): with u from (A.10) the outputs obey ydd = -Kd yd - Kp y, checked against central
    differences of y along the closed-loop flow at random off-gait states (both stance legs)."""
    rng = np.random.default_rng(5)
    g = library["ascent_h050p0mm_v050"]
    Kp, Kd = 400.0, 40.0
    rabbit = ctrl.rabbit
    for leg in ("right", "left"):
        pinned = rabbit.pinned(leg)
        for _ in range(5):
            q5, dq5 = g.configuration(rng.uniform(0.1, 0.9)), g.configuration_ds(0.5) * 1.5
            if leg == "left":
                q5, dq5 = q5[[0, 3, 4, 1, 2]], dq5[[0, 3, 4, 1, 2]]
            q, dq = pinned.to_floating(q5 + rng.normal(0, 0.03, 5), dq5 + rng.normal(0, 0.2, 5))
            out = ctrl.control(q, dq, leg, g, Kp, Kd)
            ddq, _ = rabbit.stance_dynamics(q, dq, out["u"], leg)
            h = 1e-6
            dyp = ctrl.control(q + h * dq + 0.5 * h * h * ddq, dq + h * ddq, leg, g, Kp, Kd)["dy"]
            dym = ctrl.control(q - h * dq + 0.5 * h * h * ddq, dq - h * ddq, leg, g, Kp, Kd)["dy"]
            ydd = (dyp - dym) / (2 * h)
            # central difference error ~h^2 |y'''| + 1e-16/h ~ 1e-9..1e-8 here
            np.testing.assert_allclose(ydd, -Kd * out["dy"] - Kp * out["y"], atol=2e-6)


def test_iol_torques_on_the_gait_reproduce_the_zero_dynamics_torques(library, ctrl):
    """On the periodic orbit y = dy = 0 and IO-L returns the feed-forward torque of the gait; its maximum
    over a step is the one recorded by the optimiser."""
    g = library["flat_v050"]
    out = simulate_stairs(g, 1, controller=ctrl)
    assert out["completed"] == 1
    assert out["max_abs_u"] == pytest.approx(g.residuals["max_abs_torque"], rel=2e-2)


@pytest.mark.parametrize("name", ["ascent_h100p0mm_v075", "descent_h050p0mm_v050"])
def test_iol_walks_ten_periodic_steps_on_stairs(library, ctrl, name):
    """Floating model (A.1)-(A.3) with event location: 10 steps, each post-impact state equal to the gait's
    fixed point (integration at rtol 1e-10 and guard location; tolerance 1e-7)."""
    g = library[name]
    out = simulate_stairs(g, 10, controller=ctrl)
    assert out["completed"] == 10
    x0 = np.concatenate(g.post_impact_state())
    err = max(np.max(np.abs(x - x0)) for x in out["post_impact"])
    assert err < 1e-7, err
    feet = np.array(out["stance_feet"])
    np.testing.assert_allclose(np.diff(feet[:, 1]), g.stair_height, atol=1e-9)   # one riser per step


def test_iol_recovers_from_a_velocity_perturbation_at_the_gait_eigenvalue(library, ctrl):
    g = library["descent_h050p0mm_v050"]
    q5, dq5 = g.post_impact_state()
    q, dq = ctrl.rabbit.pinned("right").to_floating(q5, 1.1 * dq5)
    out = simulate_stairs(g, 8, controller=ctrl, x0=(q, dq))
    x0 = np.concatenate([q5, dq5])
    e = np.array([np.max(np.abs(x - x0)) for x in out["post_impact"]])
    ratio = e[-1] / e[-2]
    assert abs(ratio - g.eigenvalue) < 0.02, (ratio, g.eigenvalue)   # convergence rate = restricted eigenvalue


# 4 gaits by default (flat, the 10 cm ascent and descent, one at each speed), all 14 with --full
QUICK_GAITS = ("flat_v050", "ascent_h100p0mm_v075", "descent_h100p0mm_v050", "ascent_h075p0mm_v050")


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(load_library()) if full_runs() else QUICK_GAITS)
def test_gait_walks_ten_periodic_steps_with_iol(library, ctrl, name):
    g = library[name]
    out = simulate_stairs(g, 10, controller=ctrl, rtol=1e-9)
    assert out["completed"] == 10
    x0 = np.concatenate(g.post_impact_state())
    err = max(np.max(np.abs(x - x0)) for x in out["post_impact"])
    assert err < 1e-6, err
