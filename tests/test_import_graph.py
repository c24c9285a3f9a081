"""The packages import each other without a cycle (scripts/import_graph.py), and the detector finds one."""
import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "import_graph.py"


def _import_graph_module():
    spec = importlib.util.spec_from_file_location("import_graph", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_package_level_import_cycle():
    ig = _import_graph_module()
    graph = ig.package_graph(ROOT)
    assert set(graph) == set(ig.PACKAGES)
    assert ig.cycles(graph) == []
    assert not [p for p, edges in graph.items() if "experiments" in edges], "experiments is the top layer"


def test_a_cycle_is_reported_with_exit_status_1(tmp_path):
    for package, imports in (("models", "import controllers.x\n"), ("controllers", "from models import y\n")):
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
        (tmp_path / package / "m.py").write_text(f"def f():\n    {imports}")
    r = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 1
    assert "cycle: controllers -> models -> controllers" in r.stdout
    assert "    models: controllers/m.py" in r.stdout
