"""Benchmarks of the reduced-order model layer."""
import numpy as np

from models import alip, dare
from models.alip import load_alip_params

from .registry import Samples, benchmark, time_call


@benchmark("models.dare_4step_doubling", unit="us")
def dare_4step_doubling():
    """Terminal cost (4.11) of the 4-step periodic Digit system by structured doubling, against
    python-control's ``dare`` (Schur method) on the same problem."""
    p = load_alip_params("digit")
    A, B = alip.periodic_step_system(p, 4)
    Q, R = np.diag([1.0, 1.0, 10.0, 10.0]), np.kron(np.eye(4), np.diag([1.0, 1e5]))
    ours = time_call(lambda: dare.dare_doubling(A, B, Q, R), repeats=30, inner=5)
    base = time_call(lambda: dare.dare_control(A, B, Q, R), repeats=30, inner=5)
    return Samples(ours, baseline="python-control dare", baseline_values=base)


@benchmark("models.one_step_foot_placement", unit="us")
def one_step_foot_placement():
    """One ALIP-1step foot placement in Python (the reference implementation the FMU is checked against)."""
    p = load_alip_params("cassie")
    x = np.array([0.02, -0.1, 2.0, 5.0])
    return Samples(time_call(lambda: alip.one_step_foot_placement(p, x, 0.1, 1, 0.5, 0.0), 50, inner=20))
