"""plant_cassie.fmu: the hybrid Cassie plant (plant/src: Simbody + SUNDIALS CVODE) as FMI 2.0 Co-Simulation.

C++ FMU built like plant_rabbit.fmu from the shared plant model and glue (fmus/plant_common); the robot is
``resources/cassie.spec``, the flat specification of models/robots/cassie.toml (floating pelvis, 10 motors, two
ball joints and four point loops, knee and heel springs, line feet with toe and heel contact spheres). Variables,
the stance contact definition and the Python reference: fmus/plant_common/plant_fmu.py.
"""
from __future__ import annotations

from fmus.plant_common.plant_fmu import declaration_3d

STATE_MAX = 320  # doubles of the plant's hybrid state the FMU state holds (Cassie: 226)

FMU = declaration_3d(
    "cassie", "Cassie", "Hybrid Cassie plant (Simbody + SUNDIALS CVODE, C++), every event inside each step",
    STATE_MAX, check_cases={"matches_reference": 30, "rebuild_from_sources": 6, "bench_steps": 20, "bench_repeats": 5, "libcosim_equals_fmpy": 6},
    lifecycle_cycles=1)
