"""Benchmarks of the 3D plant (Cassie, Digit): cost of one constrained dynamics evaluation and the realtime factor
standing under PD, side by side with MuJoCo stepping the generated MJCF of the same robot in the same run
(``mujoco.*_step``'s measurement; the standing pose and PD law are those of ``robots_bench``).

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
    from cosim.verification.plant_3d_checks import reference_state
    p = plant.Plant(robot)
    q, u = reference_state(p, robot)
    iz = p.core.coordinate_names.index("z")
    low = min(p.core.station_position(q, p.core.body_index(c.body), np.array(c.pos))[2] - c.radius
              for c in p.spec.contacts)
    q[iz] -= low
    p.set_state(q, u, modes={c.name: "stick" for c in p.spec.contacts})
    return p


def _eval_samples(robot: str, n: int = 200, repeats: int = 10) -> Samples:
    from cosim.benchmarks.robots_bench import step_samples
    p = _standing_plant(robot)
    values = time_call(lambda: p.core.eval_rhs(n), repeats=repeats, scale=1e6 / n)
    return Samples(values, baseline=f"mujoco mj_step, {robot} MJCF standing (0.5 ms step)",
                   baseline_values=step_samples(robot))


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


def _plant_standing_factor(robot: str, duration: float) -> float:
    """Simulated seconds per wall second of the plant standing under the joint PD law of ``robots_bench`` (same
    gains and limits) about its static standing equilibrium (controllers.standing_pd.standing_controller; torques
    recomputed every 1 ms)."""
    import time

    from controllers.standing_pd import CONTROL_DT, standing_controller
    from cosim.verification.plant_3d_contact_checks import equilibrium
    p, eq = equilibrium(robot, 0.0, 1.0)
    ctl = standing_controller(p, robot, eq)
    p.set_torques(eq.tau)
    p.set_state(eq.q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    iz = p.core.coordinate_names.index("z")
    depth, wall = 0.0, 0.0
    while p.t < duration - 1e-9:
        t0 = time.perf_counter()
        ctl.step(CONTROL_DT)
        wall += time.perf_counter() - t0
        depth = max(depth, -min(p.contact_position(c)[2] - s.radius for c, s in zip(p.contact_names, p.spec.contacts)))
    if not p.q[iz] > 0.7 or depth > 1e-3:  # as step_samples: a fallen robot is not a standing benchmark
        raise RuntimeError(f"{robot} did not stand in the plant during the benchmark (base height {p.q[iz]:.3f} m, "
                           f"deepest contact point {depth:.4f} m below the ground)")
    return p.t / wall


def _mujoco_standing_factor(robot: str, duration: float, repeats: int = 3) -> list[float]:
    """MuJoCo's side in the same run: simulated seconds per second spent in ``mj_step`` (0.5 ms steps) of the
    generated MJCF standing under the same PD law."""
    from cosim.benchmarks.robots_bench import standing_sim
    out = []
    for _ in range(repeats):
        sim = standing_sim(robot)
        steps = round(duration / sim.model.opt.timestep)
        out.append(steps * sim.model.opt.timestep / sim.run(steps))
    return out


@benchmark("plant.cassie_realtime_factor", unit="sim s / wall s")
def cassie_realtime_factor():
    """Cassie standing in the plant under the robots_bench joint PD gains about its static equilibrium (with the
    feedforward and the pelvis-roll term; see plant_3d_contact_checks), 0.3 s simulated, median of 3; baseline:
    MuJoCo stepping the generated MJCF under the robots_bench law from its kinematic pose."""
    return Samples([_plant_standing_factor("cassie", 0.3) for _ in range(3)],
                   baseline="mujoco mj_step, cassie MJCF standing under the robots_bench PD law (time in mj_step only)",
                   baseline_values=_mujoco_standing_factor("cassie", 0.3))


@benchmark("plant.digit_realtime_factor", unit="sim s / wall s")
def digit_realtime_factor():
    """Digit standing in the plant under the robots_bench joint PD gains about its static equilibrium (with the
    feedforward), 0.3 s simulated, median of 3; baseline: MuJoCo stepping the generated MJCF under the
    robots_bench law from its kinematic pose. Raises if the plant's Digit does not stand."""
    return Samples([_plant_standing_factor("digit", 0.3) for _ in range(3)],
                   baseline="mujoco mj_step, digit MJCF standing under the robots_bench PD law (time in mj_step only)",
                   baseline_values=_mujoco_standing_factor("digit", 0.3))
