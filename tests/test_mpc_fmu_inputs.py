"""alip_mpc.fmu refuses invalid inputs and parameters with fmi2Error and a message naming them."""
import numpy as np
import pytest

from controllers.alip_mpc import MpcInput
from fmus.alip_mpc_fmu import MpcFmu, fmu_params
from fmus.toolchain.harness import FMURunError


def test_friction_not_above_the_slope_is_refused_with_a_message():
    fmu = MpcFmu(fmu_params("cassie", N_s=2), 2)
    try:
        inp = MpcInput(x=np.zeros(4), t_in_step=0.1, stance=1, terrain=np.tile([0.5, 0.0, 0.4], (8, 1)))
        with pytest.raises(FMURunError) as exc:
            fmu.solve(inp)
        assert any("mu > |k|" in m[2] and "horizon step 0" in m[2] for m in fmu.session.messages)
        assert "fmi2" in str(exc.value)
    finally:
        fmu.close()


def test_dt_must_divide_the_step_duration():
    with pytest.raises(FMURunError):
        fmu = MpcFmu(fmu_params("cassie", dt=0.007), 4)
        fmu.close()


def test_outputs_beyond_the_horizon_are_zero_and_first_move_is_u_0():
    with MpcFmu(fmu_params("digit", N_s=2), 2) as fmu:
        r = fmu.solve(MpcInput(x=np.array([0.05, -0.1, 2.0, 5.0]), t_in_step=0.1, stance=1,
                               terrain=np.tile([0.0, 0.0, 0.8], (8, 1))))
        y = fmu.session.get([f"u_x_{j}" for j in range(8)] + ["u_x"])
        assert y["u_x"] == y["u_x_0"]
        assert all(y[f"u_x_{j}"] == 0.0 for j in range(2, 8))
        assert r.status in (0, 1)
