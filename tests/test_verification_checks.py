"""Every check of ``cosim verify`` is also a pytest test: one implementation, two entry points."""
import pytest

from cosim.verification import all_checks, run_check

CHECKS = all_checks()


@pytest.mark.parametrize("c", [pytest.param(c, marks=pytest.mark.slow) if c.slow else c for c in CHECKS],
                         ids=[c.name for c in CHECKS])
def test_check_meets_its_tolerance(c):
    r = run_check(c)
    assert r.error is None, r.error
    assert r.passed, f"{c.name}: measured {r.value:.3e} {c.unit}, tolerance {c.compare} {c.tolerance:.1e}"
