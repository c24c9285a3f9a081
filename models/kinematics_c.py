"""Compile the C of :meth:`models.kinematics.Kinematics.generate_c` and call it through ctypes (tests, benchmarks).

The generated file is what a controller FMU compiles; this harness builds it alone with ``cc -std=c99 -O2
-shared`` (no Python or CasADi in the library) plus a timing loop, so that the evaluation time per call is
measured inside C (``clock_gettime`` around ``n`` calls), without the ctypes overhead of one call.
"""
from __future__ import annotations

import ctypes
import subprocess
import time
from pathlib import Path

import numpy as np

# A timing loop around any CasADi-generated function (compiled with the generated file).
TIMING_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <time.h>
typedef int (*kin_fn)(const double **arg, double **res, long long int *iw, double *w, int mem);
/* Mean wall time (ns) of n calls of f. */
double kinematics_time_calls(kin_fn f, const double **arg, double **res, long long int *iw, double *w, int n) {
    struct timespec a, b;
    int i;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (i = 0; i < n; i++) f(arg, res, iw, w, 0);
    clock_gettime(CLOCK_MONOTONIC, &b);
    return ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / n;
}
"""

_DP = ctypes.POINTER(ctypes.c_double)
_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_DP), ctypes.POINTER(_DP), ctypes.POINTER(ctypes.c_longlong),
                       _DP, ctypes.c_int)


class CompiledKinematics:
    """A shared library built from one generated C file, its functions callable like the CasADi ones.

    Parameters
    ----------
    c_file : Path
        ``<prefix>.c`` from :meth:`Kinematics.generate_c`.
    prefix : str
        The prefix given to :meth:`Kinematics.generate_c`.
    functions : list of casadi.Function
        The functions generated into ``c_file`` (their input and output sizes).

    Attributes
    ----------
    compile_seconds : float
        Wall time of the ``cc`` call (s).
    """

    def __init__(self, c_file, prefix: str, functions):
        c_file = Path(c_file)
        timing = c_file.with_name(f"{prefix}_timing.c")
        timing.write_text(TIMING_C)
        so = c_file.with_name(f"lib{prefix}.so")
        t0 = time.perf_counter()
        subprocess.run(["cc", "-std=c99", "-O2", "-fPIC", "-shared", "-o", str(so), str(c_file), str(timing), "-lm"],
                       check=True, capture_output=True, text=True)
        self.compile_seconds = time.perf_counter() - t0
        self.library_path = so
        self._lib = ctypes.CDLL(str(so))
        self._lib.kinematics_time_calls.restype = ctypes.c_double
        self._functions = {f.name(): f for f in functions}
        self._prefix = prefix

    def _call_args(self, name: str, inputs):
        f = self._functions[name]
        ins = [np.ascontiguousarray(np.asarray(x, float).reshape(-1, order="F")) for x in inputs]
        for i, x in enumerate(ins):
            if x.size != f.numel_in(i):
                raise ValueError(f"{self._prefix}_{name}: input '{f.name_in(i)}' expects {f.numel_in(i)} values, "
                                 f"got {x.size}")
        outs = [np.zeros(f.numel_out(i)) for i in range(f.n_out())]
        c_fn = getattr(self._lib, f"{self._prefix}_{name}")
        sz = [ctypes.c_longlong() for _ in range(4)]
        getattr(self._lib, f"{self._prefix}_{name}_work")(*[ctypes.byref(s) for s in sz])
        arg = (_DP * max(1, sz[0].value))(*[x.ctypes.data_as(_DP) for x in ins])
        res = (_DP * max(1, sz[1].value))(*[o.ctypes.data_as(_DP) for o in outs])
        iw = (ctypes.c_longlong * max(1, sz[2].value))()
        w = (ctypes.c_double * max(1, sz[3].value))()
        return c_fn, (arg, res, iw, w), ins, outs

    def __call__(self, name: str, *inputs) -> list[np.ndarray]:
        """Evaluate ``<prefix>_<name>`` at ``inputs`` (arrays in the function's input order); the outputs are
        reshaped as the CasADi function's (column-major)."""
        f = self._functions[name]
        c_fn, (arg, res, iw, w), _, outs = self._call_args(name, inputs)
        if c_fn(arg, res, iw, w, 0) != 0:
            raise RuntimeError(f"{self._prefix}_{name} returned an error")
        return [o.reshape(f.size_out(i), order="F") for i, o in enumerate(outs)]

    def time_per_call(self, name: str, *inputs, calls: int = 1000) -> float:
        """Mean evaluation time (s) of ``calls`` calls of ``<prefix>_<name>``, measured inside C."""
        c_fn, (arg, res, iw, w), _, _ = self._call_args(name, inputs)
        ptr = ctypes.cast(c_fn, ctypes.c_void_p)
        return self._lib.kinematics_time_calls(_FN(ptr.value), arg, res, iw, w, int(calls)) * 1e-9

