"""Properties of the RABBIT HZD gait library (models/hzd.py, models/gaits/*.json); never re-optimises."""
import json
import math

import numpy as np
import pytest

from models.hzd import (GAIT_DIR, Gait, GaitError, GaitOptimizer, RELABEL, ZeroDynamics, bezier, bezier_dds,
                        bezier_ds, library_specs, load_gait, load_library)
from models.rabbit_symbolic import RabbitModel


@pytest.fixture(scope="module")
def library():
    return load_library()


@pytest.fixture(scope="module")
def rabbit():
    return RabbitModel.from_toml()


def test_library_holds_the_14_thesis_gaits(library):
    specs = library_specs()
    assert len(specs) == 14
    assert sorted(library) == sorted(s.name for s in specs)
    heights = sorted({round(s.stair_height, 4) for s in specs})
    assert heights == [-0.1, -0.075, -0.05, 0.0, 0.05, 0.075, 0.1]
    assert sorted({s.speed for s in specs}) == [0.5, 0.75]


def test_bezier_derivatives_match_central_differences():
    rng = np.random.default_rng(3)
    alpha = rng.normal(size=(4, 6))
    h = 1e-5
    for s in (0.1, 0.5, 0.93):
        fd1 = (bezier(alpha, s + h) - bezier(alpha, s - h)) / (2 * h)
        fd2 = (bezier_ds(alpha, s + h) - bezier_ds(alpha, s - h)) / (2 * h)
        # central differences: truncation ~h^2 * 1e2, rounding ~1e-16/h
        np.testing.assert_allclose(bezier_ds(alpha, s), fd1, atol=1e-7)
        np.testing.assert_allclose(bezier_dds(alpha, s), fd2, atol=1e-6)
    # end points interpolate the first and last coefficients
    np.testing.assert_allclose(bezier(alpha, 0.0), alpha[:, 0], atol=1e-15)
    np.testing.assert_allclose(bezier(alpha, 1.0), alpha[:, -1], atol=1e-15)


def test_configuration_is_continuous_across_impact_relabelling(library):
    """Phi(0) = H Phi(1): the configuration part of hybrid invariance (A.4), exact by construction."""
    for g in library.values():
        q1, q0 = g.configuration(1.0), g.configuration(0.0)
        assert abs(q0[0] - q1[0]) < 1e-12, g.name                      # pitch unchanged by the reset
        np.testing.assert_allclose(q0[1:], RELABEL @ q1[1:], atol=1e-12)
        assert abs(g.phase(q0)) < 1e-12 and abs(g.phase(q1) - 1.0) < 1e-12


def test_phase_increases_monotonically_on_every_gait(library):
    for g in library.values():
        assert g.theta_end > g.theta_begin, g.name
        assert g.residuals["min_sdot"] > 0.5, g.name


def test_stored_gaits_satisfy_their_nlp_constraints(library, rabbit):
    """Rebuild the NLP of two gaits (one ascent, one descent) and evaluate it at the stored solution.

    The stored post-impact rate is the exact (cvodes) fixed point, the NLP uses RK4 with 30 steps: equality
    residuals of ~1e-5 are the discretisation error (not an optimisation failure); inequalities (N m, N, m) hold to 1e-3.
    """
    for name in ("ascent_h100p0mm_v075", "descent_h075p0mm_v050"):
        g = library[name]
        spec = [s for s in library_specs() if s.name == name][0]
        opt = GaitOptimizer(spec, rabbit)
        p = np.concatenate([g.alpha[:, 2:].ravel(order="F"), [g.configuration(1.0)[0]], [g.sdot_plus ** 2]])
        alpha = np.asarray(opt.info_fun(p)[0])
        np.testing.assert_allclose(alpha, g.alpha, atol=1e-12)   # alpha_0, alpha_1 are reproduced exactly
        ge, gi = opt.violation(p)
        assert ge < 1e-4 and gi < 1e-3, (name, ge, gi)


def test_restricted_poincare_map_is_affine_with_the_stored_eigenvalue(library):
    g = library["flat_v075"]
    zd = ZeroDynamics(g)
    xi = g.sdot_plus ** 2
    P = zd.poincare
    slope = (P(xi + 0.5) - P(xi - 0.5)) / 1.0
    assert abs(slope - g.eigenvalue) < 1e-9           # cvodes at 1e-13; the map is exactly affine in xi
    assert abs(P(xi) - xi) < 1e-9


def test_unknown_gait_name_lists_valid_names():
    with pytest.raises(GaitError, match=r"Invalid gait 'nope'. Valid names: \[.*flat_v050"):
        load_gait("nope")


def test_gait_file_missing_key_names_the_key(tmp_path):
    data = json.loads((GAIT_DIR / "flat_v050.json").read_text())
    del data["theta_end"]
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    with pytest.raises(GaitError, match="missing key 'theta_end'"):
        load_gait(f)


def test_gait_round_trips_through_json(library):
    g = library["descent_h050p0mm_v050"]
    h = Gait.from_json(json.loads(json.dumps(g.to_json())))
    np.testing.assert_array_equal(h.alpha, g.alpha)
    assert h.sdot_plus == g.sdot_plus and math.isclose(h.eigenvalue, g.eigenvalue, rel_tol=0, abs_tol=0)
