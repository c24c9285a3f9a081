"""Verification of the reduced-order ALIP models, DARE terminal costs and swing references (Chapter 3, Sect. 4.3)."""
from __future__ import annotations

import numpy as np

from models import alip, dare, swing
from models.alip import AlipParams, load_alip_params

from .registry import check

# Both robots of the thesis; every check sweeps them.
ROBOTS = ("cassie", "digit")


def _params():
    return [load_alip_params(r) for r in ROBOTS]


def _rng(seed: int = 7):
    return np.random.default_rng(seed)


def _random_state(rng, p: AlipParams) -> np.ndarray:
    k = p.m * p.z_H * p.ell  # momentum scale per metre
    return np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2),
                     k * rng.uniform(-0.3, 0.3), k * rng.uniform(-0.3, 0.3)])


@check("alip.transition_closed_form_vs_cvodes", tolerance=1e-10, unit="m")
def transition_closed_form_vs_cvodes():
    """Closed-form exp(A t) of (3.10) against CasADi's CVODES integration at tight tolerances.

    The error is measured in the scaled state (x_c, y_c, L_x/(m z_H l), L_y/(m z_H l)), i.e. in metres of
    CoM position and metres of CoM-position-equivalent momentum, max abs over 40 random states and times <= 1 s.
    """
    import casadi as ca

    rng = _rng(1)
    worst = 0.0
    for p in _params():
        x = ca.SX.sym("x", 4)
        ode = {"x": x, "ode": ca.DM(alip.alip_A(p)) @ x}
        scale = np.array([1.0, 1.0, p.m * p.z_H * p.ell, p.m * p.z_H * p.ell])
        for _ in range(20):
            x0 = _random_state(rng, p)
            t = rng.uniform(0.05, 1.0)
            F = ca.integrator("F", "cvodes", ode, 0.0, t, {"abstol": 1e-15, "reltol": 1e-14,
                                                            "max_num_steps": 200000})
            x_num = np.array(F(x0=x0)["xf"]).ravel()
            x_cf = alip.flow(p, x0, t)
            worst = max(worst, float(np.max(np.abs((x_num - x_cf) / scale))))
    return worst


@check("alip.periodic_orbit_fixed_point", tolerance=1e-12, unit="rel")
def periodic_orbit_fixed_point():
    """(3.21) with its periodic footsteps is a fixed point of the 2-step map (4.10): both stances, several
    speeds, step widths and lateral offsets. Relative error of x_{k+2} against x_k."""
    worst = 0.0
    for p0 in _params():
        for W in (0.0, 0.2, p0.W, 0.4):
            p = AlipParams(p0.m, p0.z_H, p0.T_s, W, p0.g)
            A2, B2 = alip.periodic_step_system(p, 2)
            for vx in (-0.5, 0.0, 0.3, 1.0, 1.5):
                for vy in (-0.5, 0.0, 0.3):
                    Ly, Lxo = alip.desired_momenta(p, vx, vy)
                    for sigma in (1, -1):
                        xa = alip.desired_state(p, sigma, Ly, Lxo)
                        u = np.concatenate([alip.periodic_foot_placement(p, sigma, Ly, Lxo),
                                            alip.periodic_foot_placement(p, -sigma, Ly, Lxo)])
                        x2 = A2 @ xa + B2 @ u
                        # one step lands on the other stance's desired state as well
                        x1 = alip.flow(p, alip.apply_impact(xa, u[:2], alip.impact_B_312()), p.T_s)
                        xb = alip.desired_state(p, -sigma, Ly, Lxo)
                        scale = np.linalg.norm(xa) + 1.0
                        worst = max(worst, np.linalg.norm(x2 - xa) / scale, np.linalg.norm(x1 - xb) / scale)
    return float(worst)


@check("alip.desired_state_printed_offset_is_not_periodic", tolerance=1e-3, unit="m", compare=">=")
def printed_offset_not_periodic():
    """(3.21) as printed (y_c = -sigma W / 2 whatever the L_x offset) is not a 2-step fixed point for a
    non-zero offset: the momentum rows fix the footstep, and the lateral CoM then misses its target by
    tanh(l T_s / 2) |L_x offset| / (m z_H l). Cassie at v_y = 0.3 m/s; the defect must be clearly non-zero,
    which is why :func:`models.alip.desired_state` uses the exact form."""
    p = load_alip_params("cassie")
    Ly, Lxo = alip.desired_momenta(p, 0.3, 0.3)
    xa = alip.desired_state(p, 1, Ly, Lxo, printed=True)
    xb = alip.desired_state(p, -1, Ly, Lxo, printed=True)
    post = alip.transition(p, -p.T_s) @ xb      # the post-impact state that would reach xb
    u = xa[:2] - post[:2]                       # footstep matching the positions of that state
    reached = alip.flow(p, alip.apply_impact(xa, u, alip.impact_B_312()), p.T_s)
    momentum_mismatch = abs(post[2] - xa[2]) / (p.m * p.z_H * p.ell)
    return float(max(momentum_mismatch, np.max(np.abs(reached - xb)[:2])))


@check("alip.slip_bound_vs_force_ratio", tolerance=1e-12, unit="-", equations=("(3.20)",))
def slip_bound_vs_force_ratio():
    """At each exact bound the friction ratio of the explicit force derivation (3.17)-(3.19) equals mu (upper:
    +mu, lower: -mu); grid of positive and negative slopes and mu. Max abs deviation |ratio -+ mu|."""
    worst = 0.0
    for z_H in (0.8, 0.95):
        for mu in (0.2, 0.4, 0.6, 0.8, 1.0):
            for deg in np.linspace(-10.0, 10.0, 9):
                k = float(np.tan(np.radians(deg)))
                if mu <= abs(k):
                    continue
                lo, hi = alip.slip_bounds(mu, k, z_H)
                worst = max(worst, abs(alip.friction_ratio(hi, k, z_H) - mu),
                            abs(alip.friction_ratio(lo, k, z_H) + mu))
                # strictly inside: ratio below mu in magnitude
                mid = 0.5 * (lo + hi)
                if abs(alip.friction_ratio(mid, k, z_H)) >= mu:
                    return float("inf")
    return float(worst)


@check("alip.one_step_deadbeat", tolerance=1e-12, unit="rel",
       equations=("(3.10)", "(3.11)", "(3.12)", "(3.21)", "Sect. 3.3"))
def one_step_deadbeat():
    """The ALIP-1step foot placement [8] gives the desired angular momenta at the end of the next step."""
    rng = _rng(3)
    worst = 0.0
    for p in _params():
        for _ in range(50):
            x = _random_state(rng, p)
            t_rem = rng.uniform(0.0, p.T_s)
            sigma = int(rng.choice([1, -1]))
            vx, vy = rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)
            u = alip.one_step_foot_placement(p, x, t_rem, sigma, vx, vy)
            xm = alip.predict_end_of_step(p, x, t_rem)
            x_next = alip.flow(p, alip.apply_impact(xm, u, alip.impact_B_312()), p.T_s)
            Ly, Lxo = alip.desired_momenta(p, vx, vy)
            target = alip.desired_state(p, -sigma, Ly, Lxo)
            scale = p.m * p.z_H * p.ell
            worst = max(worst, abs(x_next[3] - target[3]) / scale, abs(x_next[2] - target[2]) / scale)
    return float(worst)


def _riccati_residual(n_steps: int) -> float:
    worst = 0.0
    for robot in ROBOTS:
        p = load_alip_params(robot)
        for Q, R in _weights():
            P = dare.periodic_terminal_cost(p, n_steps, Q, R)
            A_ip, B_ip = alip.periodic_step_system(p, n_steps)
            worst = max(worst, dare.riccati_residual(P, A_ip, B_ip, Q, np.kron(np.eye(n_steps), R)))
    return worst


def _weights():
    """Cost weights: Table 4.2 (Digit) and identity weights with a small input penalty."""
    yield np.diag([1.0, 1.0, 10.0, 10.0]), np.diag([1.0, 1e5])
    yield np.eye(4), 1e-2 * np.eye(2)


@check("dare.riccati_residual_1step", tolerance=1e-10, unit="rel")
def riccati_residual_1step():
    """Relative residual of (4.11) for the 1-step periodic system (4.9)."""
    return _riccati_residual(1)


@check("dare.riccati_residual_2step", tolerance=1e-10, unit="rel")
def riccati_residual_2step():
    """Relative residual of (4.11) for the 2-step periodic system (4.10)."""
    return _riccati_residual(2)


@check("dare.riccati_residual_4step", tolerance=1e-10, unit="rel")
def riccati_residual_4step():
    """Relative residual of (4.11) for the 4-step periodic system."""
    return _riccati_residual(4)


@check("dare.control_vs_independent", tolerance=1e-9, unit="rel", equations=("(4.9)", "(4.10)", "(4.11)"))
def control_vs_independent():
    """python-control's DARE against the independent structured doubling solution, N = 1, 2, 4."""
    worst = 0.0
    for robot in ROBOTS:
        p = load_alip_params(robot)
        for Q, R in _weights():
            for n in (1, 2, 4):
                P1 = dare.periodic_terminal_cost(p, n, Q, R, method="control")
                P2 = dare.periodic_terminal_cost(p, n, Q, R, method="doubling")
                worst = max(worst, np.linalg.norm(P1 - P2) / np.linalg.norm(P1))
    return float(worst)


@check("mpc.unconstrained_equals_lqr", tolerance=1e-9, unit="rel", equations=("(4.9)", "(4.11)", "Sect. 3.3.3"))
def unconstrained_equals_lqr():
    """Finite-horizon unconstrained MPC with the DARE terminal cost returns the infinite-horizon LQR first
    move for horizons 1..8 (Bellman's principle; the thesis's recursive-feasibility argument)."""
    rng = _rng(5)
    worst = 0.0
    for robot in ROBOTS:
        p = load_alip_params(robot)
        A, B = alip.periodic_step_system(p, 1)
        for Q, R in _weights():
            P = dare.dare_control(A, B, Q, R)
            K = dare.lqr_gain(P, A, B, R)
            for N in range(1, 9):
                for _ in range(3):
                    e0 = _random_state(rng, p)
                    u_mpc = dare.unconstrained_mpc_first_move(A, B, Q, R, P, N, e0)
                    u_lqr = -K @ e0
                    worst = max(worst, np.linalg.norm(u_mpc - u_lqr) / max(np.linalg.norm(u_lqr), 1e-3))
    return float(worst)


@check("swing.boundary_values", tolerance=1e-12, unit="m")
def swing_boundary_values():
    """(3.23): z(0) = z0, z(s_cl) = D + z_cl, z(1) = D, x and y start at p0 and end at u."""
    rng = _rng(11)
    worst = 0.0
    for _ in range(200):
        p0 = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 0.5), rng.uniform(-0.05, 0.05)])
        u = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 0.5)])
        kx, ky = np.tan(np.radians(rng.uniform(-20, 20, size=2)))
        z_cl, s_cl = rng.uniform(0.02, 0.15), rng.uniform(0.2, 0.8)
        D = kx * u[0] + ky * u[1]
        ref = swing.swing_reference(np.array([0.0, s_cl, 1.0]), p0, u, kx, ky, z_cl, s_cl)
        errs = [ref[0] - p0, ref[1, 2] - (D + z_cl), ref[2, :2] - u, ref[2, 2] - D]
        worst = max(worst, max(float(np.max(np.abs(e))) for e in errs))
    return worst
