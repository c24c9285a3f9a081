"""The index from thesis equation to check: reference parsing, registration errors, docs/verification.md."""
import re

import pytest

from cosim.verification import all_checks, registry
from cosim.verification.docs import PAGE, render
from cosim.verification.registry import parse_reference, parse_references, reference_chapter, thesis_order


def test_parse_references_reads_equations_ranges_figures_tables_and_sections():
    text = ("Closed form of (3.10); the DARE (4.9)-(4.11) and (A.3)-(A.4); (3.16)/(4.6); cone (A.17.1); "
            "Fig 3.4a, Fig. 3.5, Figure A.7 and Fig A.6; Table 4.3; Sect. 3.7.1 and Section 4.3; again (3.10).")
    assert parse_references(text) == [
        "(3.10)", "(4.9)", "(4.10)", "(4.11)", "(A.3)", "(A.4)", "(3.16)", "(4.6)", "(A.17.1)",
        "Fig. 3.4a", "Fig. 3.5", "Fig. A.7", "Fig. A.6", "Table 4.3", "Sect. 3.7.1", "Sect. 4.3"]


def test_parse_references_ignores_what_is_not_a_thesis_reference():
    assert parse_references("ALIP-1step [8], mu (0.5), 2 s (1.5 s with --full), u = (0.26863, -0.26297), "
                            "tolerance (1.0), x_{k+2}") == []


def test_parse_reference_expands_a_range_of_equation_parts():
    assert parse_reference("(A.17.1)-(A.17.2)") == ["(A.17.1)", "(A.17.2)"]
    assert parse_reference(" Sect. A.6 ") == ["Sect. A.6"]


@pytest.mark.parametrize("entry, message", [
    ("4.12", "is not a thesis reference"),
    ("(4.12) and (3.12)", "is not a thesis reference"),
    ("eq. 3.10", "is not a thesis reference"),
    ("(3.42)", r"chapter 3 has equations \(3.1\)-\(3.23\)"),
    ("(4.11)-(4.9)", "not increasing"),
    ("(3.20)-(4.2)", "not increasing"),
    ("(A.17.3)", r"no such part of \(A.17\)"),
    ("Fig. 4.20", "chapter 4 has figures 4.1-4.12"),
    ("Table 3.1", "chapter 3 has no table"),
])
def test_parse_reference_rejects_what_the_thesis_does_not_have(entry, message):
    with pytest.raises(ValueError, match=message):
        parse_reference(entry)


def test_thesis_order_is_by_chapter_then_kind_then_number():
    refs = ["(A.3)", "Sect. 3.3", "(3.10)", "Table 4.1", "(3.9)", "Fig. 3.4a", "Fig. 3.4", "(4.1)", "(A.17.1)",
            "(A.17)", "(B.1)", "(A.3)"]
    assert thesis_order(refs) == ("(3.9)", "(3.10)", "Fig. 3.4", "Fig. 3.4a", "Sect. 3.3", "(4.1)", "Table 4.1",
                                  "(A.3)", "(A.17)", "(A.17.1)", "(B.1)")
    assert [reference_chapter(r) for r in ("(3.9)", "Fig. A.7", "Sect. 3.3.3", "Table 4.1")] == ["3", "A", "3", "4"]


def test_check_combines_docstring_and_declared_references(monkeypatch):
    monkeypatch.setattr(registry, "_CHECKS", {})

    @registry.check("zz.refs", tolerance=1.0, equations=("(4.9)-(4.10)", "Fig. 3.5"))
    def refs():
        """Residual of (4.11), shown in Fig. 3.5."""
        return 0.0

    assert registry._CHECKS["zz.refs"].equations == ("Fig. 3.5", "(4.9)", "(4.10)", "(4.11)")


@pytest.mark.parametrize("equations, doc, error, message", [
    (("4.12",), "", ValueError, r"check 'zz\.bad': equations entry '4\.12' is not a thesis reference"),
    (("(3.99)",), "", ValueError, r"check 'zz\.bad': equations entry '\(3\.99\)' cites \(3\.99\)"),
    ((), "Residual of (4.15).", ValueError, r"check 'zz\.bad': its docstring cites \(4\.15\)"),
    ("(3.12)", "", TypeError, r"check 'zz\.bad': equations must be a tuple of references"),
])
def test_check_names_itself_and_the_bad_entry(monkeypatch, equations, doc, error, message):
    monkeypatch.setattr(registry, "_CHECKS", {})

    def bad():
        return 0.0

    bad.__doc__ = doc
    with pytest.raises(error, match=message):
        registry.check("zz.bad", tolerance=1.0, equations=equations)(bad)
    assert "zz.bad" not in registry._CHECKS


def test_every_cited_equation_indexes_the_check():
    """Each equation, figure, table and section a check's docstring cites (found by plain regexes, independent
    of the parser; ranges are the parser's own test) lists the check in the index under that reference."""
    index = {ref: {c.name for c in checks} for ref, checks in registry.index_by_reference(all_checks())}
    cited, missing = 0, []
    for c in all_checks():
        refs = re.findall(r"\([2-5AB]\.\d+(?:\.\d+)?\)", c.doc)
        refs += [f"Fig. {n}" for n in re.findall(r"\bFig\.? ([1-5AB]\.\d+[a-z]?)", c.doc)]
        refs += [f"Table {n}" for n in re.findall(r"\bTable ([2-5AB]\.\d+)", c.doc)]
        refs += [f"Sect. {n}" for n in re.findall(r"\bSect\. ([1-6AB](?:\.\d+)*)", c.doc)]
        cited += len(refs)
        missing += [(c.name, ref) for ref in refs if c.name not in index.get(ref, ())]
    assert cited >= 30, "the docstrings cite far fewer references than they did: is the regex broken?"
    assert not missing


def test_docs_page_is_generated_from_the_registry():
    assert PAGE.read_text() == render(all_checks()), \
        "docs/verification.md is stale: regenerate it with `python -m cosim.verification.docs`"
