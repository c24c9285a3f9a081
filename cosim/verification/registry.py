"""Registry of verification checks (the single source for ``cosim verify`` and the pytest suite)."""
from __future__ import annotations

import importlib
import math
import os
import pkgutil
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

_CHECKS: dict[str, "Check"] = {}

# Environment variable that selects the full-length runs of the checks that have a short default
# (``cosim verify --full``, ``pytest --full``): more random cases, longer walks, more cycles.
FULL_ENV = "COSIM_VERIFY_FULL"


def full_runs() -> bool:
    """True when the full-length variant of every check is requested (``COSIM_VERIFY_FULL=1``)."""
    value = os.environ.get(FULL_ENV, "")
    if value not in ("", "0", "1"):
        raise ValueError(f"{FULL_ENV} must be 0 or 1, got {value!r}")
    return value == "1"


def count(short: int, full: int) -> int:
    """The number of cases (or cycles, steps, seconds) of a check: ``short`` by default, ``full`` with
    ``--full``. The short count is chosen so that the check still fails when its property is broken."""
    return full if full_runs() else short


@dataclass(frozen=True)
class Check:
    """A declared verification check.

    Attributes
    ----------
    name : str
        Dotted name, e.g. ``alip.periodic_orbit_fixed_point``.
    tolerance : float
        The bar the measured value must meet.
    unit : str
        Unit of the value and the tolerance (``"-"`` for dimensionless, ``"rel"`` for relative errors).
    compare : str
        ``"<="`` (value <= tolerance, the default: errors, residuals, drifts) or ``">="`` (value >= tolerance).
    func : callable
        Returns the measured value (float), or ``(value, details_dict)``.
    slow : bool
        A long run (minutes): its pytest test carries the ``slow`` marker (CI runs it; ``-m "not slow"`` skips).
    """

    name: str
    tolerance: float
    unit: str
    compare: str
    func: Callable[[], object]
    doc: str = ""
    slow: bool = False


@dataclass
class CheckResult:
    name: str
    value: float
    tolerance: float
    unit: str
    passed: bool
    details: dict = field(default_factory=dict)
    seconds: float = 0.0
    error: str | None = None
    compare: str = "<="

    @property
    def compare_le(self) -> bool:
        return self.compare == "<="

    def as_json(self) -> dict:
        value = self.value if math.isfinite(self.value) else None
        out = {"name": self.name, "value": value, "tolerance": self.tolerance, "unit": self.unit,
               "passed": self.passed, "seconds": round(self.seconds, 3)}
        if self.details:
            out["details"] = self.details
        if self.error:
            out["error"] = self.error
        return out


def check(name: str, tolerance: float, unit: str = "-", compare: str = "<=", slow: bool = False):
    """Decorator registering ``func`` as the verification check ``name``."""
    if compare not in ("<=", ">="):
        raise ValueError(f"check {name!r}: compare must be '<=' or '>=', got {compare!r}")

    def register(func):
        if name in _CHECKS:
            raise ValueError(f"check {name!r} is registered twice ({func.__module__} and "
                             f"{_CHECKS[name].func.__module__})")
        _CHECKS[name] = Check(name, float(tolerance), unit, compare, func, (func.__doc__ or "").strip(), slow)
        return func

    return register


def _load_check_modules() -> None:
    package = importlib.import_module(__package__)
    for info in pkgutil.iter_modules(package.__path__):
        if info.name.endswith("_checks"):
            importlib.import_module(f"{__package__}.{info.name}")


def all_checks() -> list[Check]:
    """Every registered check, in name order (check modules are imported on first use)."""
    _load_check_modules()
    return [_CHECKS[k] for k in sorted(_CHECKS)]


def run_check(c: Check) -> CheckResult:
    """Run one check; an exception inside it is a failed check with the error recorded, never a crash."""
    start = time.perf_counter()
    details: dict = {}
    try:
        out = c.func()
        if isinstance(out, tuple):
            value, details = out
        else:
            value = out
        value = float(value)
        if c.compare == "<=":
            passed = bool(math.isfinite(value) and value <= c.tolerance)
        else:
            passed = bool(math.isfinite(value) and value >= c.tolerance)
        error = None
    except Exception as exc:  # reported, not raised: one broken check must not hide the others
        value, passed = float("nan"), False
        error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=6)}"
    return CheckResult(c.name, value, c.tolerance, c.unit, passed, details,
                       time.perf_counter() - start, error, c.compare)


def run_checks(pattern: str | None = None) -> list[CheckResult]:
    """Run every check whose name contains ``pattern`` (all when None)."""
    return [run_check(c) for c in all_checks() if pattern is None or pattern in c.name]
