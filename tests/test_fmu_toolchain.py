"""The FMU toolchain: declarations are validated, generated files agree with them, builds are incremental."""
import os
import sys

import pytest

from fmus import build
from fmus.toolchain import Case, DeclarationError, FMUDeclaration, Integer, Real, generate
from fmus.toolchain.harness import FMI2_FUNCTIONS


def _decl(variables):
    return FMUDeclaration(name="demo", description="d", doc="", variables=variables,
                          casadi_functions=lambda: [], random_cases=lambda rng, n: [], reference=lambda c: [])



_LOADED_DECLARATION = """
from fmus.toolchain import FMUDeclaration, Real

def casadi_functions():
    return []

def random_cases(rng, n):
    return []
{extra}
FMU = FMUDeclaration(name="{name}", description="d", variables=[Real("k", "parameter", "gain", start=1.0),
                                                               Real("u", "input", "u", start=0.0),
                                                               Real("y", "output", "y")])
"""


def _load(tmp_path, monkeypatch, name, extra="", readme="# title\n\nThe equations.\n"):
    folder = tmp_path / name
    folder.mkdir()
    (folder / "declaration.py").write_text(_LOADED_DECLARATION.format(name=name, extra=extra))
    if readme is not None:
        (folder / "README.md").write_text(readme)
    monkeypatch.setattr(build, "FMUS_DIR", tmp_path)
    monkeypatch.delitem(sys.modules, f"fmus.{name}.declaration", raising=False)
    return build.load_declaration(name)


def test_loader_takes_the_modules_functions_the_readme_and_a_stateless_reference(tmp_path, monkeypatch):
    decl = _load(tmp_path, monkeypatch, "demo_loaded", extra="""
def step_outputs(P, x):
    return {"y": P["k"] * x["u"]}
""")
    mod = sys.modules["fmus.demo_loaded.declaration"]
    assert decl.casadi_functions is mod.casadi_functions and decl.random_cases is mod.random_cases
    assert decl.doc == "The equations.\n"
    # the parameter from the case, the input held over the second step, the start value before it is set
    case = Case(params={"k": 2.0}, inputs=[{}, {"u": 3.0}, {}], h=0.1)
    assert decl.reference(case) == [{"y": 0.0}, {"y": 6.0}, {"y": 6.0}]


def test_loader_names_the_file_of_a_declaration_without_reference(tmp_path, monkeypatch):
    with pytest.raises(DeclarationError, match=r"demo_noref/declaration\.py: no function reference\(\)"):
        _load(tmp_path, monkeypatch, "demo_noref")


def test_loader_names_the_missing_readme_of_a_declaration_without_doc(tmp_path, monkeypatch):
    with pytest.raises(DeclarationError, match=r"demo_noreadme/README\.md: missing"):
        _load(tmp_path, monkeypatch, "demo_noreadme", extra="\ndef reference(case):\n    return []\n", readme=None)


def test_declaration_rejects_a_duplicate_variable():
    with pytest.raises(DeclarationError, match=r"demo\.a: declared twice"):
        _decl([Real("a", "input", "x", start=0.0), Real("a", "output", "y")])


def test_declaration_rejects_a_start_value_outside_its_range():
    with pytest.raises(DeclarationError, match=r"demo\.m: start -1\.0 outside \[0\.0, None\]"):
        _decl([Real("m", "parameter", "mass", "kg", start=-1.0, min=0.0), Real("y", "output", "y")])


def test_declaration_requires_start_values_for_parameters_and_inputs():
    with pytest.raises(DeclarationError, match=r"demo\.u: a input needs a start value"):
        _decl([Real("u", "input", "x"), Real("y", "output", "y")])


def test_declaration_rejects_an_unknown_causality():
    with pytest.raises(DeclarationError, match=r"causality must be one of"):
        _decl([Real("u", "inputs", "x", start=0.0), Real("y", "output", "y")])


def test_unknown_unit_is_named_in_the_error():
    d = _decl([Real("u", "input", "x", "furlong", start=0.0), Real("y", "output", "y")])
    with pytest.raises(ValueError, match=r"unit 'furlong' is not in the toolchain's unit table"):
        generate.model_description(d, [])


@pytest.mark.parametrize("name", build.fmu_names())
def test_model_description_matches_the_declaration(name):
    from fmpy import read_model_description

    decl = build.load_declaration(name)
    md = read_model_description(str(build.ensure_built(name)), validate=True)
    assert [v.name for v in md.modelVariables] == [v.name for v in decl.variables]
    for v, mv in zip(decl.variables, md.modelVariables):
        assert mv.valueReference == decl.vr(v.name)
        assert mv.causality == v.causality and mv.type == v.type
        if v.start is not None:
            assert float(mv.start) == float(v.start)
        if v.type == "Real" and v.unit not in ("", "1"):
            assert mv.unit == v.unit


@pytest.mark.parametrize("name", build.fmu_names())
def test_guid_in_the_binary_equals_the_model_description(name):
    from fmpy import read_model_description

    md = read_model_description(str(build.ensure_built(name)))
    header = (build.BUILD_DIR / name / "sources" / "fmu_config.h").read_text()
    assert f'#define INSTANTIATION_TOKEN "{md.guid}"' in header


def test_docs_are_generated_from_the_current_declarations():
    decls = [build.load_declaration(n) for n in build.fmu_names()]
    assert build.DOCS_FILE.read_text() == generate.docs(decls), "run `cosim fmus build` and commit docs/fmus.md"


def test_second_build_is_a_no_op():
    name = "impact_map"
    path = build.ensure_built(name)
    before = os.stat(path).st_mtime_ns
    build.build_one(name, quiet=True)
    assert os.stat(path).st_mtime_ns == before


def test_every_fmi2_function_is_counted_once():
    # 25 common + 10 Model Exchange + 9 Co-Simulation functions of the FMI 2.0.1 headers
    assert len(FMI2_FUNCTIONS) == len(set(FMI2_FUNCTIONS)) == 44
    header = (build.FMI2_DIR / "fmi2Functions.h").read_text()
    for f in FMI2_FUNCTIONS:
        assert f"{f}TYPE" in header
