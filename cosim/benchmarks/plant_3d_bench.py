"""Benchmarks of the 3D plant (Cassie, Digit): cost of one constrained dynamics evaluation, side by side with
MuJoCo stepping the generated MJCF of the same robot in the same run (``mujoco.*_step``'s measurement).

One evaluation is the CVODE right-hand side of the closed-chain robot standing on its feet at the reference pose
(every contact in stick, every loop closed): mass matrix, bias, spring/damper forces, contact and loop Jacobians
and the constrained solve. An ``mj_step`` does more (collision, its soft-constraint solver, integration) and less
(no exact constraint solve), so the pair is an anchor, not a like-for-like ratio.
"""
from __future__ import annotations

import numpy as np

from cosim.benchmarks.registry import Samples, benchmark, time_call


def _standing_plant(robot: str):
    """The plant at the reference pose with the feet lowered onto the ground and every contact in stick."""
    import plant
    from cosim.verification.plant_3d_checks import _reference_state
    p = plant.Plant(robot)
    q, u = _reference_state(p, robot)
    iz = p.core.coordinate_names.index("z")
    low = min(p.core.station_position(q, p.core.body_index(c.body), np.array(c.pos))[2] - c.radius
              for c in p.spec.contacts)
    q[iz] -= low
    p.set_state(q, u, modes={c.name: "stick" for c in p.spec.contacts})
    return p


def _eval_samples(robot: str, n: int = 200, repeats: int = 10) -> Samples:
    from cosim.benchmarks.robots_bench import _step_samples
    p = _standing_plant(robot)
    values = time_call(lambda: p.core.eval_rhs(n), repeats=repeats, scale=1e6 / n)
    return Samples(values, baseline=f"mujoco mj_step, {robot} MJCF standing (0.5 ms step)",
                   baseline_values=_step_samples(robot))


@benchmark("plant.cassie_dynamics_eval", unit="us")
def cassie_dynamics_eval():
    """One evaluation of Cassie's constrained dynamics (32 speeds, 4 loops, 4 stick contacts), microseconds;
    median of 10 repeats of 200 evaluations; baseline: MuJoCo's mj_step of the same robot."""
    return _eval_samples("cassie")


@benchmark("plant.digit_dynamics_eval", unit="us")
def digit_dynamics_eval():
    """One evaluation of Digit's constrained dynamics (54 speeds, 6 loops, 8 stick sole corners), microseconds;
    median of 10 repeats of 200 evaluations; baseline: MuJoCo's mj_step of the same robot."""
    return _eval_samples("digit")
