"""Declarations of FMUs: one :class:`FMUDeclaration` per FMU, the single source of its interface.

From a declaration the toolchain generates ``modelDescription.xml``, the C header ``fmu_config.h`` (value
references, the ``ModelVariables`` and ``ModelState`` structs), the variable table ``fmu_variables.c`` used by
the generic layer for get/set and validation, and the FMU's section of ``docs/fmus.md``.

A declaration lives in ``fmus/<name>/declaration.py`` as the module attribute ``FMU``; see fmus/README.md.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Callable, Sequence

CAUSALITIES = ("parameter", "input", "output", "local")
TYPES = ("Real", "Integer")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class DeclarationError(ValueError):
    """A declaration is inconsistent (unknown causality, duplicate name, start outside its range, ...)."""


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Parameters
    ----------
    name : str
        C identifier, used verbatim in modelDescription.xml, the C struct and the docs.
    type : {"Real", "Integer"}
    causality : {"parameter", "input", "output", "local"}
    description : str
        One sentence; shown in modelDescription.xml and docs/fmus.md.
    unit : str
        SI unit ("m", "kg", "s", "m/s", "m/s2", "kg.m2/s", "1"); "" for Integer flags.
    start : float or int, optional
        Required for parameters and inputs.
    min, max : float, optional
        Inclusive bounds, enforced by fmi2SetReal/fmi2SetInteger (fmi2Error outside).
    allowed : tuple of int, optional
        For Integer variables: the only valid values (e.g. stance (-1, 1)).
    variability : str, optional
        Defaults: parameter "fixed", Real input/output "continuous", Integer "discrete".
    """

    name: str
    type: str
    causality: str
    description: str
    unit: str = ""
    start: float | int | None = None
    min: float | None = None
    max: float | None = None
    allowed: tuple[int, ...] = ()
    variability: str | None = None

    def resolved_variability(self) -> str:
        if self.variability:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"


def readme_doc(declaration_file: str) -> str:
    """The default ``doc`` of an FMU: its README.md (next to ``declaration_file``) below the title line."""
    from pathlib import Path

    readme = Path(declaration_file).with_name("README.md")
    if not readme.is_file():
        raise DeclarationError(f"{readme}: missing (the FMU's doc is read from it)")
    return readme.read_text().split("\n", 2)[2]


def Real(name, causality, description, unit="1", **kw) -> Variable:
    """Shorthand for a Real :class:`Variable`."""
    return Variable(name, "Real", causality, description, unit, **kw)


def Integer(name, causality, description, unit="", **kw) -> Variable:
    """Shorthand for an Integer :class:`Variable`."""
    return Variable(name, "Integer", causality, description, unit, **kw)


@dataclass(frozen=True)
class StateField:
    """A field of the model-internal ``ModelState`` struct (not visible to importers)."""

    ctype: str      # "double", "int", "double[2]"
    name: str
    doc: str        # unit and meaning, copied into the C comment


@dataclass
class Case:
    """One test run of an FMU: fixed parameters, then ``len(inputs)`` communication steps of size ``h``.

    ``inputs[k]`` holds the input values set before step k (names of input variables); unspecified inputs keep
    their start value.
    """

    params: dict
    inputs: list[dict]
    h: float
    start_time: float = 0.0


@dataclass
class FMUDeclaration:
    """Everything that defines one FMU.

    Parameters
    ----------
    name : str
        Model identifier and file name (``fmus/<name>.fmu``).
    description : str
        One line for modelDescription.xml.
    variables : sequence of Variable
        In value-reference order (vr = index).
    doc : str, optional
        Markdown: the equations and behaviour, for docs/fmus.md. Default: the FMU's README.md (shipped as
        ``documentation/README.md``) below its title line, filled in by ``fmus.build.load_declaration``, so that
        the equations are written once (:func:`readme_doc`).
    state : sequence of StateField
        Internal state of the model file.
    casadi_functions : callable () -> list of casadi.Function
        The numerical code; each function is generated to C as ``<name>_<function name>``. This and the next
        two hooks, when not passed, are the declaration module's functions of the same name (filled in by
        ``fmus.build.load_declaration``, like ``directory``); a stateless FMU's module may define
        ``step_outputs(parameters, inputs) -> dict`` instead of ``reference`` (:meth:`stateless_reference`).
    model_c : str
        File name of the thin model file next to the declaration.
    random_cases : callable (numpy Generator, n) -> list of Case
        Random test runs for ``fmu.<name>.matches_reference`` and ``libcosim_equals_fmpy``.
    reference : callable (Case) -> list of dict
        Python reference outputs after each step of a case (output name -> value).
    lifecycle_inputs : dict, optional
        Parameters and inputs the C lifecycle/benchmark driver sets in initialisation mode.
    extra_sources : tuple of str
        More hand-written ``.c`` files, compiled (strict warnings) and shipped in ``sources/``: names in the FMU
        folder, or repository-relative paths of C shared by several FMUs (``fmus/qp/dense_qp.c``; the headers of
        its folder are shipped too).
    codegen_sources : tuple of str
        Repository-relative files or folders the CasADi formulation imports; a change there rebuilds the FMU.
    step_size : float
        Nominal communication step for benchmarks and the lifecycle driver (s).
    cxx_sources : tuple of str
        C++17 sources compiled into the FMU (``-std=c++17 -UNDEBUG``, hidden visibility) and shipped in
        ``sources/``: names in the FMU folder or repository-relative paths (e.g. ``plant/src/hybrid.cpp``).
    cxx_headers : tuple of str
        Repository-relative headers the C/C++ sources include, shipped in ``sources/`` (headers in the FMU
        folder are always shipped).
    include_dirs : tuple of str
        System include directories (e.g. ``/usr/include/simbody``), named in the shipped build description.
    link_libs : tuple of str
        Shared system libraries the binary needs at run time, as linker arguments (``-lSimTKsimbody``).
    static_libs : tuple of str
        Static archives linked into the binary with their symbols hidden (``-Wl,--exclude-libs,ALL``).
    resources : callable (Path) -> None, optional
        Writes the FMU's ``resources/`` files into the given folder at build time.
    model_hooks : bool
        The model file also implements ``model_instantiate`` / ``model_free`` (heap data outside the plain
        FMU state, e.g. a C++ object, and the resource location).
    lifecycle_cycles : int
        Instantiate/run/free cycles of ``fmu.<name>.lifecycle`` under valgrind (1000; fewer for FMUs whose
        instantiation is expensive under valgrind).
    """

    name: str
    description: str
    variables: Sequence[Variable]
    doc: str | None = None
    casadi_functions: Callable[[], list] | None = None
    random_cases: Callable | None = None
    reference: Callable | None = None
    state: Sequence[StateField] = ()
    model_c: str = "model.c"
    step_size: float = 1e-3
    lifecycle_inputs: dict = field(default_factory=dict)
    extra_sources: tuple = ()
    codegen_sources: tuple = ("controllers", "models")
    cxx_sources: tuple = ()
    cxx_headers: tuple = ()
    include_dirs: tuple = ()
    link_libs: tuple = ()
    static_libs: tuple = ()
    resources: Callable | None = None
    model_hooks: bool = False
    lifecycle_cycles: int = 1000
    check_cases: dict = field(default_factory=dict)
    directory: str = ""   # filled by the loader: fmus/<name>

    def __post_init__(self):
        self.validate()

    # -- queries -----------------------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise KeyError(f"{self.name}: unknown variable {name!r}; valid names: {[v.name for v in self.variables]}")

    def var(self, name: str) -> Variable:
        return self.variables[self.vr(name)]

    def by_causality(self, causality: str) -> list[Variable]:
        return [v for v in self.variables if v.causality == causality]

    def start_values(self, causality: str, overrides: dict | None = None) -> dict:
        """Name -> start value of the variables of one causality ("parameter", "input"), then ``overrides``
        (e.g. a :class:`Case`'s ``params``) on top."""
        values = {v.name: v.start for v in self.by_causality(causality)}
        values.update(overrides or {})
        return values

    def stateless_reference(self, step_outputs: Callable[[dict, dict], dict], case: Case) -> list[dict]:
        """The reference of a stateless FMU (its outputs depend on its parameters and inputs only):
        ``step_outputs(parameters, inputs)`` with the values of :meth:`start_values` and :meth:`held_inputs`
        during each step of ``case``."""
        parameters = self.start_values("parameter", case.params)
        return [step_outputs(parameters, inputs) for inputs in self.held_inputs(case)]

    def held_inputs(self, case: Case):
        """The input values during each step of ``case`` as an importer holds them: the start values, then
        ``case.inputs[k]`` on top of the values of step k - 1 (an input keeps its value until it is set again)."""
        held = self.start_values("input")
        for inp in case.inputs:
            held.update(inp)
            yield dict(held)

    # -- validation --------------------------------------------------------------------------------------
    def validate(self) -> None:
        if not _NAME.match(self.name):
            raise DeclarationError(f"FMU name {self.name!r} must be a C identifier")
        seen = set()
        for v in self.variables:
            where = f"{self.name}.{v.name}"
            if not _NAME.match(v.name):
                raise DeclarationError(f"{where}: variable name must be a C identifier")
            if v.name in seen:
                raise DeclarationError(f"{where}: declared twice")
            seen.add(v.name)
            if v.type not in TYPES:
                raise DeclarationError(f"{where}: type must be one of {TYPES}, got {v.type!r}")
            if v.causality not in CAUSALITIES:
                raise DeclarationError(f"{where}: causality must be one of {CAUSALITIES}, got {v.causality!r}")
            if v.causality in ("parameter", "input") and v.start is None:
                raise DeclarationError(f"{where}: a {v.causality} needs a start value")
            if v.start is not None:
                s = float(v.start)
                if not math.isfinite(s):
                    raise DeclarationError(f"{where}: start must be finite, got {v.start!r}")
                if (v.min is not None and s < v.min) or (v.max is not None and s > v.max):
                    raise DeclarationError(f"{where}: start {v.start} outside [{v.min}, {v.max}]")
                if v.allowed and int(v.start) not in v.allowed:
                    raise DeclarationError(f"{where}: start {v.start} not in allowed values {v.allowed}")
            if v.allowed and v.type != "Integer":
                raise DeclarationError(f"{where}: allowed values are for Integer variables only")
            if len(v.allowed) > 8:
                raise DeclarationError(f"{where}: at most 8 allowed values")
        if not self.by_causality("output"):
            raise DeclarationError(f"{self.name}: an FMU needs at least one output")
