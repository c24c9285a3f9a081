"""Registry of verification checks (the single source for ``cosim verify`` and the pytest suite)."""
from __future__ import annotations

import inspect
import math
import os
import re
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

from cosim.plugins import import_modules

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
    equations : tuple of str
        The thesis equations, figures, tables and sections the check verifies, in thesis order (see
        :func:`parse_references`): those its docstring cites plus those given by ``@check(equations=...)``.
        Empty for a check of software behaviour (FMU exports, valgrind, bad input, the command line).
    known_failure : str
        Non-empty for a check that is known not to meet its bar yet: why (the open issue). It still runs and is
        reported as failing by ``cosim verify``; its pytest test is a strict expected failure, so that it turns
        the suite red the day it passes (and the entry must go).
    """

    name: str
    tolerance: float
    unit: str
    compare: str
    func: Callable[[], object]
    doc: str = ""
    slow: bool = False
    equations: tuple[str, ...] = ()
    known_failure: str = ""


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

    def as_json(self) -> dict:
        value = self.value if math.isfinite(self.value) else None
        out = {"name": self.name, "value": value, "tolerance": self.tolerance, "unit": self.unit,
               "passed": self.passed, "seconds": round(self.seconds, 3)}
        if self.details:
            out["details"] = self.details
        if self.error:
            out["error"] = self.error
        return out


def check(name: str, tolerance: float, unit: str = "-", compare: str = "<=", slow: bool = False,
          equations: tuple[str, ...] = (), known_failure: str = ""):
    """Decorator registering ``func`` as the verification check ``name``.

    ``equations`` names the thesis references the check verifies that its docstring does not cite, each entry
    one reference or range as :func:`parse_reference` reads it, e.g. ``equations=("(3.12)", "(4.9)-(4.11)",
    "Fig. 3.5")``. The check's :attr:`Check.equations` are these plus the references found in its docstring.
    """
    if compare not in ("<=", ">="):
        raise ValueError(f"check {name!r}: compare must be '<=' or '>=', got {compare!r}")
    if isinstance(equations, str):
        raise TypeError(f"check {name!r}: equations must be a tuple of references, got the string {equations!r}")

    def register(func):
        if name in _CHECKS:
            raise ValueError(f"check {name!r} is registered twice ({func.__module__} and "
                             f"{_CHECKS[name].func.__module__})")
        doc = inspect.cleandoc(func.__doc__ or "")
        try:
            cited = parse_references(doc)
        except ValueError as exc:
            raise ValueError(f"check {name!r}: its docstring {exc}") from None
        declared = []
        for entry in equations:
            try:
                declared += parse_reference(entry)
            except ValueError as exc:
                raise ValueError(f"check {name!r}: equations entry {entry!r} {exc}") from None
        _CHECKS[name] = Check(name, float(tolerance), unit, compare, func, doc, slow,
                              thesis_order(cited + declared), known_failure)
        return func

    return register


# ---- thesis references ----------------------------------------------------------------------------------
#
# What Gibson (2023) numbers, per chapter (Appendices A and B count as chapters "A" and "B"): the last
# equation, figure, table and section. A reference beyond these is a typo, reported at registration.
THESIS_EQUATIONS = {"2": 1, "3": 23, "4": 14, "5": 9, "A": 18, "B": 6}
THESIS_SUBEQUATIONS = {"A.17": 2}  # (A.17.1) friction cone, (A.17.2) torque limit
THESIS_FIGURES = {"1": 1, "2": 4, "3": 15, "4": 12, "5": 5, "A": 7, "B": 1}
THESIS_TABLES = {"4": 3, "5": 1, "B": 2}
THESIS_SECTIONS = {"1": 3, "2": 5, "3": 8, "4": 7, "5": 7, "6": 2, "A": 7, "B": 2}

_EQ = r"\((?P<{0}>[2-5AB]\.\d+(?:\.\d+)?)\)"
_REFERENCE = re.compile(
    _EQ.format("eq") + r"(?:\s*[-\u2013]\s*" + _EQ.format("eq_end") + ")?"
    r"|\b(?:Fig\.?|Figure)\s*(?P<fig>[1-5AB]\.\d+)(?P<panel>[a-z]?)\b"
    r"|\bTable\s+(?P<table>[2-5AB]\.\d+)\b"
    r"|(?:\bSect\.|\bSection|\u00a7)\s*(?P<sect>[1-6AB](?:\.\d+){0,2})\b")
_KIND_GROUPS = ("eq", "fig", "table", "sect")  # thesis order within a chapter


def _chapter_and_numbers(number: str) -> tuple[str, list[int]]:
    chapter, *rest = number.split(".")
    return chapter, [int(n) for n in rest]


def _equation(number: str) -> str:
    """``"(3.12)"`` for ``"3.12"``, after checking that the thesis has that equation."""
    chapter, numbers = _chapter_and_numbers(number)
    last = THESIS_EQUATIONS[chapter]
    if not 1 <= numbers[0] <= last:
        raise ValueError(f"cites ({number}), but chapter {chapter} has equations ({chapter}.1)-({chapter}.{last})")
    if len(numbers) == 2:
        parent = f"{chapter}.{numbers[0]}"
        if not 1 <= numbers[1] <= THESIS_SUBEQUATIONS.get(parent, 0):
            raise ValueError(f"cites ({number}), but the thesis has no such part of ({parent})")
    return f"({number})"


def _equation_range(start: str, end: str) -> list[str]:
    """Every equation from ``start`` to ``end`` (``"4.9"``, ``"4.11"``): the same chapter (or the same parent
    equation for parts like A.17.1), ``end`` after ``start``."""
    prefix_a, _, last_a = start.rpartition(".")
    prefix_b, _, last_b = end.rpartition(".")
    if prefix_a != prefix_b or int(last_b) <= int(last_a):
        raise ValueError(f"cites the range ({start})-({end}), which is not increasing within one chapter")
    return [_equation(f"{prefix_a}.{n}") for n in range(int(last_a), int(last_b) + 1)]


def _numbered(kind: str, label: str, number: str, last_per_chapter: dict, suffix: str = "") -> str:
    chapter, numbers = _chapter_and_numbers(number)
    last = last_per_chapter.get(chapter, 0)
    if not numbers or not 1 <= numbers[0] <= last:
        raise ValueError(f"cites {label} {number}{suffix}, but chapter {chapter} has "
                         + (f"{kind}s {chapter}.1-{chapter}.{last}" if last else f"no {kind}"))
    return f"{label} {number}{suffix}"


def _references_of(match: re.Match) -> list[str]:
    if match["eq"]:
        return _equation_range(match["eq"], match["eq_end"]) if match["eq_end"] else [_equation(match["eq"])]
    if match["fig"]:
        return [_numbered("figure", "Fig.", match["fig"], THESIS_FIGURES, match["panel"])]
    if match["table"]:
        return [_numbered("table", "Table", match["table"], THESIS_TABLES)]
    number = match["sect"]
    if "." not in number:  # a whole chapter or appendix
        if number not in THESIS_SECTIONS:
            raise ValueError(f"cites Sect. {number}, but the thesis has no chapter {number}")
        return [f"Sect. {number}"]
    return [_numbered("section", "Sect.", number, THESIS_SECTIONS)]


def parse_references(text: str) -> list[str]:
    """The thesis references cited in ``text``, in canonical form, in order of appearance, each once.

    Recognised (anything else, e.g. ``[8]`` or ``(0.5)``, is not a thesis reference):

    - equations ``(3.10)``, ``(A.12)``, parts ``(A.17.1)``; a range ``(4.9)-(4.11)`` stands for each equation
      of it: ``(4.9)``, ``(4.10)``, ``(4.11)``;
    - figures ``Fig 3.4a``, ``Fig. 3.5``, ``Figure A.7`` -> ``Fig. 3.4a``, ``Fig. 3.5``, ``Fig. A.7``;
    - tables ``Table 4.3``; sections ``Sect. 3.7.1``, ``Section 4.3`` -> ``Sect. 3.7.1``, ``Sect. 4.3``.

    Raises ValueError for a reference the thesis does not have, e.g. ``(3.42)`` or ``Fig. 4.20``.
    """
    found: list[str] = []
    for match in _REFERENCE.finditer(text):
        found += [r for r in _references_of(match) if r not in found]
    return found


def parse_reference(entry: str) -> list[str]:
    """One explicit reference or range (an ``@check(equations=...)`` entry), e.g. ``"(4.9)-(4.11)"``: its
    references as :func:`parse_references` gives them. Raises ValueError unless ``entry`` is exactly that."""
    match = _REFERENCE.fullmatch(entry.strip()) if isinstance(entry, str) else None
    if match is None:
        raise ValueError("is not a thesis reference (write e.g. '(3.12)', '(4.9)-(4.11)', 'Fig. 3.4a', "
                         "'Table 4.3' or 'Sect. 3.7.1')")
    return _references_of(match)


def reference_chapter(reference: str) -> str:
    """The chapter (``"3"``) or appendix (``"A"``) of a canonical reference, e.g. ``"Fig. 3.4a"`` -> ``"3"``."""
    return _parts(reference)[1]


def reference_sort_key(reference: str) -> tuple:
    """Thesis order: chapters 2, 3, 4, 5, then appendices A, B; within a chapter equations, figures, tables,
    sections, each numerically (``(3.9)`` before ``(3.10)``, ``Fig. 3.4`` before ``Fig. 3.4a``)."""
    kind, chapter, numbers, panel = _parts(reference)
    chapter_key = (0, int(chapter), "") if chapter.isdigit() else (1, 0, chapter)
    return chapter_key, kind, numbers, panel


def _parts(reference: str) -> tuple[int, str, list[int], str]:
    match = _REFERENCE.fullmatch(reference)
    if match is None:
        raise ValueError(f"{reference!r} is not a thesis reference")
    kind = next(i for i, group in enumerate(_KIND_GROUPS) if match[group])
    chapter, numbers = _chapter_and_numbers(match[_KIND_GROUPS[kind]])
    return kind, chapter, numbers, match["panel"] or ""


def thesis_order(references) -> tuple[str, ...]:
    """``references`` without repeats, sorted by :func:`reference_sort_key`."""
    return tuple(sorted(set(references), key=reference_sort_key))


def index_by_reference(checks) -> list[tuple[str, list[Check]]]:
    """``(reference, checks verifying it)`` for every reference of ``checks``, in thesis order."""
    by_reference: dict[str, list[Check]] = {}
    for c in checks:
        for reference in c.equations:
            by_reference.setdefault(reference, []).append(c)
    return [(reference, by_reference[reference]) for reference in thesis_order(by_reference)]


def _load_check_modules() -> None:
    import_modules(__package__, "_checks")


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
