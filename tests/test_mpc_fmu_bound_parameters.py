"""alip_mpc.fmu's bound parameters: ``u_x_max``/``x_com_max`` replace the data file's sagittal boxes and
``mu_margin`` divides every friction input of the slip bounds (3.20); each is compared with the Python reference
configured the same way, on a state where that bound binds (so that ignoring the parameter would fail)."""
import numpy as np
import pytest

from controllers.alip_mpc import MpcInput, load_config
from controllers.alip_mpc_reference import AlipMpcReference
from fmus.alip_mpc_fmu import MpcFmu, fmu_params
from models import alip

N_S = 4


def _forward_state(v_x: float, v_x_des: float) -> MpcInput:
    """Mid-step of the periodic orbit of ``v_x`` (left stance), commanded ``v_x_des``."""
    p = load_config("cassie").p
    L_y, _ = alip.desired_momenta(p, v_x, 0.0)
    x = alip.transition(p, -0.15) @ alip.desired_state(p, 1, L_y, 0.0)
    return MpcInput(x=x, t_in_step=p.T_s - 0.15, stance=1, v_x_des=v_x_des,
                    terrain=np.tile([0.0, 0.0, 1.0], (8, 1)))


def _fmu_u(params: dict, inp: MpcInput) -> np.ndarray:
    with MpcFmu(fmu_params("cassie", N_s=N_S, **params), N_S) as fmu:
        r = fmu.solve(inp)
    assert r.status == 0
    return r.U


def test_step_bounds_parameters_replace_the_data_files_boxes():
    inp = _forward_state(0.8, 1.2)                      # 1.2 m/s needs |u_x| = 0.36 m, |x_c| up to 0.18 m
    default = _fmu_u({}, inp)
    assert np.max(np.abs(default[:, 0])) == pytest.approx(0.25, abs=1e-9)   # the data file's bound binds
    wide = _fmu_u({"u_x_max": 0.5, "x_com_max": 0.25}, inp)
    ref = AlipMpcReference(load_config("cassie", N_s=N_S, u_x_min=-0.5, u_x_max=0.5, x_com_min=-0.25,
                                       x_com_max=0.25)).solve(inp)
    assert np.max(np.abs(wide[:, 0])) > 0.3
    np.testing.assert_allclose(wide, ref.U, atol=1e-6)


def test_friction_margin_divides_every_friction_input():
    inp = _forward_state(0.5, 0.5)
    inp.terrain = np.tile([0.0, 0.0, 0.3], (8, 1))     # (3.20): |y_c| <= 0.24 m; with mu / 1.8: 0.133 m (binds)
    inp.mu = 0.3
    literal = _fmu_u({}, inp)
    margin = _fmu_u({"mu_margin": 1.8}, inp)
    told_less = MpcInput(**{**inp.__dict__, "mu": 0.3 / 1.8, "terrain": np.tile([0.0, 0.0, 0.3 / 1.8], (8, 1))})
    ref = AlipMpcReference(load_config("cassie", N_s=N_S)).solve(told_less)
    assert np.max(np.abs(margin - literal)) > 1e-3      # the margin changes the placements here
    np.testing.assert_allclose(margin, ref.U, atol=1e-6)
