"""Benchmarks of the project, run by ``cosim bench`` (never timed asserts in the tests).

Each module ``*_bench.py`` registers benchmarks with :func:`benchmark`. A benchmark function returns a
:class:`Samples` with the measured repeats and, optionally, a baseline measured side by side in the same run.
"""
from .registry import BenchResult, Samples, all_benchmarks, benchmark, run_benchmarks, time_call

__all__ = ["BenchResult", "Samples", "all_benchmarks", "benchmark", "run_benchmarks", "time_call"]
