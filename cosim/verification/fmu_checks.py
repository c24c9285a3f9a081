"""Verification checks of every FMU this project builds (``fmus/<name>/declaration.py``), plus the closed loop
of ``alip_1step.fmu`` driving ``alip_model.fmu``.

Per FMU seven checks are generated in a loop (so a new declaration gets them all): ``fmu.<name>.<kind>`` for
each kind of ``_PER_FMU``, with the docstring ``_KIND_DOCS[kind]``. Every check builds its FMU first
(incrementally). ``matches_reference`` verifies the thesis equations the FMU implements
(``_REFERENCE_EQUATIONS``); the other kinds are software checks.
"""
from __future__ import annotations

import math
import tempfile

import numpy as np

from cosim.verification.registry import check

SEED = 20231201
N_REFERENCE = 1000
N_LIBCOSIM = 20
N_REBUILD = 200


def _fmus():
    from fmus import build

    return build.fmu_names()


def _load(name):
    from fmus import build

    return build.load_declaration(name), build.ensure_built(name)


def _load_with_cases(name, kind, seed_offset, default):
    """Declaration, built FMU and the declaration's random cases for check ``kind`` (its own count in
    ``check_cases``, else ``default``)."""
    decl, path = _load(name)
    return decl, path, decl.random_cases(np.random.default_rng(SEED + seed_offset), decl.check_cases.get(kind, default))


def _fmpy_outputs(path, decl, cases, ns_clock: bool = False, **session):
    """Outputs of every case in one fmpy session of the FMU at ``path`` (``ns_clock``: see FmpySession.run_case)."""
    from fmus.toolchain import harness

    s = harness.FmpySession(path, decl, **session)
    try:
        return [s.run_case(c, ns_clock=ns_clock) for c in cases]
    finally:
        s.close()


def _validate(name):
    def run():
        from fmpy.validation import validate_fmu

        _, path = _load(name)
        problems = validate_fmu(str(path))
        return len(problems), {"problems": problems[:20]}
    return run


def _exports(name):
    def run():
        from fmus.toolchain import harness

        _, path = _load(name)
        return harness.export_problems(path, name)
    return run


def _rebuild(name):
    def run():
        from fmus.toolchain import harness

        decl, path, cases = _load_with_cases(name, "rebuild_from_sources", 1, N_REBUILD)
        with tempfile.TemporaryDirectory() as d:
            unz = harness.rebuild_from_sources(path, d)
            out_a = _fmpy_outputs(path, decl, cases, instance_name="shipped")
            out_b = _fmpy_outputs(path, decl, cases, unzipdir=str(unz), instance_name="rebuilt")
        n_diff = harness.bitwise_differences(out_a, out_b)
        n_values = sum(len(s) for c in out_a for s in c)
        worst, where = harness.compare_outputs(out_b, out_a)
        return n_diff, {"values_compared": n_values, "max_rel_difference": worst, "worst": where,
                        "builder": "fmpy.build.build_platform_binary (CMake, Release)"}
    return run


def _matches_reference(name):
    def run():
        from fmus.toolchain import harness

        decl, path, cases = _load_with_cases(name, "matches_reference", 0, N_REFERENCE)
        got = _fmpy_outputs(path, decl, cases, instance_name="reference")
        want = [decl.reference(c) for c in cases]
        worst, where = harness.compare_outputs(got, want)
        return worst, {"cases": len(cases), "steps": sum(len(c.inputs) for c in cases), "worst": where,
                       "metric": "|fmu - ref| / max(1, |ref|)"}
    return run


def _libcosim(name):
    def run():
        from fmus.toolchain import harness

        decl, path, cases = _load_with_cases(name, "libcosim_equals_fmpy", 2, N_LIBCOSIM)
        for c in cases:  # libcosim's clock counts nanoseconds: use whole-millisecond steps
            c.h = max(1e-3, round(c.h, 3))
        lc = [harness.run_case_libcosim(path, decl, c) for c in cases]
        fm = _fmpy_outputs(path, decl, cases, ns_clock=True, instance_name="fmpy")  # libcosim's communication points
        worst, where = harness.compare_outputs(lc, fm)
        return worst, {"cases": len(cases), "bitwise_different_values": harness.bitwise_differences(lc, fm),
                       "worst": where}
    return run


def _bad_input(name):
    def run():
        from fmus.toolchain import harness

        _load(name)
        rep = harness.bad_input_in_child(name)
        return rep["problems"], {"cases": rep.get("cases"), "findings": rep.get("findings", [])[:20],
                                 "examples": [r["message"] for r in rep.get("results", [])[:4]]}
    return run


def _lifecycle(name):
    def run():
        from fmus.toolchain import harness

        decl, path = _load(name)
        return harness.lifecycle_under_valgrind(path, decl, n_outer=1000, n_steps=10)
    return run


_PER_FMU = {
    "validate": (_validate, 0, "problems"),
    "exports": (_exports, 0, "symbols"),
    "rebuild_from_sources": (_rebuild, 0, "values"),
    "matches_reference": (_matches_reference, 1e-12, "rel"),
    "libcosim_equals_fmpy": (_libcosim, 1e-12, "rel"),
    "bad_input": (_bad_input, 0, "problems"),
    "lifecycle": (_lifecycle, 0, "errors"),
}

_KIND_DOCS = {
    "validate": "problems reported by ``fmpy.validation.validate_fmu``.",
    "exports": "FMI 2.0 functions missing from, plus other symbols in, the binary's dynamic table.",
    "rebuild_from_sources": "output values that differ bitwise between the shipped binary and one rebuilt from "
                            "the FMU's own ``sources/`` (fmpy's CMake project), over 200 random runs (fewer where "
                            "the declaration sets ``check_cases``).",
    "matches_reference": "``max |fmu - ref| / max(1, |ref|)`` over 1000 random runs (fewer where the declaration "
                         "sets ``check_cases``, e.g. the 3D plants) against the Python reference the declaration "
                         "names.",
    "libcosim_equals_fmpy": "the same measure as matches_reference between libcosim (libcosimpy) and fmpy over 20 "
                            "runs (fewer where the declaration sets ``check_cases``).",
    "bad_input": "invalid values not refused with fmi2Error/fmi2Discard plus a logged message, or not recoverable "
                 "by fmi2Reset (run in a child process: a crash counts as a problem).",
    "lifecycle": "valgrind memcheck errors (incl. definite/indirect leaks) over 1000 "
                 "instantiate/run/reset/run/state/terminate/free cycles of a C importer.",
}

# The thesis equations each FMU's Python reference implements (``matches_reference`` verifies them in the C
# code); FMUs not listed (joint PD, the plants: their reference is the same C++ core) verify none.
_REFERENCE_EQUATIONS = {
    "alip_1step": ("(3.10)", "(3.11)", "(3.12)", "(3.21)", "(4.12)", "Sect. 3.3"),
    "alip_model": ("(3.10)", "(3.11)", "(3.12)", "(4.12)"),
    "alip_mpc": ("(3.12)", "(3.16)", "(4.6)", "(4.12)", "(4.13)"),
    "impact_map": ("(3.11)", "(3.12)", "(4.12)"),
    "io_l_rabbit": ("(A.5)-(A.11)",),
    "io_nmpc_rabbit": ("(A.12)", "(A.17.1)", "(A.17.2)", "(A.18)"),
    "walking_cassie": ("(3.22)", "(3.23)", "Sect. 3.4"),
}

# FMUs whose outputs amplify rounding beyond the generic 1e-12: walking_cassie's torques are joint gains up to
# 800 N m/rad times IK positions that two backward-stable Householder QR implementations (LAPACK in the Python
# reference, the FMU's own C) give to a few ulp (~1e-15 rad), a floor of ~2e-12 N m (measured 2.0e-12).
_REFERENCE_TOLERANCE = {"walking_cassie": 1e-11}

for _name in _fmus():
    for _kind, (_factory, _tol, _unit) in _PER_FMU.items():
        if _kind == "matches_reference":
            _tol = _REFERENCE_TOLERANCE.get(_name, _tol)
        _f = _factory(_name)
        _f.__doc__ = f"fmus/{_name}.fmu, {_kind}: {_KIND_DOCS[_kind]}"
        _equations = _REFERENCE_EQUATIONS.get(_name, ()) if _kind == "matches_reference" else ()
        check(f"fmu.{_name}.{_kind}", tolerance=_tol, unit=_unit, equations=_equations)(_f)


# ---- closed loop: alip_1step.fmu driving alip_model.fmu -------------------------------------------------

CLOSED_LOOP_STEPS = 20
CLOSED_LOOP_DT = 0.01          # s, communication step of both FMUs
V_DES = (0.5, 0.2)             # m/s, commanded average (forward, lateral) velocity


def closed_loop(k_x: float, k_y: float, wire_slope: bool = True, n_steps: int = CLOSED_LOOP_STEPS,
                v_des=V_DES, robot: str = "cassie") -> dict:
    """Run alip_1step.fmu -> alip_model.fmu (fmpy, Gauss-Seidel: controller first) for ``n_steps`` steps.

    The plant uses the slope-aware impact (4.12) on a slope and (3.12) on flat ground; the controller gets the
    true slope when ``wire_slope`` (terrain-aware 1-step), else ``k = 0`` (the thesis's ALIP-1step baseline).
    The average CoM velocity over the last two steps (one gait period) is compared with the command.
    """
    from models.alip import load_alip_params

    from fmus.toolchain import harness

    p = load_alip_params(robot)
    ctrl_decl, ctrl_path = _load("alip_1step")
    plant_decl, plant_path = _load("alip_model")
    ctrl = harness.FmpySession(ctrl_path, ctrl_decl, instance_name="controller")
    plant = harness.FmpySession(plant_path, plant_decl, instance_name="plant")
    sloped = k_x != 0.0 or k_y != 0.0
    try:
        plant.start({"m": p.m, "z_H": p.z_H, "T_s": p.T_s, "g": p.g, "impact_model": 1 if sloped else 0,
                     "stance0": 1}, {"k_x": k_x, "k_y": k_y})
        ctrl.start({"m": p.m, "z_H": p.z_H, "T_s": p.T_s, "W": p.W, "g": p.g},
                   {"k_x": k_x if wire_slope else 0.0, "k_y": k_y if wire_slope else 0.0,
                    "v_x_des": v_des[0], "v_y_des": v_des[1]})
        n_comm = int(round(n_steps * p.T_s / CLOSED_LOOP_DT))
        com = {}
        for n in range(n_comm):
            t = n * CLOSED_LOOP_DT
            y = plant.get(["x_c", "y_c", "L_x", "L_y", "t_in_step", "stance", "impact_count", "p_st_x", "p_st_y"])
            com.setdefault(y["impact_count"], (y["p_st_x"] + y["x_c"], y["p_st_y"] + y["y_c"]))
            ctrl.set({k: y[k] for k in ("x_c", "y_c", "L_x", "L_y", "t_in_step", "stance")})
            u = ctrl.get(["u_x", "u_y"])
            ctrl.call(ctrl.fmu.doStep, t, CLOSED_LOOP_DT)
            plant.set({"u_x": u["u_x"], "u_y": u["u_y"]})
            plant.call(plant.fmu.doStep, t, CLOSED_LOOP_DT)
        y = plant.get(["x_c", "y_c", "impact_count", "p_st_x", "p_st_y"])
        com.setdefault(y["impact_count"], (y["p_st_x"] + y["x_c"], y["p_st_y"] + y["y_c"]))
    finally:
        ctrl.close()
        plant.close()
    last = max(com)
    a, b, c = np.array(com[last - 4]), np.array(com[last - 2]), np.array(com[last])
    v = (c - b) / (2 * p.T_s)
    v_prev = (b - a) / (2 * p.T_s)
    err = float(np.linalg.norm(v - np.asarray(v_des)))
    return {"velocity": v.tolist(), "v_des": list(v_des), "error": err, "impacts": last,
            "change_from_previous_period": float(np.linalg.norm(v - v_prev)),
            "k": [k_x, k_y], "controller_slope_wired": wire_slope}


@check("fmu.closed_loop.alip_1step_flat_velocity_error", tolerance=1e-6, unit="m/s",
       equations=("(3.12)", "(3.21)", "Sect. 3.3"))
def closed_loop_flat():
    """|average velocity over steps 19-20 - command| of alip_1step.fmu driving alip_model.fmu, flat ground."""
    r = closed_loop(0.0, 0.0)
    return r["error"], r


@check("fmu.closed_loop.alip_1step_slope10_velocity_error", tolerance=1e-3, unit="m/s",
       equations=("Sect. 3.3", "Fig. 3.4"))
def closed_loop_slope10():
    """Same on a 10 degree lateral slope, plant impact (4.12), controller given the slope.

    The deadbeat controller hits its momentum targets exactly, but the targets (3.21) and the velocity map
    ``desired_momenta`` assume momentum conservation at impact; under (4.12) on a lateral slope the momentum
    jumps by ``m k_y (v_y u_x - v_x u_y)`` at every impact, which leaves a small steady bias (measured
    3.5e-4 m/s, 0.07 % of the command; it no longer changes from one gait period to the next). The tolerance
    1e-3 m/s is 0.2 % of the command. The details also report the thesis's baseline (controller slope wired
    to 0: 1.4e-3 m/s, which would fail) and a 10 degree incline (exact).
    """
    k = math.tan(math.radians(10.0))
    r = closed_loop(0.0, k)
    r["baseline_k0_lateral_slope"] = closed_loop(0.0, k, wire_slope=False)
    r["incline_10deg"] = closed_loop(k, 0.0)
    r["baseline_k0_incline_10deg"] = closed_loop(k, 0.0, wire_slope=False)
    return r["error"], r
