"""Plant FMUs on terrain_kind 3 (piecewise-planar patches, each with its friction): the touchdown happens on the
patch below the foot, at the free-fall time of that patch's height."""
import math

import numpy as np
import pytest

pytest.importorskip("fmpy")

from fmus import build  # noqa: E402
from fmus.toolchain import harness  # noqa: E402
from fmus.toolchain.harness import FMURunError  # noqa: E402

G = 9.81
H = 1e-3   # communication step (s)


def first_touchdown(robot: str, params: dict, contacts: list[str], n_steps: int) -> tuple[float, str]:
    """Time (end of the 1 ms step) and name of the first of ``contacts`` whose mode leaves free, from rest."""
    decl, path = build.load_declaration(f"plant_{robot}"), build.ensure_built(f"plant_{robot}")
    s = harness.FmpySession(path, decl, instance_name="patches")
    try:
        s.start(params)
        for k in range(1, n_steps + 1):
            s.step(H)
            modes = s.get([f"mode_{c}" for c in contacts])
            hit = [c for c in contacts if modes[f"mode_{c}"] != 0]
            if hit:
                return k * H, hit[0]
    finally:
        s.close()
    raise AssertionError(f"no touchdown of {contacts} within {n_steps} steps")


def lowest_gap(robot: str, q0: dict, contacts: list[str], z_ground: float) -> float:
    import plant

    p = plant.Plant(robot)
    q = np.array([q0[f"q0_{c}"] for c in (n.replace("-", "_").replace(":", "_") for n in p.coordinate_names)])
    names = {n.replace("-", "_"): i for i, n in enumerate(p.contact_names)}   # FMU names: '-' written '_'
    return min(p.contact_position(names[c], q)[2] - p.spec.contacts[names[c]].radius - z_ground for c in contacts)


def start_values(robot: str) -> dict:
    decl = build.load_declaration(f"plant_{robot}")
    return {v.name: v.start for v in decl.variables if v.name.startswith("q0_")}


def test_rabbit_lands_on_the_raised_patch_below_its_feet_at_the_free_fall_time():
    """A raised patch z = 0.1 m over x in [-1, 1) under RABBIT, z = 0 elsewhere: touchdown at sqrt(2 d / g) with d
    the feet's gap to the raised patch (not to z = 0), to within one communication step."""
    q0 = start_values("rabbit")
    q0["q0_z"] += 0.1 + 0.02
    params = {"terrain_kind": 3, "n_patches": 2, "patch_0_x_min": -1.0, "patch_0_x_max": 1.0, "patch_0_z_0": 0.1,
              **q0}
    d = lowest_gap("rabbit", q0, ["left_foot", "right_foot"], 0.1)
    t, _ = first_touchdown("rabbit", params, ["left_foot", "right_foot"], 200)
    t_fall = math.sqrt(2.0 * d / G)
    assert t - H < t_fall <= t + 1e-12


def test_cassie_left_foot_lands_first_on_the_higher_lateral_patch():
    """Patches split at y = base y: the left foot's patch 3 cm higher than the right's; the left foot touches down
    first, at the free-fall time of its gap, within one step (mu of each patch is its own parameter)."""
    q0 = start_values("cassie")
    q0["q0_z"] += 0.03 + 0.02
    ys = q0["q0_y"]
    params = {"terrain_kind": 3, "n_patches": 2, "patch_0_y_min": ys, "patch_0_z_0": 0.03, "patch_0_mu": 0.3,
              "patch_1_mu": 0.9, **q0}
    left = ["left_toe", "left_heel"]
    d = lowest_gap("cassie", q0, left, 0.03)
    t, first = first_touchdown("cassie", params, left + ["right_toe", "right_heel"], 200)
    assert first.startswith("left")
    assert t - H < math.sqrt(2.0 * d / G) <= t + 1e-12


@pytest.mark.parametrize("params, expected", [
    ({"terrain_kind": 3, "n_patches": 2, "patch_1_x_min": 1.0, "patch_1_x_max": 0.5}, "patch_1: expected x_min < x_max"),
    ({"terrain_kind": 3, "n_patches": 1, "patch_0_mu": -0.1}, "'patch_0_mu' = -0.1"),  # below the declared min
])
def test_bad_patch_parameters_are_refused_with_the_patch_named(params, expected):
    decl, path = build.load_declaration("plant_rabbit"), build.ensure_built("plant_rabbit")
    s = harness.FmpySession(path, decl, instance_name="bad")
    try:
        with pytest.raises(FMURunError):
            s.start(params)
        assert any(expected in m[2] for m in s.messages), s.messages[-3:]
    finally:
        s.close()
