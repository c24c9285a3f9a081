"""One FMI 2.0 Co-Simulation FMU instance in the master, on fmpy.

Layering (STYLE.md rule 6): fmpy's raw ctypes functions (named like the C API) -> :class:`Component`, whose
few hot calls (``get_outputs``, ``set_inputs``, ``do_step``) pass preallocated buffers straight to the C
functions and go through one status check, :meth:`Component._check`, that raises :class:`FMUCallError`.
"""
from __future__ import annotations

import ctypes
import hashlib
import itertools
import shutil
import tempfile
import weakref
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
    fmi2CallbackFreeMemoryTYPE
from fmpy.fmi1 import calloc, free

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


class FMUCallError(RuntimeError):
    """An FMI call returned fmi2Error or fmi2Fatal (or fmi2Discard where that is not allowed).

    Attributes
    ----------
    instance, function : str
        Component instance name and FMI function.
    status : int
        The fmi2Status returned.
    """

    def __init__(self, instance: str, function: str, status: int, messages: list[str] | None = None):
        label = STATUS[status] if 0 <= status < len(STATUS) else "illegal status"
        tail = f"; the FMU logged: {' | '.join(messages[-3:])}" if messages else ""
        super().__init__(f"{instance}: {function} returned status {status} ({label}){tail}")
        self.instance, self.function, self.status = instance, function, status


# fmpy's native logger proxy (it formats the variadic arguments) keeps ONE Python logger for the whole process,
# so every Component registers the same dispatcher and tells itself apart by its componentEnvironment id.
_LIVE: dict[int, "weakref.ref[Component]"] = {}
_NEXT_ID = itertools.count(1)


def _dispatch(env, instance, status, category, message) -> None:
    ref = _LIVE.get(int(env or 0))
    comp = ref() if ref is not None else None
    if comp is not None:
        comp._logger(instance, status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class FMUInfo:
    """What the master knows of an FMU without loading its binary."""

    path: Path
    md: object  # fmpy ModelDescription
    variables: dict  # name -> fmpy ScalarVariable

    @property
    def model_identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier


def read_fmu(path: Path) -> FMUInfo:
    """Read and check the model description of an FMI 2.0 CS FMU.

    Raises
    ------
    ValueError
        If the file is not an FMU, not FMI 2.0 or has no Co-Simulation interface (message names the file).
    """
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not an FMU (not a zip archive)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exception subclasses for broken descriptions
        raise ValueError(f"{path}: unreadable modelDescription.xml: {exc}") from None
    if md.fmiVersion != "2.0":
        raise ValueError(f"{path}: FMI version {md.fmiVersion}, the master runs FMI 2.0 FMUs")
    if md.coSimulation is None:
        raise ValueError(f"{path}: no Co-Simulation interface (Model Exchange only)")
    return FMUInfo(path, md, {v.name: v for v in md.modelVariables})


def fmu_record(info: FMUInfo) -> dict:
    """Checksum and version data written to the results (``fmus.json``)."""
    md = info.md
    return {"path": str(info.path), "sha256": sha256(info.path), "modelName": md.modelName,
            "modelIdentifier": info.model_identifier, "guid": md.guid, "fmiVersion": md.fmiVersion,
            "version": md.version, "generationTool": md.generationTool,
            "generationDateAndTime": md.generationDateAndTime, "description": md.description}


class Component:
    """A running FMU instance.

    Parameters
    ----------
    name : str
        Instance name (the scenario's component key).
    info : FMUInfo
        From :func:`read_fmu`.
    on_log : callable(instance, status, category, message), optional
        Receives the FMU's log messages (the event log records warnings and errors).
    """

    def __init__(self, name: str, info: FMUInfo, on_log=None):
        self.name, self.info = name, info
        self.messages: list[str] = []
        self._on_log = on_log
        self._tmp = tempfile.mkdtemp(prefix=f"cosim_{name}_")
        self.unzipdir = extract(str(info.path), unzipdir=self._tmp)
        self.fmu = FMU2Slave(guid=info.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=info.model_identifier, instanceName=name)
        self._env_id = next(_NEXT_ID)
        _LIVE[self._env_id] = weakref.ref(self)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _DISPATCH
        self._callbacks.componentEnvironment = self._env_id
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy  # formats the variadic arguments of the message
            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # pragma: no cover - fmpy without its native logging helper
            pass
        f = self.fmu._functions
        self._f_get = {"Real": f["fmi2GetReal"], "Integer": f["fmi2GetInteger"], "Boolean": f["fmi2GetBoolean"]}
        self._f_set = {"Real": f["fmi2SetReal"], "Integer": f["fmi2SetInteger"], "Boolean": f["fmi2SetBoolean"]}
        self._f_step = f["fmi2DoStep"]
        self._instantiated = False
        self.failed = False

    # -- logging --------------------------------------------------------------------------------------
    def _logger(self, instance, status, category, message):
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")
        if len(self.messages) > 200:
            del self.messages[:100]
        if self._on_log is not None:
            self._on_log(self.name, int(status), cat, text)

    def _check(self, function: str, status: int) -> int:
        if status > 1:
            if status >= 3:
                self.failed = True  # no fmi2Terminate in the error state, only fmi2FreeInstance
            raise FMUCallError(self.name, function, status, self.messages)
        return status

    # -- life cycle -----------------------------------------------------------------------------------
    def instantiate(self, start_time: float, stop_time: float) -> None:
        fmu = self.fmu
        comp = fmu.fmi2Instantiate(self.name.encode(), 1, self.info.md.guid.encode(),
                                   Path(self.unzipdir, "resources").as_uri().encode(),
                                   ctypes.byref(self._callbacks), 0, 0)
        if not comp:
            raise FMUCallError(self.name, "fmi2Instantiate", 3, self.messages)
        fmu.component = comp
        fmu.callbacks = self._callbacks
        self._instantiated = True
        self._comp = comp
        self._check("fmi2SetupExperiment",
                    fmu._functions["fmi2SetupExperiment"](comp, 0, 0.0, start_time, 0, stop_time))

    def enter_initialization(self) -> None:
        self._check("fmi2EnterInitializationMode", self.fmu._functions["fmi2EnterInitializationMode"](self._comp))

    def exit_initialization(self) -> None:
        self._check("fmi2ExitInitializationMode", self.fmu._functions["fmi2ExitInitializationMode"](self._comp))

    def set_value(self, var, value) -> None:
        """Set one variable (``var`` an fmpy ScalarVariable) of type Real, Integer, Boolean or String."""
        vr = (ctypes.c_uint * 1)(var.valueReference)
        t = var.type
        if t == "Real":
            buf, fn = (ctypes.c_double * 1)(float(value)), self.fmu._functions["fmi2SetReal"]
        elif t in ("Integer", "Enumeration"):
            buf, fn = (ctypes.c_int * 1)(int(value)), self.fmu._functions["fmi2SetInteger"]
        elif t == "Boolean":
            buf, fn = (ctypes.c_int * 1)(1 if value else 0), self.fmu._functions["fmi2SetBoolean"]
        else:
            buf, fn = (ctypes.c_char_p * 1)(str(value).encode()), self.fmu._functions["fmi2SetString"]
        self._check(f"fmi2Set{t} ({var.name})", fn(self._comp, vr, 1, buf))

    def get_value(self, var):
        vr = (ctypes.c_uint * 1)(var.valueReference)
        t = var.type
        if t == "Real":
            buf, fn = (ctypes.c_double * 1)(), self.fmu._functions["fmi2GetReal"]
        elif t in ("Integer", "Enumeration", "Boolean"):
            buf = (ctypes.c_int * 1)()
            fn = self.fmu._functions["fmi2GetBoolean" if t == "Boolean" else "fmi2GetInteger"]
        else:
            buf, fn = (ctypes.c_char_p * 1)(), self.fmu._functions["fmi2GetString"]
        self._check(f"fmi2Get{t} ({var.name})", fn(self._comp, vr, 1, buf))
        v = buf[0]
        return v.decode() if isinstance(v, bytes) else (bool(v) if t == "Boolean" else v)

    # -- the hot path -----------------------------------------------------------------------------------
    def bind(self, outputs: list, inputs: list, out_view: np.ndarray | None = None) -> None:
        """Prepare buffers for the variables read each step (``outputs``) and set each step (``inputs``),
        both lists of fmpy ScalarVariables of type Real, Integer or Boolean.

        ``out_view`` (float64, contiguous, ``len(outputs)``) receives the outputs; when every output is Real
        the FMU writes straight into it (no copy)."""
        self.out_values = out_view if out_view is not None else np.zeros(len(outputs))
        self.in_values = np.zeros(len(inputs))
        self.out_groups = self._groups(outputs, self.out_values)
        self.in_groups = self._groups(inputs, self.in_values)
        self._out_direct = len(self.out_groups) == 1 and self.out_groups[0][0] == "Real"
        self._in_direct = len(self.in_groups) == 1 and self.in_groups[0][0] == "Real"

    def _groups(self, variables, values: np.ndarray):
        groups = []
        types = [("Integer" if v.type == "Enumeration" else v.type) for v in variables]
        for t in ("Real", "Integer", "Boolean"):
            idx = [i for i, vt in enumerate(types) if vt == t]
            if not idx:
                continue
            n = len(idx)
            vr = (ctypes.c_uint * n)(*[variables[i].valueReference for i in idx])
            if t == "Real" and n == len(variables) and values.flags.c_contiguous:
                buf = values  # the FMU reads / writes the master's vector directly
            else:
                buf = np.zeros(n, dtype=np.float64 if t == "Real" else np.int32)
            ptr = buf.ctypes.data_as(ctypes.POINTER(ctypes.c_double if t == "Real" else ctypes.c_int))
            groups.append((t, np.asarray(idx, dtype=np.intp), vr, n, buf, ptr, self._f_get[t], self._f_set[t]))
        return groups

    def get_outputs(self) -> np.ndarray:
        """Read the bound outputs into ``out_values`` (float64, in ``bind`` order) and return it."""
        out = self.out_values
        for t, idx, vr, n, buf, ptr, fget, _ in self.out_groups:
            st = fget(self._comp, vr, n, ptr)
            if st > 1:
                self._check(f"fmi2Get{t}", st)
            if not self._out_direct:
                out[idx] = buf
        return out

    def set_inputs(self) -> None:
        """Write ``in_values`` (float64, ``bind`` order) to the bound inputs (Integer/Boolean rounded)."""
        vals = self.in_values
        for t, idx, vr, n, buf, ptr, _, fset in self.in_groups:
            if not self._in_direct:
                buf[:] = vals[idx] if t == "Real" else np.rint(vals[idx])
            st = fset(self._comp, vr, n, ptr)
            if st > 1:
                self._check(f"fmi2Set{t}", st)

    def do_step(self, t: float, h: float) -> int:
        """``fmi2DoStep(t, h)``; returns the status (0 ok, 1 warning, 2 discard); raises on error."""
        st = self._f_step(self._comp, t, h, 1)
        if st > 2:
            self._check("fmi2DoStep", st)
        return st

    def close(self) -> None:
        try:
            if self._instantiated:
                try:
                    if not self.failed:
                        self.fmu._functions["fmi2Terminate"](self._comp)
                finally:
                    self.fmu._functions["fmi2FreeInstance"](self._comp)
                self._instantiated = False
            _LIVE.pop(self._env_id, None)
            self.fmu.freeLibrary()
        except Exception:  # closing must not mask the error that made us close
            pass
        shutil.rmtree(self._tmp, ignore_errors=True)
