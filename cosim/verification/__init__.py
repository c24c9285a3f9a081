"""Verification checks of the project: one implementation, run by ``cosim verify`` and by pytest.

Each module ``*_checks.py`` in this package registers its checks with :func:`check`. A check is a function
that returns the measured value; the decorator holds its name, tolerance and unit, so a table, a JSON file
and a pytest parametrisation are all generated from the same declarations.
"""
from .registry import Check, CheckResult, all_checks, check, count, full_runs, run_check, run_checks

__all__ = ["Check", "CheckResult", "all_checks", "check", "count", "full_runs", "run_check", "run_checks"]
