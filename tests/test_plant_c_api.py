"""The C API (plant/src/plant_c.h, libplant_c.so) runs the same core as the Python module: from a flat
specification written by plant.robot.write_flat_spec it builds the same model (RABBIT, and the 3D robots with
joint quaternions, ball joints, loops, springs, damping, armature, torque limits and contact radii: same names,
mass matrix, constrained accelerations and contact forces), reproduces a Python run bit for bit, refuses NaN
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
    for name in ("plant_free", "plant_restart_integrator"):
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
    for name in ("plant_coordinate_name", "plant_speed_name", "plant_actuator_joint", "plant_contact_name"):
        getattr(lib, name).restype = ctypes.c_char_p
        getattr(lib, name).argtypes = [ctypes.c_void_p, ctypes.c_int]
    for name in ("plant_num_contacts", "plant_num_actuators"):
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.plant_mass_matrix.argtypes = [ctypes.c_void_p, D]
    lib.plant_get_udot.argtypes = [ctypes.c_void_p, D]
    lib.plant_get_u.argtypes = [ctypes.c_void_p, D]
    lib.plant_get_contact.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int), D]
    return lib


def _ptr(a):
    return a.ctypes.data_as(D)


# CVODE's estimate; a fixed first step; the one-step method
@pytest.mark.parametrize("first_step", [{}, {"init_step": 2e-4}, {"method": "erk", "erk_table": "bs3"}])
def test_c_api_reproduces_the_python_plant_bit_for_bit(tmp_path, first_step):
    lib = _lib()
    spec = tmp_path / "rabbit.spec"
    terrain = {"kind": "slope", "k_x": -0.03, "mu": 0.9}
    write_flat_spec(spec, "rabbit", terrain, rtol=1e-9, atol=1e-10, **first_step)
    h = lib.plant_create(str(spec).encode())
    assert h, lib.plant_create_error().decode()
    try:
        q0 = np.array([0.0, 0.85, 0.05, math.pi - 0.25, 0.3, math.pi + 0.2, 0.2])
        u0 = np.zeros(7)
        tau = np.array([3.0, -2.0, 1.0, 0.5])
        py = plant.Plant("rabbit", terrain=terrain, rtol=1e-9, atol=1e-10, **first_step)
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
        # state array: save (the snapshot holds no CVODE history: restart it here too), run, restore, run again
        # -> identical
        st = np.zeros(lib.plant_state_size(h))
        lib.plant_get_state(h, _ptr(st))
        lib.plant_restart_integrator(h)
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


def _names(lib, h, fn, n):
    return [getattr(lib, fn)(h, i).decode() for i in range(n)]


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("name", ["cassie", "digit"])
def test_c_api_builds_the_python_model_of_a_3d_robot(tmp_path, name):
    """Same names; at 10 random states near the standing pose (at rest, the lowest point touching a slope),
    with random torques: D(q), udot and every contact force and mode equal the Python plant's (1e-12 rel), then
    20 ms of simulation give the same state bit for bit."""
    from fmus.plant_common.plant_fmu import standing_state

    lib = _lib()
    spec = tmp_path / f"{name}.spec"
    k_x, k_y = 0.04, -0.03
    terrain = {"kind": "slope", "k_x": k_x, "k_y": k_y, "mu": 0.8}
    write_flat_spec(spec, name, terrain)
    h = lib.plant_create(str(spec).encode())
    assert h, lib.plant_create_error().decode()
    try:
        py = plant.Plant(name, terrain=terrain)
        nq, nu, nc, na = py.nq, py.nu, len(py.contact_names), len(py.actuated_joints)
        assert (lib.plant_nq(h), lib.plant_nu(h), lib.plant_num_contacts(h), lib.plant_num_actuators(h)) == \
            (nq, nu, nc, na)
        assert _names(lib, h, "plant_coordinate_name", nq) == py.coordinate_names
        assert _names(lib, h, "plant_speed_name", nu) == list(py.core.speed_names)
        assert _names(lib, h, "plant_contact_name", nc) == py.contact_names
        assert _names(lib, h, "plant_actuator_joint", na) == py.actuated_joints
        assert lib.plant_coordinate_name(h, nq) is None
        _, q_stand, _ = standing_state(name)
        rng = np.random.default_rng(7)
        worst = {"D": 0.0, "udot": 0.0, "force": 0.0}
        n_touch = 0
        iz = py.coordinate_names.index("z")
        for _ in range(10):
            q = q_stand.copy()
            q[:4] += rng.normal(scale=0.03, size=4)
            q[:4] /= np.linalg.norm(q[:4])
            q[4:6] += rng.uniform(-0.2, 0.2, 2)
            gaps = [(py.contact_position(c, q)[2] - k_x * py.contact_position(c, q)[0]
                     - k_y * py.contact_position(c, q)[1]) / math.sqrt(1 + k_x ** 2 + k_y ** 2)
                    - py.spec.contacts[i].radius for i, c in enumerate(py.contact_names)]
            q[iz] -= min(gaps) * math.sqrt(1 + k_x ** 2 + k_y ** 2)
            u = np.zeros(nu)  # at rest, so the touching point is pressed
            tau = rng.uniform(-10, 10, na)
            py.set_state(q, u)
            py.set_torques(tau)
            assert lib.plant_set_configuration(h, 0.0, _ptr(q), _ptr(u)) == 0
            assert lib.plant_set_torques(h, _ptr(tau)) == 0
            D = np.zeros((nu, nu))
            assert lib.plant_mass_matrix(h, _ptr(D)) == 0
            worst["D"] = max(worst["D"], _rel(D, py.mass_matrix()))
            a = np.zeros(nu)
            assert lib.plant_get_udot(h, _ptr(a)) == 0, lib.plant_last_error(h).decode()
            worst["udot"] = max(worst["udot"], _rel(a, py.accelerations()))
            modes, forces = py.modes(), py.contact_forces()
            for i, c in enumerate(py.contact_names):
                mode, f = ctypes.c_int(), np.zeros(3)
                assert lib.plant_get_contact(h, i, ctypes.byref(mode), _ptr(f)) == 0
                assert mode.value == {"free": 0, "stick": 1, "slip": 2}[modes[c]]
                worst["force"] = max(worst["force"], _rel(f, forces[c]))
                n_touch += modes[c] != "free"
        assert n_touch >= 3  # the states exercise the contact forces (others lift off under the torques)
        assert max(worst.values()) <= 1e-12, worst
        for k in range(1, 5):
            py.advance(0.005 * k)
            assert lib.plant_advance(h, 0.005 * k) == 0, lib.plant_last_error(h).decode()
        qc, uc = np.zeros(nq), np.zeros(nu)
        lib.plant_get_q(h, _ptr(qc))
        lib.plant_get_u(h, _ptr(uc))
        assert np.array_equal(qc, py.q) and np.array_equal(uc, py.u)
    finally:
        lib.plant_free(h)


def test_flat_spec_carries_every_spec_field(tmp_path):
    """Every field of the Python RobotSpec of the 3D robots appears in the flat file (a field the writer dropped
    would silently take its C++ default)."""
    from plant import robot

    spec = robot.load_robot("cassie")
    f = tmp_path / "c.spec"
    write_flat_spec(f, spec)
    text = f.read_text().splitlines()
    body = next(ln.split() for ln in text if ln.startswith("body left-hip-roll "))
    b = next(b for b in spec.bodies if b.name == "left-hip-roll")
    assert [float(x) for x in body[5:5 + 15]] == [*b.joint_origin, *b.joint_quat, *b.joint_axis, 1.0,
                                                  b.range_lo, b.range_hi, b.damping, b.frictionloss]
    assert body[-1] == "1"  # rod_spin_damping (default)
    next(b for b in spec.bodies if b.name == "left-achilles-rod").rod_spin_damping = False
    write_flat_spec(f, spec)
    rod = next(ln.split() for ln in f.read_text().splitlines() if ln.startswith("body left-achilles-rod "))
    assert rod[-1] == "0" and len(rod) == len(body)
    assert any(ln.split()[1:3] == ["left-achilles-rod", "point"] for ln in text if ln.startswith("loop "))
    c = next(ln.split() for ln in text if ln.startswith("contact left-toe "))
    assert float(c[6]) == 0.02  # radius
    a = next(ln.split() for ln in text if ln.startswith("actuator left-knee "))
    assert float(a[4]) == next(x.torque_limit for x in spec.actuators if x.joint == "left-knee") > 0


def test_c_api_spec_errors_name_line_and_field(tmp_path):
    lib = _lib()
    f = tmp_path / "bad.spec"
    f.write_text("robot r planar 9.81 0 0 0\n"
                 "body b world - revolute 0 0 0 1 0 0 0 0 1 0 0 0 0 0 0 heavy 0 0 0 1 1 1 0 0 0\n")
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
