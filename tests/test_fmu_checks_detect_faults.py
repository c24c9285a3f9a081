"""The FMU checks can fail: each harness is run on a deliberately broken copy of impact_map.fmu."""
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmus import build
from fmus.toolchain import harness

NAME = "impact_map"


def _broken_fmu(tmp_path: Path, patch, extra_c: str = "") -> Path:
    """Unzip impact_map.fmu, patch fmi2_functions.c, rebuild its binary from sources/, zip it again."""
    src_fmu = build.ensure_built(NAME)
    unz = tmp_path / "unz"
    with zipfile.ZipFile(src_fmu) as z:
        z.extractall(unz)
    f = unz / "sources" / "fmi2_functions.c"
    f.write_text(patch(f.read_text()))
    sources = sorted(str(p) for p in (unz / "sources").glob("*.c"))
    if extra_c:
        (tmp_path / "extra.c").write_text(extra_c)
        sources.append(str(tmp_path / "extra.c"))
    so = unz / "binaries" / "linux64" / f"{NAME}.so"
    subprocess.run(["cc", "-std=c99", "-O2", "-shared", "-fPIC", "-I", str(unz / "sources"), "-o", str(so),
                    *sources, "-lm"], check=True)
    out = tmp_path / f"{NAME}.fmu"
    with zipfile.ZipFile(out, "w") as z:
        for p in sorted(unz.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(unz).as_posix())
    return out


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_lifecycle_check_reports_a_leaked_instance_name(tmp_path):
    leaky = _broken_fmu(tmp_path, lambda s: s.replace("free(inst->instance_name);", "", 1))
    problems, details = harness.lifecycle_under_valgrind(leaky, build.load_declaration(NAME), n_outer=20, n_steps=2)
    assert problems > 0 and details["leaked_bytes"] > 0, details


def test_exports_check_reports_an_extra_symbol(tmp_path):
    noisy = _broken_fmu(tmp_path, lambda s: s, extra_c="int helper_visible_to_everyone(void) { return 1; }\n")
    problems, details = harness.export_problems(noisy, NAME)
    assert problems == 1 and details["extra"] == ["helper_visible_to_everyone"]


def test_reference_comparison_reports_a_wrong_sign(tmp_path):
    decl = build.load_declaration(NAME)
    import numpy as np

    cases = decl.random_cases(np.random.default_rng(0), 20)
    want = decl.reference(cases[0])
    got = [{k: (-v if k == "x_c_plus" else v) for k, v in row.items()} for row in want]
    worst, where = harness.compare_outputs([got], [want])
    assert worst > 1e-3 and where["output"] == "x_c_plus"
