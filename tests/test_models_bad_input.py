"""Bad input to the reduced-order models raises typed errors that name the parameter and the value."""
import numpy as np
import pytest

from models import alip, dare
from models.alip import AlipParams
from models.errors import DareError, ParameterError, SlipBoundError


@pytest.mark.parametrize("field, value", [("m", 0.0), ("m", -3.0), ("z_H", 0.0), ("z_H", float("nan")),
                                          ("T_s", -0.3), ("T_s", 0.0), ("g", float("inf"))])
def test_non_positive_parameter_is_rejected_by_name(field, value):
    kwargs = dict(m=32.0, z_H=0.8, T_s=0.3, W=0.27)
    kwargs[field] = value
    with pytest.raises(ParameterError, match=rf"parameter {field} must be a finite positive number, got"):
        AlipParams(**kwargs)


def test_negative_step_width_is_rejected():
    with pytest.raises(ParameterError, match=r"parameter W must be a finite non-negative step width, got -0.1"):
        AlipParams(32.0, 0.8, 0.3, -0.1)


@pytest.mark.parametrize("mu, k", [(0.1, 0.1), (0.1, -0.2), (0.2, np.tan(np.radians(20)))])
def test_slip_bound_that_vanishes_is_an_error(mu, k):
    with pytest.raises(SlipBoundError, match=r"slip bound vanishes: friction coefficient mu = .* must exceed"):
        alip.slip_bounds(mu, k, 0.8)


def test_slip_bound_under_approximation_can_vanish():
    with pytest.raises(SlipBoundError, match="mu = 0.0707"):
        alip.slip_bounds(0.1, 0.08, 0.8, under_approximate=True)


def test_invalid_stance_sign_is_rejected():
    p = alip.load_alip_params("cassie")
    with pytest.raises(ParameterError, match=r"stance sigma must be \+1 \(left\) or -1 \(right\), got 0"):
        alip.desired_state(p, 0, 0.0)


def test_unstabilisable_dare_is_an_error_naming_the_mode():
    p = alip.load_alip_params("cassie")
    A, _ = alip.periodic_step_system(p, 1)
    B = np.zeros((4, 2))
    for method in (dare.dare_control, dare.dare_doubling):
        with pytest.raises(DareError, match=r"no stabilising solution: the mode with eigenvalue"):
            method(A, B, np.eye(4), np.eye(2))


def test_non_positive_definite_R_is_an_error():
    p = alip.load_alip_params("cassie")
    A, B = alip.periodic_step_system(p, 1)
    with pytest.raises(DareError, match="R must be positive definite"):
        dare.dare_control(A, B, np.eye(4), np.zeros((2, 2)))


def test_unknown_robot_lists_the_known_ones():
    with pytest.raises(FileNotFoundError, match=r"known robots: \['cassie', 'digit'\]"):
        alip.load_alip_params("atlas")


def test_malformed_parameter_file_names_file_and_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[alip]\nm = 30.0\nz_H = 0.8\nT_s = 0.3\nstep = 2\n")
    with pytest.raises(ParameterError, match=r"bad.toml: \[alip\] has unknown key\(s\) \['step'\]"):
        alip.load_alip_params(f)
    f.write_text("[alip]\nm = 30.0\nT_s = 0.3\n")
    with pytest.raises(ParameterError, match=r"bad.toml: \[alip\] is missing key\(s\) \['z_H'\]"):
        alip.load_alip_params(f)
    f.write_text("[alip]\nm = -30.0\nz_H = 0.8\nT_s = 0.3\n")
    with pytest.raises(ParameterError, match=r"bad.toml: \[alip\] parameter m must be"):
        alip.load_alip_params(f)


def test_dt_must_divide_the_step():
    p = alip.load_alip_params("cassie")
    with pytest.raises(ParameterError, match="dt must divide T_s"):
        alip.sampled_step_matrices(p, 0.007)
