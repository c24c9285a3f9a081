"""Build every FMU of the project into ``fmus/<name>.fmu`` (incremental).

Pipeline per FMU (``fmus/<name>/declaration.py`` defines ``FMU``):

1. CasADi functions of the declaration -> self-contained C (``<name>_casadi_<function>.c``, one file each, and
   ``model_functions.c``);
2. declaration -> ``modelDescription.xml``, ``fmu_config.h``, ``fmu_variables.c``;
3. compile generic layer + model file + generated C with ``cc -std=c99 -fvisibility=hidden`` (hand-written
   files with ``-Wall -Wextra -Wpedantic -Werror``) and link ``binaries/linux64/<name>.so`` with ``-lm``;
4. zip modelDescription.xml, the binary and every source into the FMU.

Intermediates go to ``fmus/build/<name>/``. An FMU is rebuilt only when one of its inputs changed (a
SHA-256 stamp over the declaration folder, the generic layer, the toolchain, the declaration's
``codegen_sources`` (the Python files its CasADi formulation imports), the compiler and CasADi versions). ``docs/fmus.md`` is regenerated from all declarations.

Usage: ``cosim fmus build [NAME ...] [--force]`` or ``python -m fmus.build``.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

FMUS_DIR = Path(__file__).resolve().parent
ROOT = FMUS_DIR.parent
BUILD_DIR = FMUS_DIR / "build"
FMI2_DIR = FMUS_DIR / "fmi2"
TOOLCHAIN_DIR = FMUS_DIR / "toolchain"
DOCS_FILE = ROOT / "docs" / "fmus.md"
PLATFORM = "linux64"

CC = os.environ.get("CC", "cc")
CXX = os.environ.get("CXX", "c++")
# C++ sources (plant FMUs): -UNDEBUG because Debian's Simbody 3.7 is built without NDEBUG (class layouts
# differ), -O3 as the Python plant module (CMake Release), no FMA contraction as the C sources.
CXX_FLAGS = ["-std=c++17", "-O3", "-fPIC", "-fvisibility=hidden", "-fvisibility-inlines-hidden",
             "-ffp-contract=off", "-UNDEBUG"]
# Only fmi2* leaves a C++ FMU's binary, whatever visibility attributes the sources carry.
EXPORTS_MAP = "exports.map"
EXPORTS_MAP_TEXT = "{\n  global: fmi2*;\n  local: *;\n};\n"
BASE_FLAGS = ["-std=c99", "-O2", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off"]
STRICT_FLAGS = ["-Wall", "-Wextra", "-Wpedantic", "-Werror"]
# CasADi's generated code triggers unused-parameter style warnings; it is generated, so it is not linted.
GENERATED_FLAGS = ["-Wall", "-Wno-unused-parameter", "-Wno-unused-function"]
GENERIC_SOURCES = ["fmi2_functions.c"]
GENERIC_HEADERS = ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmu_instance.h"]
# The declaration's functions that FMUDeclaration takes from its module when they are not passed to it.
HOOKS = ("casadi_functions", "random_cases", "reference")


class BuildError(RuntimeError):
    """Compiling or packing an FMU failed; the message names the FMU, the step and the compiler output."""


def fmu_names() -> list[str]:
    """Names of all declared FMUs: folders ``fmus/<name>/`` holding a ``declaration.py``."""
    return sorted(p.parent.name for p in FMUS_DIR.glob("*/declaration.py") if p.parent.name != "build")


def fmu_path(name: str) -> Path:
    return FMUS_DIR / f"{name}.fmu"


def load_declaration(name: str):
    """Import ``fmus/<name>/declaration.py`` and return its ``FMU`` (a FMUDeclaration)."""
    path = FMUS_DIR / name / "declaration.py"
    if not path.is_file():
        raise KeyError(f"no FMU named {name!r}; declared FMUs: {fmu_names()}")
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    mod_name = f"fmus.{name}.declaration"
    if mod_name in sys.modules:
        mod = sys.modules[mod_name]
    else:
        spec = importlib.util.spec_from_file_location(mod_name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[mod_name] = mod
        spec.loader.exec_module(mod)
    decl = mod.FMU
    if decl.name != name:
        raise ValueError(f"{path}: FMU.name is {decl.name!r}, expected the folder name {name!r}")
    decl.directory = str(path.parent)
    from fmus.toolchain import DeclarationError, readme_doc

    if decl.doc is None:
        decl.doc = readme_doc(str(path))
    if decl.reference is None and callable(getattr(mod, "step_outputs", None)):
        decl.reference = functools.partial(decl.stateless_reference, mod.step_outputs)
    for hook in HOOKS:
        if getattr(decl, hook) is None:
            fn = getattr(mod, hook, None)
            if not callable(fn):
                raise DeclarationError(f"{path}: no function {hook}() (define it in the declaration module or pass "
                                       f"{hook}= to FMUDeclaration)")
            setattr(decl, hook, fn)
    return decl


def _compiler_version(compiler: str | None = None) -> str:
    compiler = compiler or CC
    try:
        return subprocess.run([compiler, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise BuildError(f"compiler {compiler!r} not usable: {exc}") from None


def _hash_files(h, paths) -> None:
    for p in sorted(paths):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(ROOT)).encode())
            h.update(p.read_bytes())


def _shared_c_files(decl) -> list[Path]:
    """The repository-relative ``extra_sources`` (C shared by several FMUs, e.g. ``fmus/qp/dense_qp.c``) and the
    headers of their folders, which are shipped with them."""
    out = []
    for f in decl.extra_sources:
        if "/" in f:
            out.append(ROOT / f)
            out.extend(sorted((ROOT / f).parent.glob("*.h")))
    return out


def input_stamp(name: str) -> str:
    """SHA-256 of everything that determines ``fmus/<name>.fmu``."""
    import casadi

    h = hashlib.sha256()
    _hash_files(h, (FMUS_DIR / name).rglob("*"))
    _hash_files(h, FMI2_DIR.rglob("*"))
    _hash_files(h, TOOLCHAIN_DIR.rglob("*.py"))
    _hash_files(h, [Path(__file__)])
    decl = load_declaration(name)
    _hash_files(h, [ROOT / f for f in (*decl.cxx_sources, *decl.cxx_headers) if "/" in f])
    _hash_files(h, _shared_c_files(decl))
    for lib in decl.static_libs:
        h.update(lib.encode())
        if Path(lib).is_file():
            h.update(hashlib.sha256(Path(lib).read_bytes()).digest())
    h.update(" ".join((*decl.include_dirs, *decl.link_libs)).encode())
    if decl.cxx_sources:
        h.update(_compiler_version(CXX).encode())
        h.update(" ".join(CXX_FLAGS).encode())
    for dep in decl.codegen_sources:
        dep_path = ROOT / dep
        if not dep_path.exists():
            raise BuildError(f"{name}: codegen source {dep!r} (declaration codegen_sources) does not exist")
        _hash_files(h, dep_path.rglob("*.py") if dep_path.is_dir() else [dep_path])
    h.update(_compiler_version().encode())
    h.update(casadi.__version__.encode())
    h.update(" ".join(BASE_FLAGS + STRICT_FLAGS + GENERATED_FLAGS).encode())
    return h.hexdigest()


def _run(cmd: list[str], what: str, cwd=None) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if r.returncode != 0:
        raise BuildError(f"{what} failed (exit {r.returncode}):\n$ {' '.join(cmd)}\n{r.stdout}{r.stderr}")


def build_jobs() -> int:
    """Parallel jobs of a build: ``FMU_BUILD_JOBS`` if set, else the number of cores."""
    value = os.environ.get("FMU_BUILD_JOBS", "")
    if value:
        if not value.isdigit() or int(value) < 1:
            raise ValueError(f"FMU_BUILD_JOBS must be a positive integer, got {value!r}")
        return int(value)
    return os.cpu_count() or 1


def _compile_all(name: str, sources: list[str], commands: list[list[str]]) -> None:
    """Run the compile commands (one per source) on ``build_jobs()`` threads; the first failure is raised."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=build_jobs()) as pool:
        futures = [pool.submit(_run, cmd, f"{name}: compiling {c}") for c, cmd in zip(sources, commands)]
        for f in futures:
            f.result()


def build_one(name: str, force: bool = False, quiet: bool = False) -> Path:
    """Build ``fmus/<name>.fmu`` if any input changed (or ``force``); return its path.

    Holds an exclusive lock on ``fmus/build/<name>.lock`` so that concurrent builds (pytest and
    ``cosim verify`` at once) do not interleave.
    """
    import fcntl

    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _build_one_locked(name, force, quiet)


def _build_one_locked(name: str, force: bool, quiet: bool) -> Path:
    from fmus.toolchain import generate

    out = fmu_path(name)
    work = BUILD_DIR / name
    stamp_file = work / "stamp"
    stamp = input_stamp(name)
    if not force and out.is_file() and stamp_file.is_file() and stamp_file.read_text() == stamp:
        if not quiet:
            print(f"fmus: {name}.fmu is up to date")
        return out
    if not quiet:
        print(f"fmus: building {name}.fmu", flush=True)
    started = time.perf_counter()
    decl = load_declaration(name)
    if work.exists():
        shutil.rmtree(work)
    src = work / "sources"
    obj = work / "obj"
    src.mkdir(parents=True)
    obj.mkdir()

    # 1. numerical code
    generated = generate.casadi_sources(decl, src)
    # 2. generic layer and model file
    for f in GENERIC_SOURCES + GENERIC_HEADERS:
        shutil.copy2(FMI2_DIR / f, src / f)
    model_dir = FMUS_DIR / name
    for c in (decl.model_c, *decl.extra_sources):  # FMU-folder names or repository-relative paths (shipped flat)
        path = (ROOT / c) if "/" in c else (model_dir / c)
        if not path.is_file():
            raise BuildError(f"{name}: source {c!r} named by the declaration is missing ({path})")
        shutil.copy2(path, src / path.name)
    for extra in sorted(model_dir.glob("*.h")) + [f for f in _shared_c_files(decl) if f.suffix == ".h"]:
        shutil.copy2(extra, src / extra.name)
    cxx = []
    for f in decl.cxx_sources:  # FMU-folder names or repository-relative paths; shipped flat in sources/
        path = (ROOT / f) if "/" in f else (model_dir / f)
        if not path.is_file():
            raise BuildError(f"{name}: C++ source {f!r} named by the declaration is missing ({path})")
        shutil.copy2(path, src / path.name)
        cxx.append(path.name)
    for f in decl.cxx_headers:
        if not (ROOT / f).is_file():
            raise BuildError(f"{name}: header {f!r} named by the declaration is missing")
        shutil.copy2(ROOT / f, src / Path(f).name)
    sources = sorted(GENERIC_SOURCES + [decl.model_c, *(Path(c).name for c in decl.extra_sources), "fmu_variables.c"]
                     + [g for g in generated if g.endswith(".c")] + cxx)
    headers = sorted({p.name for p in src.glob("*.h")} | {p.name for p in src.glob("*.hpp")} | {"fmu_config.h"})
    xml = generate.model_description(decl, sources)
    guid = generate.guid_of(xml)
    (src / "fmu_config.h").write_text(generate.config_header(decl, guid))
    (src / "fmu_variables.c").write_text(generate.variables_c(decl))
    extra_files = []
    if cxx:
        (src / EXPORTS_MAP).write_text(EXPORTS_MAP_TEXT)
        extra_files += [EXPORTS_MAP, "build.sh"]
    # 3. compile and link (the same commands are written to sources/build.sh for C++ FMUs)
    objects, commands = [], []
    incs = [a for d in decl.include_dirs for a in ("-isystem", d)]
    for c in sources:
        o = obj / (c + ".o")  # model.c and model.cpp may both exist
        if c in cxx:
            cmd = [CXX, *CXX_FLAGS, "-I", str(src), *incs, "-c", str(src / c), "-o", str(o)]
        else:
            flags = GENERATED_FLAGS if c in generated else STRICT_FLAGS
            cmd = [CC, *BASE_FLAGS, *flags, "-I", str(src), "-c", str(src / c), "-o", str(o)]
        commands.append(cmd)
        objects.append(str(o))
    _compile_all(name, sources, commands)
    so = work / "binaries" / PLATFORM / f"{name}.so"
    so.parent.mkdir(parents=True)
    if cxx:
        link = [CXX, "-shared", "-fPIC", "-Wl,--no-undefined", "-o", str(so), *objects, *decl.static_libs,
                "-Wl,--exclude-libs,ALL", f"-Wl,--version-script={src / EXPORTS_MAP}", *decl.link_libs, "-lm"]
    else:
        link = [CC, "-shared", "-fPIC", "-Wl,--no-undefined", "-o", str(so), *objects, "-lm"]
    _run(link, f"{name}: linking")
    commands.append(link)
    if cxx:
        (src / "build.sh").write_text(_build_script(name, commands, src, obj, so))
        (src / "README.txt").write_text(
            f"Sources of {name}.fmu ({generate.GENERATED_NOTE.format(name=name)})\n"
            f"C and C++17 sources; rebuild with `sh build.sh [OUTPUT.so]` (needs cc, c++ and the system\n"
            f"libraries it names: {' '.join(decl.link_libs)} and the static {' '.join(Path(a).name for a in decl.static_libs)})\n"
            f"and place the result in binaries/<platform>/{name}.so.\n")
    else:
        (src / "README.txt").write_text(
            f"Sources of {name}.fmu ({generate.GENERATED_NOTE.format(name=name)})\n"
            f"Rebuild with any C99 compiler, e.g.:\n"
            f"  cc -std=c99 -O2 -shared -fPIC -fvisibility=hidden -o {name}.so {' '.join(sources)} -lm\n"
            f"and place the result in binaries/<platform>/{name}.so.\n")
    resources = {}
    if decl.resources is not None:
        res = work / "resources"
        res.mkdir()
        decl.resources(res)
        resources = {p.name: p.read_bytes() for p in sorted(res.iterdir()) if p.is_file()}

    # 4. pack (fixed timestamps: the zip depends only on its contents)
    tmp = out.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        def add(arcname: str, data: bytes):
            info = zipfile.ZipInfo(arcname, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
        add("modelDescription.xml", xml.encode())
        add(f"binaries/{PLATFORM}/{name}.so", so.read_bytes())
        for f in sorted(sources + headers + extra_files + ["README.txt"]):
            add(f"sources/{f}", (src / f).read_bytes())
        for f, data in resources.items():
            add(f"resources/{f}", data)
        readme = model_dir / "README.md"
        if readme.is_file():
            add("documentation/README.md", readme.read_bytes())
    os.replace(tmp, out)
    (work / "modelDescription.xml").write_text(xml)
    stamp_file.write_text(stamp)
    if not quiet:
        print(f"fmus: built {name}.fmu in {time.perf_counter() - started:.1f} s", flush=True)
    return out


def _build_script(name: str, commands: list[list[str]], src: Path, obj: Path, so: Path) -> str:
    """``sources/build.sh``: the build's own compile and link commands, relative to the sources folder."""
    import shlex

    def rel(a: str) -> str:
        if a == str(src):
            return "."
        if a == str(so):
            return '"$OUT"'
        if a.startswith(str(obj) + "/"):
            return '"$OBJ/' + a[len(str(obj)) + 1:] + '"'
        return shlex.quote(a.replace(str(src) + "/", ""))

    lines = ["#!/bin/sh", f"# Rebuild binaries/linux64/{name}.so from these sources: sh build.sh [OUTPUT.so]",
             "# (the commands of fmus/build.py; CC/CXX override the compilers)", "set -eu",
             'cd "$(dirname "$0")"', f'OUT="${{1:-{name}.so}}"', 'case "$OUT" in /*) ;; *) OUT="$PWD/$OUT";; esac',
             'OBJ="$(mktemp -d)"', "trap 'rm -rf \"$OBJ\"' EXIT"]
    for cmd in commands:
        words = [rel(a) for a in cmd]
        tool = '"${CXX:-c++}"' if cmd[0] == CXX else '"${CC:-cc}"'
        lines.append(" ".join([tool] + words[1:]))
    return "\n".join(lines) + "\n"


def write_docs(names: list[str] | None = None) -> bool:
    """Regenerate docs/fmus.md from all declarations; return True if it changed."""
    from fmus.toolchain import generate

    decls = [load_declaration(n) for n in (names or fmu_names())]
    text = generate.docs(decls)
    if DOCS_FILE.is_file() and DOCS_FILE.read_text() == text:
        return False
    DOCS_FILE.parent.mkdir(parents=True, exist_ok=True)
    DOCS_FILE.write_text(text)
    return True


def build(names: list[str] | None = None, force: bool = False, quiet: bool = False) -> list[Path]:
    """Build the named FMUs (all when None) and refresh docs/fmus.md; return the FMU paths."""
    all_names = fmu_names()
    names = names or all_names
    unknown = sorted(set(names) - set(all_names))
    if unknown:
        raise KeyError(f"unknown FMU(s) {unknown}; declared FMUs: {all_names}")
    paths, failures = [], []
    # One process per FMU, ``build_jobs()`` at a time (CasADi code generation is Python, compiles are
    # subprocesses); one broken FMU does not stop the others from building.
    from concurrent.futures import ProcessPoolExecutor

    # the C++ (plant) FMUs take longest: start them first so that both cores stay busy to the end
    names = sorted(names, key=lambda n: (not _has_cxx_sources(n), n))
    jobs = min(build_jobs(), len(names))
    if jobs <= 1:
        results = [(n, _build_reporting(n, force, quiet)) for n in names]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [(n, pool.submit(_build_reporting, n, force, quiet)) for n in names]
            results = [(n, f.result()) for n, f in futures]
    for n, (path, error) in results:
        if error is None:
            paths.append(path)
        else:
            failures.append(f"{n}: {error}")
    loadable = []
    for n in all_names:
        try:
            load_declaration(n)
            loadable.append(n)
        except Exception as exc:
            if not any(f.startswith(f"{n}:") for f in failures):
                failures.append(f"{n}: declaration does not load: {type(exc).__name__}: {exc}")
    if write_docs(loadable) and not quiet:
        print(f"fmus: wrote {DOCS_FILE.relative_to(ROOT)}")
    if failures:
        raise BuildError(f"{len(failures)} FMU(s) failed to build:\n" + "\n".join(failures))
    return paths


def _has_cxx_sources(name: str) -> bool:
    """Whether the FMU compiles C++ (a declaration that does not load counts as not: its build reports why)."""
    try:
        return bool(load_declaration(name).cxx_sources)
    except Exception:  # reported by the build itself
        return False


def _build_reporting(name: str, force: bool, quiet: bool) -> tuple[Path | None, str | None]:
    """``build_one`` for a worker process: (path, None) or (None, the error as text)."""
    try:
        return build_one(name, force=force, quiet=quiet), None
    except Exception as exc:  # reported by build() with every other failure
        return None, f"{type(exc).__name__}: {exc}"


def ensure_built(name: str) -> Path:
    """The path of ``fmus/<name>.fmu``, building it (incrementally) first."""
    return build_one(name, quiet=True)


if __name__ == "__main__":
    build([a for a in sys.argv[1:] if a != "--force"] or None, force="--force" in sys.argv)
