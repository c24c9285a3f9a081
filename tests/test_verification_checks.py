"""Every check of ``cosim verify`` is also a pytest test: one implementation, two entry points."""
import pytest

from cosim.verification import all_checks, run_check

CHECKS = all_checks()


def _marks(c):
    marks = [pytest.mark.slow] if c.slow else []
    if c.known_failure:  # runs, and must fail: the day it passes the entry has to go
        marks.append(pytest.mark.xfail(strict=True, reason=f"known failure: {c.known_failure}"))
    return marks


@pytest.mark.parametrize("c", [pytest.param(c, marks=_marks(c)) for c in CHECKS], ids=[c.name for c in CHECKS])
def test_check_meets_its_tolerance(c):
    r = run_check(c)
    assert r.error is None, r.error
    assert r.passed, f"{c.name}: measured {r.value:.3e} {c.unit}, tolerance {c.compare} {c.tolerance:.1e}"
