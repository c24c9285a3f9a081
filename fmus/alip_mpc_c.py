"""ctypes access to the C core of ``alip_mpc.fmu`` (fmus/alip_mpc), for tests and the solve-time benchmark.

The FMU is the product; this harness calls the very same C files without the FMI layer, so that the solve time
can be measured inside C (``clock_gettime`` around ``alip_mpc_solve``) with no Python overhead per call.
The library is compiled on first use into ``build/alip_mpc_c/`` (keyed by a hash of the sources).
"""
from __future__ import annotations

import ctypes
import hashlib
import subprocess
from pathlib import Path

import numpy as np

from controllers.alip_mpc import N_MAX, AlipMpcConfig, MpcInput, MpcResult, config_vector

CORE_DIR = Path(__file__).resolve().parent / "alip_mpc"
QP_DIR = Path(__file__).resolve().parent / "qp"            # the shared QP solver (fmus/qp/dense_qp.c)
SOURCES = (QP_DIR / "dense_qp.c", CORE_DIR / "alip_mpc_core.c", CORE_DIR / "alip_mpc_flat.c")
HEADERS = (QP_DIR / "dense_qp.h", CORE_DIR / "alip_mpc_core.h")
IN_LEN, OUT_LEN = 35, 69
_LIB = None


class CoreError(RuntimeError):
    """The C core rejected a configuration or an input (message from C)."""


def _library() -> ctypes.CDLL:
    global _LIB
    if _LIB is not None:
        return _LIB
    h = hashlib.sha1()
    for f in SOURCES + HEADERS:
        h.update(f.read_bytes())
    out_dir = CORE_DIR.parents[1] / "build" / "alip_mpc_c"
    out_dir.mkdir(parents=True, exist_ok=True)
    so = out_dir / f"libalip_mpc_{h.hexdigest()[:12]}.so"
    if not so.exists():
        tmp = so.with_suffix(".tmp.so")
        subprocess.run(["cc", "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                        "-fPIC", "-shared", "-I", str(QP_DIR), "-o", str(tmp), *[str(s) for s in SOURCES], "-lm"],
                       check=True, capture_output=True)
        tmp.replace(so)
    lib = ctypes.CDLL(str(so))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.alip_mpc_flat_run.argtypes = [dp, dp, ctypes.c_int, ctypes.c_int, dp, dp, ctypes.c_char_p, ctypes.c_int]
    lib.alip_mpc_flat_run.restype = ctypes.c_int
    ip = ctypes.POINTER(ctypes.c_int)
    lib.alip_mpc_flat_qp.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp, dp, dp, ip, ip]
    lib.alip_mpc_flat_qp.restype = ctypes.c_int
    _LIB = lib
    return lib


def pack_config(cfg: AlipMpcConfig, warm_start: bool = True, max_iter: int = 200) -> np.ndarray:
    return config_vector(cfg, warm_start, max_iter)


def pack_input(inp: MpcInput, N: int) -> np.ndarray:
    terr = np.zeros((N_MAX, 3))
    terr[:, 2] = 0.6
    t = inp.terrain_rows(N)
    terr[:N] = t
    a = np.concatenate([np.asarray(inp.x, dtype=float), [inp.t_in_step, inp.stance, inp.v_x_des, inp.v_y_des,
                                                          inp.k_x, inp.k_y, inp.mu], terr.ravel()])
    assert a.size == IN_LEN
    return a


def unpack_output(v: np.ndarray, N: int) -> MpcResult:
    U = v[2:18].reshape(N_MAX, 2)[:N].copy()
    slacks = v[18:58].reshape(N_MAX, 5)[:N].copy()
    r = MpcResult(v[0:2].copy(), U, slacks, int(v[64]), float(v[63]), int(v[65]))
    r.slack_columns, r.qp_solves = int(v[67]), int(v[68])   # diagnostics: slack variables, QPs solved
    return r


def run(cfg: AlipMpcConfig, inputs: list[MpcInput], repeats: int = 1, warm_start: bool = True):
    """Solve ``inputs`` in sequence with one C instance. Returns ``(results, times_us (k, repeats))``."""
    lib = _library()
    k = len(inputs)
    cv = pack_config(cfg, warm_start)
    iv = np.ascontiguousarray(np.stack([pack_input(i, cfg.N_s) for i in inputs]))
    ov = np.zeros((k, OUT_LEN))
    tv = np.zeros((k, max(repeats, 1)))
    msg = ctypes.create_string_buffer(512)
    dp = ctypes.POINTER(ctypes.c_double)
    rc = lib.alip_mpc_flat_run(cv.ctypes.data_as(dp), iv.ctypes.data_as(dp), k, repeats, ov.ctypes.data_as(dp),
                               tv.ctypes.data_as(dp), msg, len(msg))
    if rc != 0:
        where = "configuration" if rc == -1 else f"input {-2 - rc}"
        raise CoreError(f"{where}: {msg.value.decode()}")
    return [unpack_output(o, cfg.N_s) for o in ov], tv


QP_CODES = {0: "optimal", 1: "infeasible", 2: "max_iter", 3: "not_pd"}


def qp_solve(H, g, C, b):
    """The C Goldfarb-Idnani solver alone: ``min 1/2 x'Hx + g'x, C x <= b``. Returns ``(x, code, iterations)``."""
    lib = _library()
    H = np.ascontiguousarray(H, dtype=float)
    g = np.ascontiguousarray(g, dtype=float)
    C = np.ascontiguousarray(np.atleast_2d(C), dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    n, m = g.size, b.size
    x = np.zeros(n)
    it, na = ctypes.c_int(0), ctypes.c_int(0)
    dp = ctypes.POINTER(ctypes.c_double)
    code = lib.alip_mpc_flat_qp(n, m, H.ctypes.data_as(dp), g.ctypes.data_as(dp), C.ctypes.data_as(dp),
                                b.ctypes.data_as(dp), x.ctypes.data_as(dp), ctypes.byref(it), ctypes.byref(na))
    return x, QP_CODES[code], it.value
