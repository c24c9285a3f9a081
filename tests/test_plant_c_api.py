"""The C API (plant/src/plant_c.h, libplant_c.so) runs the same core as the Python module: from a flat
specification written by plant.robot.write_flat_spec it reproduces a Python run bit for bit, refuses NaN
torques with a message, and its state array restores exactly."""
import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plant._plant")
import plant  # noqa: E402
from plant.robot import write_flat_spec  # noqa: E402

LIB = Path(plant.__file__).parent / "libplant_c.so"
pytestmark = pytest.mark.skipif(not LIB.exists(), reason="libplant_c.so not built")

D = ctypes.POINTER(ctypes.c_double)


def _lib():
    lib = ctypes.CDLL(str(LIB))
    lib.plant_create.restype = ctypes.c_void_p
    lib.plant_create.argtypes = [ctypes.c_char_p]
    lib.plant_create_error.restype = ctypes.c_char_p
    lib.plant_last_error.restype = ctypes.c_char_p
    lib.plant_last_error.argtypes = [ctypes.c_void_p]
    for name in ("plant_free",):
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    for name in ("plant_nq", "plant_nu", "plant_state_size"):
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.plant_set_configuration.argtypes = [ctypes.c_void_p, ctypes.c_double, D, D]
    lib.plant_set_torques.argtypes = [ctypes.c_void_p, D]
    lib.plant_advance.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.plant_get_q.argtypes = [ctypes.c_void_p, D]
    lib.plant_get_state.argtypes = [ctypes.c_void_p, D]
    lib.plant_set_state.argtypes = [ctypes.c_void_p, D]
    lib.plant_impact_count.restype = ctypes.c_long
    lib.plant_impact_count.argtypes = [ctypes.c_void_p]
    return lib


def _ptr(a):
    return a.ctypes.data_as(D)


def test_c_api_reproduces_the_python_plant_bit_for_bit(tmp_path):
    lib = _lib()
    spec = tmp_path / "rabbit.spec"
    terrain = {"kind": "slope", "k_x": -0.03, "mu": 0.9}
    write_flat_spec(spec, "rabbit", terrain, rtol=1e-9, atol=1e-10)
    h = lib.plant_create(str(spec).encode())
    assert h, lib.plant_create_error().decode()
    try:
        q0 = np.array([0.0, 0.85, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2])
        u0 = np.zeros(7)
        tau = np.array([3.0, -2.0, 1.0, 0.5])
        py = plant.Plant("rabbit", terrain=terrain, rtol=1e-9, atol=1e-10)
        py.set_state(q0, u0)
        py.set_torques(tau)
        assert lib.plant_set_configuration(h, 0.0, _ptr(q0), _ptr(u0)) == 0
        assert lib.plant_set_torques(h, _ptr(tau)) == 0
        for k in range(1, 41):  # 0.4 s in 10 ms steps, through the landing
            py.advance(0.01 * k)
            assert lib.plant_advance(h, 0.01 * k) == 0, lib.plant_last_error(h).decode()
        qc = np.zeros(7)
        lib.plant_get_q(h, _ptr(qc))
        assert np.array_equal(qc, py.q)
        assert lib.plant_impact_count(h) == py.impact_count >= 1
        # state array: save, run, restore, run again -> identical
        st = np.zeros(lib.plant_state_size(h))
        lib.plant_get_state(h, _ptr(st))
        lib.plant_advance(h, 0.5)
        lib.plant_get_q(h, _ptr(qc))
        q_a = qc.copy()
        assert lib.plant_set_state(h, _ptr(st)) == 0
        lib.plant_advance(h, 0.5)
        lib.plant_get_q(h, _ptr(qc))
        assert np.array_equal(qc, q_a)
        # NaN torque: refused with a message, the plant keeps working
        bad = np.array([0.0, np.nan, 0.0, 0.0])
        assert lib.plant_set_torques(h, _ptr(bad)) == -1
        assert "torque 1 ('right_knee') is not finite" in lib.plant_last_error(h).decode()
        assert lib.plant_advance(h, 0.51) == 0
    finally:
        lib.plant_free(h)


def test_c_api_spec_errors_name_line_and_field(tmp_path):
    lib = _lib()
    f = tmp_path / "bad.spec"
    f.write_text("robot r planar 9.81 0\nbody b world - revolute 0 0 0 0 1 0 heavy 0 0 0 1 1 1 0 0 0\n")
    assert not lib.plant_create(str(f).encode())
    assert "bad.spec:2: field 'mass': expected a finite number, got 'heavy'" in lib.plant_create_error().decode()


@pytest.mark.parametrize("lib", ["_plant", "libplant_c"])
def test_sundials_symbols_are_not_exported(lib):
    # SUNDIALS is linked statically with hidden symbols, so another CVODE in the process (fmpy's, or the
    # SUNDIALS-named symbols of Debian's libSimTKmath) cannot bind to ours or ours to theirs.
    import shutil
    import subprocess
    if shutil.which("nm") is None:
        pytest.skip("nm not available")
    path = next(Path(plant.__file__).parent.glob(f"{lib}*.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True)
    bad = [ln for ln in out.stdout.splitlines() if any(k in ln for k in (" CVode", " N_V", " SUN"))]
    assert bad == []
