"""FMU toolchain: declarations (``declaration``), generators (``generate``) and test harnesses (``harness``)."""
from .spec import Case, DeclarationError, FMUDeclaration, Integer, Real, StateField, Variable, readme_doc

__all__ = ["Case", "DeclarationError", "FMUDeclaration", "Integer", "Real", "StateField", "Variable", "readme_doc"]
