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
