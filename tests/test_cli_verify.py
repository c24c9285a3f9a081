"""The ``cosim verify`` front end: table, JSON keys and exit status."""
import json

from cosim.cli import main
from cosim.verification import registry


def test_verify_json_has_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "v.json"
    status = main(["verify", "-k", "swing.", "--json", str(out)])
    data = json.loads(out.read_text())
    assert status == 0
    assert data and all(set(d) >= {"name", "value", "tolerance", "unit", "passed"} for d in data)
    assert "PASS" in capsys.readouterr().out


def test_verify_exit_status_is_nonzero_when_a_check_fails(monkeypatch, capsys):
    name = "zz.deliberately_failing"
    monkeypatch.setitem(registry._CHECKS, name, registry.Check(name, 1e-12, "-", "<=", lambda: 1.0))
    assert main(["verify", "-k", name]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_verify_prints_a_progress_line_per_check_as_it_runs(monkeypatch, capsys):
    name = "zz.progress_probe"
    monkeypatch.setitem(registry._CHECKS, name, registry.Check(name, 1.0, "m", "<=", lambda: 0.5))
    assert main(["verify", "-k", name]) == 0
    out = capsys.readouterr().out
    assert f"[1/1] PASS  {name}  5.000e-01 (<= 1.0e+00 m)" in out


def test_verify_quick_leaves_out_slow_checks_and_full_sets_the_full_counts(monkeypatch, capsys):
    seen = []
    fast, slow = "zz.tier_fast", "zz.tier_slow"
    monkeypatch.delenv(registry.FULL_ENV, raising=False)
    monkeypatch.setitem(registry._CHECKS, fast, registry.Check(
        fast, 1.0, "-", "<=", lambda: seen.append(registry.count(2, 10)) or 0.0))
    monkeypatch.setitem(registry._CHECKS, slow, registry.Check(slow, 1.0, "-", "<=", lambda: 0.0, slow=True))
    assert main(["verify", "-k", "zz.tier_", "--quick"]) == 0
    out = capsys.readouterr().out
    assert fast in out and slow not in out and seen == [2]
    assert main(["verify", "-k", "zz.tier_fast", "--full"]) == 0
    assert seen == [2, 10]


def test_full_runs_rejects_a_malformed_environment_value(monkeypatch):
    import pytest

    monkeypatch.setenv(registry.FULL_ENV, "yes")
    with pytest.raises(ValueError, match="COSIM_VERIFY_FULL must be 0 or 1"):
        registry.full_runs()


def test_verify_full_does_not_outlive_the_command(monkeypatch):
    import os

    monkeypatch.delenv(registry.FULL_ENV, raising=False)
    assert main(["verify", "-k", "swing.boundary_values", "--full", "-q"]) == 0
    assert registry.FULL_ENV not in os.environ


def test_verify_list_prints_tolerance_tier_and_equations_and_keeps_the_filters(monkeypatch, capsys):
    fast, slow, soft = "zz.list_fast", "zz.list_slow", "zz.list_software"
    monkeypatch.setitem(registry._CHECKS, fast, registry.Check(
        fast, 1e-12, "rel", "<=", lambda: 0.0, equations=("(3.10)", "(4.12)")))
    monkeypatch.setitem(registry._CHECKS, slow, registry.Check(
        slow, 0.5, "-", ">=", lambda: 0.0, slow=True, equations=("Fig. 3.5",)))
    monkeypatch.setitem(registry._CHECKS, soft, registry.Check(soft, 0, "problems", "<=", lambda: 0.0))
    assert main(["verify", "--list", "-k", "zz.list_"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split() for line in lines] == [
        [fast, "<=", "1e-12", "rel", "quick", "(3.10),", "(4.12)"],
        [slow, ">=", "0.5", "-", "slow", "Fig.", "3.5"],
        [soft, "<=", "0", "problems", "quick", "software"]]
    assert main(["verify", "--list", "--quick", "-k", "zz.list_"]) == 0
    assert slow not in capsys.readouterr().out


def test_verify_by_equation_prints_the_index_in_thesis_order(monkeypatch, capsys):
    a, b, soft = "zz.index_a", "zz.index_b", "zz.index_software"
    monkeypatch.setitem(registry._CHECKS, a, registry.Check(a, 1.0, "-", "<=", lambda: 0.0,
                                                            equations=("(3.12)", "(A.3)")))
    monkeypatch.setitem(registry._CHECKS, b, registry.Check(b, 1.0, "-", "<=", lambda: 0.0,
                                                            equations=("(3.9)", "(3.12)")))
    monkeypatch.setitem(registry._CHECKS, soft, registry.Check(soft, 1.0, "-", "<=", lambda: 0.0))
    assert main(["verify", "--by-equation", "-k", "zz.index_"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "(3.9)", f"    {b}", "(3.12)", f"    {a}", f"    {b}", "(A.3)", f"    {a}", "software", f"    {soft}"]


def test_verify_list_covers_every_registered_check(capsys):
    assert main(["verify", "--list"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == len(registry.all_checks())
