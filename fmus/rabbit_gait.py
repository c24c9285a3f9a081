"""What the RABBIT controller FMUs (io_l_rabbit, io_nmpc_rabbit) share: coordinate, joint and output names, the
HZD gait as FMU parameters (Bezier coefficients ``alpha_<row>_<k>`` of the virtual constraints (A.6) and the
phase range ``theta_begin``, ``theta_end`` of (A.7)), and the gait library, the symbolic model and the near-gait
states their declarations' random cases and references use."""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from fmus.toolchain import Integer, Real

COORDS = ("x", "z", "pitch", "right_hip", "right_knee", "left_hip", "left_knee")   # models/rabbit_symbolic.py
JOINTS = COORDS[3:]
ROWS = ("st_hip", "st_knee", "sw_hip", "sw_knee")        # stance-relative output order of the gait
DEGREE = 5                                               # Bezier degree of the gaits (26 gait parameters)
DEFAULT_GAIT = "flat_v050"                               # the parameters' start values
START_Q = (0.0, 0.75, 0.0, np.pi, 0.2, np.pi, 0.2)       # start value of the state input q (COORDS order)
_GAITS_DIR = Path(__file__).resolve().parents[1] / "models" / "gaits"


@lru_cache(maxsize=1)
def gait_library():
    """:func:`models.hzd.load_library`, loaded once."""
    from models.hzd import load_library

    return load_library()


@lru_cache(maxsize=1)
def rabbit_model():
    """:meth:`models.rabbit_symbolic.RabbitModel.from_toml`, built once."""
    from models.rabbit_symbolic import RabbitModel

    return RabbitModel.from_toml()


def gait_parameters(gait) -> dict:
    """FMU parameter values of a :class:`models.hzd.Gait` (``alpha_<row>_<k>``, ``theta_begin``, ``theta_end``)."""
    if gait.degree != DEGREE:
        raise ValueError(f"gait {gait.name!r} has degree {gait.degree}; the RABBIT controller FMUs take degree "
                         f"{DEGREE}")
    p = {f"alpha_{r}_{k}": float(gait.alpha[i, k]) for i, r in enumerate(ROWS) for k in range(DEGREE + 1)}
    p.update(theta_begin=float(gait.theta_begin), theta_end=float(gait.theta_end))
    return p


def gait_parameter_variables() -> list:
    """The gait parameters' declarations, start values from ``models/gaits/<DEFAULT_GAIT>.json``."""
    data = json.loads((_GAITS_DIR / f"{DEFAULT_GAIT}.json").read_text())
    return [*[Real(f"alpha_{r}_{k}", "parameter", f"Bezier coefficient {k} of the {r.replace('_', ' ')} virtual "
                   f"constraint (A.6)", "rad", start=float(data["alpha"][i][k]))
              for i, r in enumerate(ROWS) for k in range(DEGREE + 1)],
            Real("theta_begin", "parameter", "stance-leg angle at s = 0 (A.7)", "rad",
                 start=float(data["theta_begin"])),
            Real("theta_end", "parameter", "stance-leg angle at s = 1 (A.7)", "rad", start=float(data["theta_end"]))]


def output_dynamics_parameters(damping_min: float, damping_note: str = "") -> list:
    """The declarations of the output dynamics (A.11) that both RABBIT controllers impose on the virtual
    constraints: its 2 % settling time and damping ratio (at least ``damping_min``; ``damping_note`` ends the
    description)."""
    return [Real("settling_time", "parameter", "2 % settling time of the output dynamics (A.11)", "s", start=0.1,
                 min=1e-3, max=10.0),
            Real("damping", "parameter", f"damping ratio of the output dynamics (A.11){damping_note}", "1",
                 start=1.0, min=damping_min, max=10.0)]


def state_unit(name: str) -> str:
    """Unit of the state variable ``q_<coordinate>`` or ``qd_<coordinate>``."""
    c = name.split("_", 1)[1]
    if name.startswith("q_"):
        return "m" if c in ("x", "z") else "rad"
    return "m/s" if c in ("x", "z") else "rad/s"


def state_inputs() -> list:
    """The declarations of the RABBIT controllers' measured inputs: the generalised coordinates ``q_<c>`` and
    speeds ``qd_<c>`` in COORDS order (start: :data:`START_Q`, at rest) and the stance leg."""
    return [*[Real(f"q_{c}", "input", f"generalised coordinate {c}", state_unit(f"q_{c}"), start=s0)
              for c, s0 in zip(COORDS, START_Q)],
            *[Real(f"qd_{c}", "input", f"generalised speed {c}", state_unit(f"qd_{c}"), start=0.0) for c in COORDS],
            Integer("stance", "input", "stance leg: +1 left, -1 right", start=-1, min=-1, max=1, allowed=(-1, 1))]


def state_near_gait(rng, g, leg, s_range, speed_range, foot_x, noise_q=0.01, noise_dq=0.1):
    """A floating state ``(q, dq)`` near gait ``g`` for stance ``leg``: a random phase in ``s_range``, the
    configuration with noise ``noise_q`` (rad), the gait velocity scaled by a factor in ``speed_range`` with noise
    ``noise_dq`` (rad/s), the stance foot at x in ``(-foot_x, foot_x)`` and z in ``(-0.3, 0.5)`` m."""
    s = float(rng.uniform(*s_range))
    q5 = g.configuration(s) + rng.normal(0.0, noise_q, 5)
    dq5 = g.configuration_ds(s) * g.sdot_plus * rng.uniform(*speed_range) + rng.normal(0.0, noise_dq, 5)
    if leg == "left":
        q5, dq5 = q5[[0, 3, 4, 1, 2]], dq5[[0, 3, 4, 1, 2]]
    return rabbit_model().pinned(leg).to_floating(q5, dq5, rng.uniform([-foot_x, -0.3], [foot_x, 0.5]))
