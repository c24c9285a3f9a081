"""Verification of the RABBIT HZD gait library and controllers (thesis Appendix A).

The gaits are stored in ``models/gaits/*.json`` (made once by ``python -m models.hzd``); these checks
re-verify them with the symbolic model, never re-optimise.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .registry import check

N_LIBRARY = 14      # 0 cm x 2 speeds + (5, 7.5, 10 cm) x (ascent, descent) x 2 speeds


@lru_cache(maxsize=1)
def _library():
    from models.hzd import load_library, library_specs

    lib = load_library()
    missing = sorted({s.name for s in library_specs()} - set(lib))
    if missing:
        raise RuntimeError(f"gait library incomplete; missing {missing} (run python -m models.hzd)")
    return lib


@lru_cache(maxsize=1)
def _poincare():
    """Full-order Poincare analysis of every gait under IO-L (pinned model, phase-domain cvodes)."""
    from controllers.rabbit_iol import pinned_poincare

    return {name: pinned_poincare(g) for name, g in _library().items()}


@check("rabbit.gait.periodic", tolerance=1e-8, unit="rad")
def gait_periodic():
    """Every stored gait is a fixed point of the full closed-loop Poincare map: the pinned 5-DoF model under
    IO-L (A.10)-(A.11) integrated by cvodes (tolerance 1e-12) in the phase from s = 0 to the touchdown s = 1,
    then impact (A.3) and relabelling (A.4); max |P(x*) - x*| over the 10 states (rad, rad/s) and 14 gaits."""
    details = {name: res for name, (res, _) in _poincare().items()}
    if len(details) != N_LIBRARY:
        raise RuntimeError(f"expected {N_LIBRARY} gaits, found {len(details)}")
    return max(details.values()), details


@check("rabbit.gait.hybrid_invariance", tolerance=1e-10, unit="rad")
def gait_hybrid_invariance():
    """The zero-dynamics surface maps into itself under impact and reset: for the pre-impact surface state of
    each gait, max |y|, |dy/sdot| of (A.5) after (A.3)-(A.4)."""
    from models.hzd import ZeroDynamics

    details = {name: ZeroDynamics(g).invariance_residual() for name, g in _library().items()}
    return max(details.values()), details


@check("rabbit.gait.poincare_eigenvalues", tolerance=0.99, unit="-")
def gait_poincare_eigenvalues():
    """Largest modulus of the 9 eigenvalues of the full-order IO-L Poincare map (central differences),
    over all gaits; below 1 means every gait is exponentially stable.  Details: per gait, the restricted
    (zero-dynamics) eigenvalue delta^2 A and the largest full-order modulus."""
    details, worst = {}, 0.0
    for name, g in _library().items():
        _, ev = _poincare()[name]
        details[name] = {"restricted": g.eigenvalue, "full_max_modulus": float(np.abs(ev[0]))}
        worst = max(worst, float(np.abs(ev[0])))
    return worst, details


# Tolerance: central differences (eps = 1e-6) of a map integrated to ~1e-10 carry ~1e-10/1e-6 = 1e-4 noise.
@check("rabbit.gait.restricted_eigenvalue_matches_full", tolerance=1e-4, unit="-")
def gait_restricted_eigenvalue_matches_full():
    """HZD theory: with high-gain output feedback the dominant eigenvalue of the full Poincare map is the
    eigenvalue delta^2 A of the restricted (zero-dynamics) map.  Max |difference| over the gaits."""
    details = {name: abs(float(np.abs(ev[0])) - _library()[name].eigenvalue)
               for name, (_, ev) in _poincare().items()}
    return max(details.values()), details


# Tolerance: the NLP integrates the zero dynamics with 30 RK4 steps and Simpson's rule, whose error against
# cvodes is ~1e-5 m/s in speed; the touchdown height is exact (a kinematic equality constraint).
@check("rabbit.gait.speed_and_touchdown", tolerance=1e-4, unit="m/s")
def gait_speed_and_touchdown():
    """Re-integrated (cvodes) step time T = int ds / sdot on the periodic orbit, step length L and touchdown
    height from the kinematics: max over gaits of |L/T - v| (m/s) and |z_sw(1) - h| (m)."""
    import casadi as ca

    from models.hzd import ZeroDynamics, _surface, _zero_dynamics_terms

    details, worst = {}, 0.0
    for name, g in _library().items():
        zd = ZeroDynamics(g)
        s, xi, t = ca.SX.sym("s"), ca.SX.sym("xi"), ca.SX.sym("t")
        ph, dph, ddph = _surface(ca.DM(g.alpha), g.theta_begin, g.theta_end, s)
        a, b, *_ = _zero_dynamics_terms(zd.pinned, ph, dph, ddph)
        F = ca.integrator("T", "cvodes", {"x": ca.vertcat(xi, t), "t": s,
                                          "ode": ca.vertcat(-2 * (a * xi + b), 1 / ca.sqrt(xi))},
                          0.0, 1.0, {"abstol": 1e-12, "reltol": 1e-12})
        T = float(F(x0=[g.sdot_plus ** 2, 0.0])["xf"][1])
        p_sw = zd.pinned.swing_foot_position(g.configuration(1.0))
        e_v = abs(p_sw[0] / T - g.speed)
        e_z = abs(p_sw[1] - g.stair_height)
        details[name] = {"L": float(p_sw[0]), "T": T, "speed_error": e_v, "touchdown_error": e_z}
        worst = max(worst, e_v, e_z)
    return worst, details
