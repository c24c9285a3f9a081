"""Typed errors of the model layer. Each message names the parameter, its value and what was expected."""


class ParameterError(ValueError):
    """A model parameter is out of its valid range (e.g. non-positive mass)."""


class SlipBoundError(ValueError):
    """The friction slip bound (3.20) vanishes or inverts for the given friction coefficient and slope."""


class DareError(ValueError):
    """A discrete algebraic Riccati equation (4.11) has no stabilising solution."""


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as float if it is finite and > 0, else raise :class:`ParameterError`."""
    v = float(value)
    if not (v > 0.0) or v != v or v == float("inf"):
        raise ParameterError(f"parameter {name} must be a finite positive number, got {value!r}")
    return v
