"""plant_digit.fmu: the hybrid Digit plant (plant/src: Simbody + SUNDIALS CVODE) as FMI 2.0 Co-Simulation.

C++ FMU built like plant_rabbit.fmu from the shared plant model and glue (fmus/plant_common); the robot is
``resources/digit.spec``, the flat specification of models/robots/digit.toml (floating torso, 20 motors, legs
with rod loops, arms, plane feet with four sole points each). Variables, the stance contact definition and the
Python reference: fmus/plant_common/plant_fmu.py.
"""
from __future__ import annotations

from fmus.plant_common.plant_fmu import declaration_3d

STATE_MAX = 448  # doubles of the plant's hybrid state the FMU state holds (Digit: 336)

FMU = declaration_3d(
    "digit", "Digit", "Hybrid Digit plant (Simbody + SUNDIALS CVODE, C++), every event inside each step",
    STATE_MAX, check_cases={"matches_reference": 16, "rebuild_from_sources": 4, "bench_steps": 10, "bench_repeats": 5, "libcosim_equals_fmpy": 4},
    lifecycle_cycles=1)
