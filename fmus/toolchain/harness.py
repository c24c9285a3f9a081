"""Test harnesses for built FMUs: fmpy and libcosim runners, exported symbols, rebuild, bad input, lifecycle.

Used by ``cosim/verification/fmu_checks.py`` (one set of checks per declared FMU), the benchmarks and
``cosim fmus validate``. Everything runs the real FMU binaries through real importers.
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .spec import Case, FMUDeclaration

FMUS_DIR = Path(__file__).resolve().parents[1]
DRIVER_SRC = FMUS_DIR / "tools" / "fmu_driver.c"

# Every function of the FMI 2.0 C API (common, Model Exchange, Co-Simulation): 44 names.
FMI2_COMMON = ["fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
               "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
               "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger",
               "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
               "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
               "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
               "fmi2GetDirectionalDerivative"]
FMI2_ME = ["fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
           "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives",
           "fmi2GetEventIndicators", "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"]
FMI2_CS = ["fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
           "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
           "fmi2GetStringStatus"]
FMI2_FUNCTIONS = FMI2_COMMON + FMI2_ME + FMI2_CS

STATUS_NAMES = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]


class FMURunError(RuntimeError):
    """An FMI call failed during a harness run; ``function`` and ``status`` name it."""

    def __init__(self, function: str, status: int, messages: list):
        self.function, self.status = function, status
        tail = "; ".join(m[2] for m in messages[-3:])
        super().__init__(f"{function} returned {STATUS_NAMES[status] if 0 <= status < 6 else status}"
                         f"{': ' + tail if tail else ''}")


# ---- fmpy ---------------------------------------------------------------------------------------------

class FmpySession:
    """One FMU instance loaded by fmpy, with its log captured in ``messages`` (status, category, text)."""

    def __init__(self, fmu_path, decl: FMUDeclaration, unzipdir: str | None = None, instance_name: str = "inst"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.fmi1 import calloc, free

        self.decl = decl
        self.unzipdir = unzipdir or extract(str(fmu_path))
        self.md = read_model_description(self.unzipdir)
        self.messages: list[tuple[int, str, str]] = []

        def log(env, name, status, category, message):
            self.messages.append((int(status), (category or b"").decode(), (message or b"").decode()))

        self._logger = fmi2CallbackLoggerTYPE(log)
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # no proxy: messages without printf arguments still arrive verbatim
            pass
        self.callbacks = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate(callbacks=cb)
        self.vr = {v.name: i for i, v in enumerate(decl.variables)}
        self.types = {v.name: v.type for v in decl.variables}
        self.outputs = [v.name for v in decl.variables if v.causality == "output"]
        self.time = 0.0
        self.started = False

    def call(self, fn, *args):
        from fmpy.fmi1 import FMICallException
        try:
            return fn(*args)
        except FMICallException as exc:
            raise FMURunError(exc.function, exc.status, self.messages) from None

    def set(self, values: dict) -> None:
        reals = [(self.vr[k], float(v)) for k, v in values.items() if self.types[k] == "Real"]
        ints = [(self.vr[k], int(v)) for k, v in values.items() if self.types[k] == "Integer"]
        if reals:
            self.call(self.fmu.setReal, [r[0] for r in reals], [r[1] for r in reals])
        if ints:
            self.call(self.fmu.setInteger, [i[0] for i in ints], [i[1] for i in ints])

    def get(self, names) -> dict:
        reals = [n for n in names if self.types[n] == "Real"]
        ints = [n for n in names if self.types[n] == "Integer"]
        out = {}
        if reals:
            out.update(zip(reals, self.call(self.fmu.getReal, [self.vr[n] for n in reals])))
        if ints:
            out.update(zip(ints, self.call(self.fmu.getInteger, [self.vr[n] for n in ints])))
        return out

    def start(self, params: dict, inputs: dict | None = None, start_time: float = 0.0) -> None:
        if self.started:
            self.call(self.fmu.reset)
        self.call(self.fmu.setupExperiment, None, start_time)
        self.call(self.fmu.enterInitializationMode)
        self.set(params)
        if inputs:
            self.set(inputs)
        self.call(self.fmu.exitInitializationMode)
        self.time = start_time
        self.started = True

    def step(self, h: float) -> None:
        self.call(self.fmu.doStep, self.time, h)
        self.time = self.time + h

    def run_case(self, case: Case, ns_clock: bool = False) -> list[dict]:
        """Outputs after every step of ``case``. ``ns_clock``: the communication points of an importer whose clock
        counts integer nanoseconds (libcosim: std::chrono duration<double>): t_k = (t0_ns + k h_ns) / 1e9 and step
        t_{k+1} - t_k, which can differ from ``case.h`` in the last bit, and so move a plant's integration end time
        (found with gdb on fmi2DoStep: libcosim's third 3 ms step is 0.0029999999999999992 s)."""
        self.start(case.params, case.inputs[0] if case.inputs else None, case.start_time)
        out = []
        t0_ns, h_ns = round(case.start_time * 1e9), round(case.h * 1e9)
        for k, inp in enumerate(case.inputs):
            self.set(inp)
            if ns_clock:
                t, t_next = (t0_ns + k * h_ns) / 1e9, (t0_ns + (k + 1) * h_ns) / 1e9
                self.call(self.fmu.doStep, t, t_next - t)
            else:
                self.call(self.fmu.doStep, case.start_time + k * case.h, case.h)
            out.append(self.get(self.outputs))
        self.time = case.start_time + len(case.inputs) * case.h
        return out

    def close(self) -> None:
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except Exception:
                pass
            self.fmu.freeInstance()
            self.fmu = None


def compare_outputs(got: list[list[dict]], want: list[list[dict]]) -> tuple[float, dict]:
    """Max over all values of ``|a - b| / max(1, |b|)`` (absolute below 1, relative above) and where."""
    worst, where = 0.0, {}
    for ci, (g_case, w_case) in enumerate(zip(got, want)):
        for si, (g, w) in enumerate(zip(g_case, w_case)):
            for k, b in w.items():
                a = g[k]
                e = abs(a - b) / max(1.0, abs(b)) if math.isfinite(a) else math.inf
                if not (e <= worst):
                    worst, where = e, {"case": ci, "step": si, "output": k, "fmu": a, "reference": b}
    return worst, where


def bitwise_differences(a: list[list[dict]], b: list[list[dict]]) -> int:
    """Number of output values whose IEEE-754 bit patterns differ."""
    n = 0
    for ca_, cb_ in zip(a, b):
        for sa, sb in zip(ca_, cb_):
            for k in sa:
                if struct.pack("<d", float(sa[k])) != struct.pack("<d", float(sb[k])):
                    n += 1
    return n


# ---- libcosim -----------------------------------------------------------------------------------------

def _libcosim_execution(start_ns: int, step_ns: int):
    """A libcosim execution starting at ``start_ns`` (``cosim_execution_create(start, step)`` of libcosimc)."""
    from ctypes import POINTER, c_int64

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy._internal import libcosimc, wrap_function

    create = wrap_function(lib=libcosimc(), funcname="cosim_execution_create", argtypes=[c_int64, c_int64],
                           restype=POINTER(CosimExecution))
    return CosimExecution(CosimExecution._CosimExecution__create_key, create(start_ns, step_ns))


def run_case_libcosim(fmu_path, decl: FMUDeclaration, case: Case) -> list[dict]:
    """Run ``case`` through libcosim (libcosimpy): initial values, then per-step overrides of the inputs.

    libcosim's clock is integer nanoseconds: ``case.h`` must be a whole number of ns.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    h_ns = round(case.h * 1e9)
    if abs(h_ns * 1e-9 - case.h) > 1e-15:
        raise ValueError(f"libcosim step {case.h} s is not a whole number of nanoseconds")
    vr = {v.name: i for i, v in enumerate(decl.variables)}
    types = {v.name: v.type for v in decl.variables}
    outputs = [v.name for v in decl.variables if v.causality == "output"]
    if case.start_time == 0.0:
        ex = CosimExecution.from_step_size(step_size=h_ns)
    else:  # libcosimpy's constructors start at t = 0; time-dependent FMUs (plant friction changes) need the start
        ex = _libcosim_execution(round(case.start_time * 1e9), h_ns)
    slave = CosimLocalSlave(fmu_path=str(fmu_path), instance_name="inst")
    idx = ex.add_local_slave(local_slave=slave)
    man = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=man)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    first = dict(case.params)
    if case.inputs:
        first.update(case.inputs[0])
    for k, v in first.items():
        ok = (ex.real_initial_value(idx, vr[k], float(v)) if types[k] == "Real"
              else ex.integer_initial_value(idx, vr[k], int(v)))
        if ok is False:
            raise RuntimeError(f"libcosim: setting the initial value of {k} failed")
    real_out = [vr[n] for n in outputs if types[n] == "Real"]
    int_out = [vr[n] for n in outputs if types[n] == "Integer"]
    out = []
    for inp in case.inputs:
        reals = [(vr[k], float(v)) for k, v in inp.items() if types[k] == "Real"]
        ints = [(vr[k], int(v)) for k, v in inp.items() if types[k] == "Integer"]
        if reals:
            man.slave_real_values(idx, [r[0] for r in reals], [r[1] for r in reals])
        if ints:
            man.slave_integer_values(idx, [i[0] for i in ints], [i[1] for i in ints])
        if not ex.step(step_count=1):
            raise RuntimeError(f"libcosim: step failed ({decl.name}, status {ex.status()})")
        row = {}
        if real_out:
            row.update(zip([n for n in outputs if types[n] == "Real"], obs.last_real_values(idx, real_out)))
        if int_out:
            row.update(zip([n for n in outputs if types[n] == "Integer"], obs.last_integer_values(idx, int_out)))
        out.append(row)
    del ex
    return out


# ---- exported symbols -----------------------------------------------------------------------------------

def exported_symbols(so_path) -> list[str]:
    """Defined dynamic symbols of a shared object (``nm -D --defined-only``)."""
    r = subprocess.run(["nm", "-D", "--defined-only", str(so_path)], capture_output=True, text=True, check=True)
    return sorted(line.split()[-1] for line in r.stdout.splitlines() if line.strip())


def binary_of(fmu_path, name: str, dest: str) -> Path:
    """Extract ``binaries/linux64/<name>.so`` of an FMU into ``dest``."""
    with zipfile.ZipFile(fmu_path) as z:
        z.extract(f"binaries/linux64/{name}.so", dest)
    return Path(dest) / "binaries" / "linux64" / f"{name}.so"


def export_problems(fmu_path, name: str) -> tuple[int, dict]:
    with tempfile.TemporaryDirectory() as d:
        syms = exported_symbols(binary_of(fmu_path, name, d))
    missing = sorted(set(FMI2_FUNCTIONS) - set(syms))
    extra = sorted(set(syms) - set(FMI2_FUNCTIONS))
    return len(missing) + len(extra), {"exported": len(syms), "missing": missing, "extra": extra}


# ---- rebuild from sources ---------------------------------------------------------------------------------

def rebuild_from_sources(fmu_path, workdir) -> Path:
    """Unzip the FMU, delete its binary and rebuild it from ``sources/`` with fmpy's CMake project.

    Only the FMU's own files are used: the source list of modelDescription.xml ``<SourceFiles>`` and the
    headers in ``sources/``. Returns the unzip directory holding the rebuilt binary.
    """
    from fmpy.build import build_platform_binary

    unz = Path(workdir).resolve() / "rebuilt"
    if unz.exists():
        shutil.rmtree(unz)
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(unz)
    so = next((unz / "binaries").rglob("*.so"))
    shutil.rmtree(unz / "binaries")
    script = unz / "sources" / "build.sh"
    if script.is_file():
        # C++ FMUs ship their own build description (fmpy's CMake project builds C only, links no libraries)
        so.parent.mkdir(parents=True)
        r = subprocess.run(["sh", str(script), str(so)], capture_output=True, text=True)
        (Path(workdir) / "rebuild.log").write_text(r.stdout + r.stderr)
        if r.returncode:
            raise RuntimeError(f"sources/build.sh failed (exit {r.returncode}):\n{r.stderr[-2000:]}")
        return unz
    build_dir = Path(workdir).resolve() / "cmake-build"
    build_dir.mkdir(exist_ok=True)
    log = Path(workdir) / "rebuild.log"
    with open(log, "w") as fh:
        # fmpy's CMake project does not link libm; the generated code needs it (cosh, sinh, sqrt).
        old_out, old_err = os.dup(1), os.dup(2)
        os.dup2(fh.fileno(), 1)
        os.dup2(fh.fileno(), 2)
        try:
            build_platform_binary(unz, build_dir=build_dir, cmake_options={"CMAKE_C_STANDARD_LIBRARIES": "-lm"})
        finally:
            os.dup2(old_out, 1)
            os.dup2(old_err, 2)
            os.close(old_out)
            os.close(old_err)
    return unz


# ---- the C driver (lifecycle under valgrind, C-side benchmark) ------------------------------------------

def driver_binary() -> Path:
    """Compile fmus/tools/fmu_driver.c into fmus/build/tools/ (once, when the source changed)."""
    out = FMUS_DIR / "build" / "tools" / "fmu_driver"
    if out.is_file() and out.stat().st_mtime >= DRIVER_SRC.stat().st_mtime:
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = ["cc", "-std=c99", "-O2", "-g", "-Wall", "-Wextra", "-Werror", "-I", str(FMUS_DIR / "fmi2"),
           "-o", str(out) + ".tmp", str(DRIVER_SRC), "-ldl"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"compiling the FMU driver failed:\n{r.stderr}")
    os.replace(str(out) + ".tmp", out)
    return out


def driver_args(decl: FMUDeclaration, so_path, guid: str, mode: str, n_outer: int, n_steps: int) -> list[str]:
    """Command line of the C driver: values from ``decl.lifecycle_inputs`` as ``r:VR=value`` / ``i:VR=value``."""
    args = [str(driver_binary()), str(so_path), guid, mode, str(n_outer), str(n_steps), repr(decl.step_size)]
    for k, v in decl.lifecycle_inputs.items():
        var = decl.var(k)
        tag = "r" if var.type == "Real" else "i"
        args.append(f"{tag}:{decl.vr(k)}={v!r}")
    args += [f"o:{i}" for i, v in enumerate(decl.variables) if v.causality == "output" and v.type == "Real"]
    return args


def _driver_env(unzipdir) -> dict:
    """Environment of the C driver: FMU_RESOURCE_LOCATION = the unpacked FMU's resources/ as a file URI."""
    return {**os.environ, "FMU_RESOURCE_LOCATION": (Path(unzipdir).resolve() / "resources").as_uri()}


def unpack(fmu_path, dest) -> tuple[Path, str]:
    """Unzip an FMU into ``dest``; return (binary path, GUID)."""
    from fmpy import read_model_description

    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(dest)
    md = read_model_description(str(dest))
    return Path(dest) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so", md.guid


def lifecycle_under_valgrind(fmu_path, decl: FMUDeclaration, n_outer: int = 1000, n_steps: int = 10) -> tuple[int, dict]:
    """Run instantiate/run/reset/run/get-set-state/terminate/free ``n_outer`` times under valgrind memcheck.

    Returns (problems, details): problems = valgrind errors (invalid accesses, uninitialised use, definite
    and indirect leaks) + a non-zero driver exit. At most ``decl.lifecycle_cycles`` cycles are run.
    """
    n_outer = min(n_outer, decl.lifecycle_cycles)
    with tempfile.TemporaryDirectory() as d:
        so, guid = unpack(fmu_path, d)
        xml = Path(d) / "valgrind.xml"
        cmd = ["valgrind", "--tool=memcheck", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
               "--show-leak-kinds=definite,indirect", "--error-exitcode=99", f"--xml=yes", f"--xml-file={xml}",
               *driver_args(decl, so, guid, "lifecycle", n_outer, n_steps)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=_driver_env(d))
        text = xml.read_text() if xml.is_file() else ""
    errors = re.findall(r"<kind>([A-Za-z_]+)</kind>", text)
    leaked = re.findall(r"<leakedbytes>(\d+)</leakedbytes>", text)
    summary = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    problems = len(errors) + (0 if r.returncode == 0 else 1)
    return problems, {"valgrind_errors": errors[:20], "leaked_bytes": sum(int(x) for x in leaked),
                      "exit_code": r.returncode, "driver": summary, "iterations": n_outer,
                      "stderr_tail": r.stderr[-400:] if r.returncode else ""}


def c_step_cost(fmu_path, decl: FMUDeclaration, repeats: int, n_steps: int) -> list[float]:
    """Per-communication-step cost (set inputs + fmi2DoStep + get outputs) called from C, in microseconds."""
    with tempfile.TemporaryDirectory() as d:
        so, guid = unpack(fmu_path, d)
        r = subprocess.run(driver_args(decl, so, guid, "bench", repeats, n_steps), capture_output=True,
                           text=True, check=True, env=_driver_env(d))
    return [float(x) for x in re.findall(r"^sample_us ([0-9.eE+-]+)$", r.stdout, flags=re.M)]


# ---- bad input (run in a child process so that a crash is a finding, not the end of the run) -------------

def _bad_values(decl: FMUDeclaration) -> list[tuple[str, object, str]]:
    cases = []
    for v in decl.variables:
        if v.causality not in ("parameter", "input"):
            continue
        if v.type == "Real":
            cases += [(v.name, math.nan, "NaN"), (v.name, math.inf, "+inf"), (v.name, -math.inf, "-inf")]
            if v.min is not None:
                cases.append((v.name, v.min - max(1.0, abs(v.min)), "below min"))
            if v.max is not None:
                cases.append((v.name, v.max + max(1.0, abs(v.max)), "above max"))
        else:
            if v.allowed:
                lo = int(v.min) if v.min is not None else min(v.allowed) - 1
                hi = int(v.max) if v.max is not None else max(v.allowed) + 1
                inside = [i for i in range(lo, hi + 1) if i not in v.allowed]
                bad = inside[0] if inside else max(v.allowed) + 1
                cases.append((v.name, bad, "not an allowed value"))
            if v.min is not None:
                cases.append((v.name, int(v.min) - 1, "below min"))
            if v.max is not None:
                cases.append((v.name, int(v.max) + 1, "above max"))
    return cases


def bad_input_report(fmu_path, decl: FMUDeclaration) -> dict:
    """Feed every invalid value to a live instance; each must be refused with Error/Discard and a message.

    After each refusal the instance is reset and must run a normal step again (the importer stays alive).
    """
    s = FmpySession(fmu_path, decl, instance_name="bad_input")
    params = decl.start_values("parameter")
    findings, results = [], []

    def attempt(label, fn):
        before = len(s.messages)
        status = 0
        try:
            fn()
        except FMURunError as exc:
            status = exc.status
        new = s.messages[before:]
        logged = [m for m in new if m[0] >= 2]
        ok = status in (2, 3) and bool(logged)
        results.append({"case": label, "status": STATUS_NAMES[status], "message": logged[0][2] if logged else ""})
        if not ok:
            findings.append(f"{label}: status {STATUS_NAMES[status]}, logged {len(logged)} message(s)")
        # recover: reset and run one normal step
        try:
            s.start(params)
            s.step(decl.step_size)
            vals = s.get(s.outputs)
            if not all(math.isfinite(float(x)) for x in vals.values()):
                findings.append(f"{label}: after reset the outputs are not finite: {vals}")
        except FMURunError as exc:
            findings.append(f"{label}: recovery by fmi2Reset failed: {exc}")

    s.start(params)
    for name, value, what in _bad_values(decl):
        var = decl.var(name)
        label = f"{name} = {value!r} ({what})"
        if var.causality == "parameter":
            def fn(name=name, value=value):
                s.call(s.fmu.reset)
                s.call(s.fmu.setupExperiment, None, 0.0)
                s.call(s.fmu.enterInitializationMode)
                s.set({name: value})
                s.call(s.fmu.exitInitializationMode)
        else:
            def fn(name=name, value=value):
                s.set({name: value})
                s.step(decl.step_size)
        attempt(label, fn)
    attempt("fmi2DoStep with a negative step size", lambda: s.call(s.fmu.doStep, s.time, -1.0))
    attempt("fmi2DoStep at a wrong communication point", lambda: s.call(s.fmu.doStep, s.time + 1.0, 1e-3))
    out_vr = [s.vr[n] for n in s.outputs if s.types[n] == "Real"]
    if out_vr:
        attempt("fmi2SetReal on an output", lambda: s.call(s.fmu.setReal, [out_vr[0]], [1.0]))
    s.close()
    return {"problems": len(findings), "findings": findings, "cases": len(results), "results": results}


def _child_main(argv: list[str]) -> int:
    mode, name = argv[0], argv[1]
    sys.path.insert(0, str(FMUS_DIR.parent))
    from fmus.build import ensure_built, load_declaration

    decl = load_declaration(name)
    path = ensure_built(name)
    if mode == "bad_input":
        print(json.dumps(bad_input_report(path, decl)))
        return 0
    raise SystemExit(f"unknown mode {mode!r}")


def bad_input_in_child(name: str, timeout: float = 300) -> dict:
    """``bad_input_report`` in a separate Python process; a crash (signal) is reported as a problem."""
    r = subprocess.run([sys.executable, "-m", "fmus.toolchain.harness", "bad_input", name], capture_output=True,
                       text=True, timeout=timeout, cwd=str(FMUS_DIR.parent),
                       env={**os.environ, "PYTHONPATH": str(FMUS_DIR.parent) + os.pathsep +
                            os.environ.get("PYTHONPATH", "")})
    if r.returncode != 0:
        return {"problems": 1, "findings": [f"the importer process died (exit {r.returncode}): "
                                            f"{r.stderr[-500:]}"], "cases": 0}
    return json.loads(r.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
