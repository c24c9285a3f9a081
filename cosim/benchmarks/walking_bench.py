"""Benchmarks of Cassie walking (issue 19): the walking controller's step cost and the real-time factor of the
three-FMU walk.

``walking.cassie_step_eval``: microseconds per ``walking_cassie.fmu`` communication step (``fmi2DoStep``, which
computes the outputs, i.e. one run of the walking law: references (3.23), outputs (3.22), IK, joint PD; +
``fmi2GetReal``) called from C, from the declaration's standing inputs; baseline: the same loop through fmpy.
Goal: <= 50 us (a 2 kHz controller). ``cosim.cassie_walking_realtime_factor``: the bundled ``cassie_walk_flat``
(plant_cassie.fmu + walking_cassie.fmu + alip_mpc.fmu) for ``RTF_STOP_TIME`` s in memory, simulated seconds per
wall second of the stepping loop, one sample per run.
"""
from __future__ import annotations

from .fmu_bench import c_step_cost, fmpy_step_cost
from .registry import Samples, benchmark

STEPS = 2000          # steps per C sample
REPEATS = 30
FMPY_STEPS = 200      # steps per fmpy sample (the baseline)
RTF_STOP_TIME = 1.0   # s of walking per real-time-factor sample
RTF_REPEATS = 3


@benchmark("walking.cassie_step_eval", unit="us")
def cassie_step_eval():
    """Microseconds per walking-controller doStep from C (goal <= 50 us), against the same loop through fmpy."""
    return Samples(c_step_cost("walking_cassie", STEPS, REPEATS), baseline="through fmpy",
                   baseline_values=fmpy_step_cost("walking_cassie", FMPY_STEPS, REPEATS))


@benchmark("cosim.cassie_walking_realtime_factor", unit="sim s / wall s")
def cassie_walking_realtime_factor():
    """Simulated seconds per wall second of the stepping loop of ``cassie_walk_flat`` (three FMUs, 1 kHz base
    step, MPC at 250 Hz), RTF_STOP_TIME s per run, median of RTF_REPEATS runs."""
    import cosim

    out = []
    for _ in range(RTF_REPEATS):
        r = cosim.run("cassie_walk_flat", out=False, stop_time=RTF_STOP_TIME)
        out.append(RTF_STOP_TIME / r.metrics["step_loop_wall_time"])
    return Samples(out)
