"""Contact modes and impacts decided over the whole touching set (plant/src/impact_map.cpp, modes.cpp; issue 18)."""
import numpy as np
import pytest

import plant
from cosim.verification.plant_contact_checks import (_impact_conditions, _torques_case, _touching_states,
                                                      enumerate_impact)
from cosim.verification.plant_pd_drop import classify_cop, cop_margin


@pytest.fixture(scope="module")
def digit():
    return plant.Plant("digit", terrain={"kind": "flat", "mu": 1.0})


def test_flat_foot_impact_leaves_out_no_point_that_would_penetrate(digit):
    # All eight sole corners struck with random loop-consistent speeds: every point ends with v_n^+ >= 0 and the
    # impulses are complementary (the old release/re-add loop left corners out moving down at -9e-8 m/s, which
    # were then disarmed and sank up to 6.9 cm into the ground).
    for q, u in _touching_states(digit, "digit", 4, seed=7):
        r = digit.impact_map(q, u, digit.contact_names)
        comp, cone, _ = _impact_conditions(digit, q, u, r, 1.0)
        assert comp < 1e-9 and cone < 1e-9


def test_sticking_impact_equals_enumeration_of_contact_sets():
    # RABBIT heel strike with the old stance foot down (mu = 10): the complementary contact set found by an
    # independent enumeration of all four sets gives the plant's u^+.
    p = plant.Plant("rabbit", terrain={"kind": "flat", "mu": 10.0})
    for q, u in _touching_states(p, "rabbit", 3, seed=11):
        r = p.impact_map(q, u, ["right_foot"], modes={"left_foot": "stick"})
        sols = enumerate_impact(p, q, u, planar=True)
        assert sols, "no complementary set"
        assert min(np.max(np.abs(s - r["u_plus"])) for s in sols) < 1e-9 * np.max(np.abs(u))


def test_released_points_separate_and_closed_points_do_not_pull(digit):
    # Random torques on the standing pose: after the plant's mode selection no closed point pulls and every released
    # touching point accelerates away from the ground (a_n >= 0): a point is released only if it separates.
    rng = np.random.default_rng(5)
    for _ in range(3):
        _torques_case(digit, "digit", rng)
        d = digit.core.dynamics()
        for m, lam, an in zip(digit.modes().values(), d["lambda_n"], d["a_n"]):
            if m == "free":
                assert an >= -1e-9 * 9.81
            else:
                assert lam >= -1e-9 * digit.total_mass * 9.81


def test_capture_holds_a_point_that_would_separate_slower_than_the_capture_speed():
    # Cassie landing with random speeds: a point that the impact leaves out separates at some speed s. The impact
    # map is homogeneous in u^- (plastic, e = 0), so the same state scaled to s = 5e-5 m/s (below the capture speed
    # 1e-4 m/s) gives a separation that is captured: the point is held with v_n^+ = 0; unscaled it separates.
    p = plant.Plant("cassie", terrain={"kind": "flat", "mu": 1.0})
    names = p.contact_names
    for q, u in _touching_states(p, "cassie", 10, seed=3):
        r = p.impact_map(q, u, names)
        vn = {c: (p.contact_jacobian(c, q) @ r["u_plus"])[2] for c in names}
        sep = [c for c, m in zip(names, r["impact_mode"]) if m == "free" and vn[c] > 1e-3]
        if sep:
            break
    else:
        pytest.fail("no separating point in 10 random landings")
    c = sep[0]
    assert not r["captured"]
    scaled = p.impact_map(q, u * (5e-5 / vn[c]), names)
    assert names.index(c) in scaled["captured"]
    assert abs((p.contact_jacobian(c, q) @ scaled["u_plus"])[2]) < 1e-12


def test_captured_sliding_points_get_no_impulse_outside_the_cone():
    # Cassie with both feet on the ground, sliding forward at 0.1 m/s, some points approaching at about 1e-4 m/s:
    # the points the impact leaves out separating slower than the capture speed are held, and their impulse stays
    # inside the friction cone, |P_t| <= mu max(P_n, 0) (a hold by a pulling impulse gets no friction). Held
    # sticking whatever the impulse, a sliding point was stopped by a tangential impulse about mu P_n can't give.
    p = plant.Plant("cassie", terrain={"kind": "flat", "mu": 1.0})
    iv = p.core.speed_names.index("vx")
    captured = 0
    for q, u in _touching_states(p, "cassie", 60, seed=5):
        Js = [p.contact_jacobian(c, q) for c in p.contact_names]
        u = u * 1e-4 / max(abs((J @ u)[2]) for J in Js)
        u[iv] += 0.1
        vn = [(J @ u)[2] for J in Js]
        hit = [c for c, v in zip(p.contact_names, vn) if v < 0]
        r = p.impact_map(q, u, hit, modes={c: "slip" for c, v in zip(p.contact_names, vn) if v >= 0})
        for i in r["captured"]:
            P = r["impulse"][i]
            assert np.hypot(P[0], P[1]) <= max(P[2], 0.0) + 1e-12
            assert abs((Js[i] @ r["u_plus"])[2]) < 1e-12
            captured += 1
    assert captured >= 5


def test_cop_classification_of_a_square_foot_and_a_line_foot():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert classify_cop(np.array([0.5, 0.5]), sq, 1.0) == "inside"
    assert classify_cop(np.array([1.0, 0.5]), sq, 1.0) == "edge"
    assert classify_cop(np.array([1.5, 0.5]), sq, 1.0) == "edge"
    assert cop_margin(np.array([0.5, 0.25]), sq) == pytest.approx(0.25)
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert classify_cop(np.array([0.5, 0.0]), line, 1.0) == "inside"
    assert classify_cop(np.array([1.0, 0.0]), line, 1.0) == "edge"


def test_frictionless_fallback_impulses_are_listed_and_never_reported_as_slips_on_the_cone():
    # (A.3) with Coulomb friction: a slipping impulse lies on the cone, |P_t| = mu P_n. When the active set finds no
    # such impulse for a pushing point (it entered slipping more than 4 times, or its slipping impulse pulled), the
    # impact map falls back to a frictionless impulse. 200 flat-footed Digit landings (seed 7, mu = 1; 8 of them
    # need the fallback): every impulse the map reports as a slip lies on the cone to 1e-9, every one it lists in
    # ``frictionless`` (impact mode "frictionless") has no tangential part and pushes, and the event log names it.
    p = plant.Plant("digit", terrain={"kind": "flat", "mu": 1.0})
    listed = 0
    for q, u in _touching_states(p, "digit", 200, seed=7):
        r = p.impact_map(q, u, p.contact_names)
        for i, mode in enumerate(r["impact_mode"]):
            Pn, Pt = r["impulse"][i][2], float(np.hypot(*r["impulse"][i][:2]))
            if i in r["frictionless"]:
                listed += 1
                assert mode == "frictionless" and Pn > 0 and Pt <= 1e-12 * Pn
            elif mode == "slip" and Pn > 0:
                assert abs(Pt - Pn) <= 1e-9 * Pn
    assert listed >= 1, "no landing of the set needs the fallback: the test no longer exercises it"
    q, u = _touching_states(p, "digit", 200, seed=7)[5]       # a landing that needs it at contact 6
    p.set_state(q, u)
    events = p.advance(2e-4)
    fallback = [e for e in events if e.kind == "frictionless_impact"]
    assert [e.contact for e in fallback] == [6]
    assert any(e.kind == "impact" and e.contact == 6 and "frictionless" in e.detail for e in events)


def test_pd_drop_rocking_bursts_end_without_zeno_events():
    # Cassie's 5 cm drop under the standing joint PD law rocks toe-heel in bursts of impacts microseconds apart. A
    # toe released with a separating acceleration that another point's mode change turned round a few ns later
    # reached its apex at the level it left at (gap 1.6e-10 m, 0.2021 s): it was forced into stick as a Zeno event,
    # pulling -8.8 N. The settle now judges it as a resting contact (plant/src/events.cpp).
    from cosim.verification.plant_pd_drop import pd_drop
    r = pd_drop("cassie", 0.3)
    assert r["impact_resets"] > 10  # the bursts are there
    assert r["zeno_events"] == 0
    assert r["deepest_penetration_m"] < 1e-9
    assert r["worst_relative_energy_change_at_impact"] <= 1e-9
