"""Checks of ``alip_mpc.fmu`` against the Python reference, the KKT conditions, the LQR, and in closed loop
with ``alip_model.fmu`` (issue 6; problem definition in controllers/alip_mpc.py, notes in docs/alip_mpc.md)."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from cosim.verification.registry import check

SEED = 20261213
N_CASES = 500
CONFIGS = [(robot, N) for robot in ("cassie", "digit") for N in (2, 4, 8)]


def random_input(rng, p, N, hard_states=False):
    """A state around the commanded periodic orbit, per-step terrain (slopes up to 15 deg, mu in [0.5, 1])."""
    from controllers.alip_mpc import MpcInput
    from models import alip

    vx, vy = rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
    sigma = int(rng.choice([-1, 1]))
    t_in = rng.uniform(0.0, p.T_s)
    L_y, L_x = alip.desired_momenta(p, vx, vy)
    scale = np.array([0.03, 0.03, 3.0, 3.0]) * (4.0 if hard_states else 1.0)
    x = alip.transition(p, -(p.T_s - t_in)) @ alip.desired_state(p, sigma, L_y, L_x) + rng.normal(0, 1, 4) * scale
    ang = np.radians(rng.uniform(-15.0, 15.0, size=(N + 1, 2)))
    mu = rng.uniform(0.5, 1.0, size=N + 1)
    terrain = np.column_stack([np.tan(ang[1:]), mu[1:]])
    return MpcInput(x=x, t_in_step=t_in, stance=sigma, v_x_des=vx, v_y_des=vy, k_x=float(np.tan(ang[0, 0])),
                    k_y=float(np.tan(ang[0, 1])), mu=float(mu[0]), terrain=terrain)


@lru_cache(maxsize=1)
def _sample():
    """500 random feasible cases (reference status 0 or 1) over both robots (their own forms and impact maps)
    and N_s = 2, 4, 8: the FMU's and the reference's results. Shared by the matching, KKT and status checks (computed once per process)."""
    from controllers.alip_mpc import load_config
    from fmus.alip_mpc_fmu import MpcFmu, fmu_params
    from controllers.alip_mpc_reference import AlipMpcReference

    rng = np.random.default_rng(SEED)
    out = []
    per = N_CASES // len(CONFIGS) + 1
    for robot, N in CONFIGS:
        cfg = load_config(robot, N_s=N)
        ref = AlipMpcReference(cfg)
        with MpcFmu(fmu_params(robot, N_s=N), N, instance_name=f"{robot}{N}") as fmu:
            n = 0
            while n < per and len(out) < N_CASES:
                inp = random_input(rng, cfg.p, N)
                rr = ref.solve(inp)
                if rr.status == 2:      # not a feasible case (the fallback is no optimum); draw again
                    continue
                out.append((cfg, ref, inp, fmu.solve(inp), rr))
                n += 1
    return out


@check("mpc.fmu_matches_reference", tolerance=1e-6, unit="m")
def fmu_matches_reference():
    """Over 500 random feasible states and terrains (N_s = 2, 4, 8, Cassie (3.16) and Digit (4.6)), the largest
    difference of the FMU's foot placements (whole horizon) from the reference's. The objective must agree to
    1e-8 relative: its relative error is mapped onto the same scale (1e-8 rel counts as 1e-6 m) and the value
    is the larger of the two."""
    worst_u, worst_obj, statuses, mismatch = 0.0, 0.0, [0, 0, 0], 0
    for cfg, ref, inp, rf, rr in _sample():
        statuses[rr.status] += 1
        if rf.status != rr.status:
            mismatch += 1
            continue
        worst_u = max(worst_u, float(np.max(np.abs(rf.U - rr.U))))
        worst_obj = max(worst_obj, abs(rf.objective - rr.objective) / max(abs(rr.objective), 1e-12))
    value = math.inf if mismatch else max(worst_u, worst_obj * 100.0)
    return value, {"cases": len(_sample()), "reference_status_counts": statuses, "status_mismatches": mismatch,
                   "max_foot_placement_difference_m": worst_u, "max_objective_rel_difference": worst_obj}


def _slack_free_z(qp, U, soft):
    """Decision vector of the reference QP for foot placements ``U``: each slack at its smallest feasible value
    (at an optimum a slack equals its group's worst violation, since it appears only there)."""
    nu = qp.n_u
    z = np.zeros(qp.A.shape[1])
    z[:nu] = np.ravel(U)
    if soft:
        g = qp.A[:, :nu] @ z[:nu]
        for c in range(nu, qp.A.shape[1]):
            need = 0.0
            for r in np.flatnonzero(qp.A[:, c]):
                if not np.any(qp.A[r, :nu]):
                    continue          # the slack-limit row
                if qp.A[r, c] < 0:    # g - lam <= hi
                    need = max(need, g[r] - qp.hi[r])
                else:                 # g + lam >= lo
                    need = max(need, qp.lo[r] - g[r])
            z[c] = need
    return z


def kkt_residuals(qp, z, act_tol=1e-9):
    """(primal violation in m, relative stationarity residual) of ``z`` for ``qp``; multipliers by NNLS over the
    rows active within ``act_tol`` (upper rows y >= 0, lower rows y <= 0)."""
    from scipy.optimize import nnls

    Az = qp.A @ z
    up = np.flatnonzero(np.isfinite(qp.hi) & (Az >= qp.hi - act_tol))
    lo = np.flatnonzero(np.isfinite(qp.lo) & (Az <= qp.lo + act_tol))
    r = qp.H @ z + qp.f
    scale = np.linalg.norm(qp.H @ z) + np.linalg.norm(qp.f)
    if up.size + lo.size:
        M = np.hstack([qp.A[up].T, -qp.A[lo].T])
        y, _ = nnls(M, -r, maxiter=50 * M.shape[1])
        res = np.linalg.norm(M @ y + r)
    else:
        res = np.linalg.norm(r)
    return qp.violation(z), float(res / scale)


@check("mpc.kkt_satisfied", tolerance=1e-8, unit="-", equations=("(3.16)", "(4.6)"))
def kkt_satisfied():
    """The FMU's solutions (status 0 and 1 of the 500 cases) checked in the reference's literal sampled QP:
    primal feasibility (m) and stationarity with sign-constrained multipliers on the active rows (relative to
    |Hz| + |f|); complementarity holds by construction. Value: the larger of the two."""
    worst_p, worst_s, n = 0.0, 0.0, 0
    for cfg, ref, inp, rf, rr in _sample():
        if rf.status == 2:
            continue
        soft = rf.status == 1 or cfg.slack_policy == 1
        qp, _ = ref.build(inp, soft=soft)
        z = _slack_free_z(qp, rf.U, soft)
        pv, st = kkt_residuals(qp, z)
        worst_p, worst_s, n = max(worst_p, pv), max(worst_s, st), n + 1
    return max(worst_p, worst_s), {"solutions": n, "max_primal_violation_m": worst_p,
                                    "max_stationarity_rel": worst_s}


@check("mpc.unconstrained_equals_lqr_fmu", tolerance=1e-8, unit="m")
def unconstrained_equals_lqr_fmu():
    """With no constraint active (FMU status 0 and zero active-set iterations), the FMU's first move for the
    Digit form (4.6) with the 1-step periodic DARE terminal cost (4.9)/(4.11) and (3.12) equals the infinite-
    horizon LQR move ``u_per - K e_0`` of the error system, for N_s = 1, 2, 4, 8 and both robots' constants:
    Bellman's principle, exact because (4.6)'s running cost is the DARE's stage cost. (With the N_s-periodic
    terminal cost the running and terminal costs are not consistent and the move differs; see details.)"""
    from controllers.alip_mpc import MpcInput, load_config
    from fmus.alip_mpc_fmu import MpcFmu, fmu_params
    from models import alip, dare

    rng = np.random.default_rng(SEED + 1)
    worst, n, skipped, lifted = 0.0, 0, 0, 0.0
    for robot in ("cassie", "digit"):
        cfg = load_config(robot, form="digit", terminal_period=1, impact_map="3.12")
        p = cfg.p
        A, B = alip.periodic_step_system(p, 1)
        K = dare.lqr_gain(dare.dare_control(A, B, cfg.Q, cfg.R), A, B, cfg.R)
        for N in (1, 2, 4, 8):
            for period, key in ((1, "lqr"), (0, "lifted")):
                with MpcFmu(fmu_params(robot, N_s=N, form=1, terminal_period=period, impact_map=0), N,
                            instance_name=f"lqr{robot}{N}{period}") as fmu:
                    for _ in range(15):
                        vx, vy = rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)
                        sigma = int(rng.choice([-1, 1]))
                        L_y, L_x = alip.desired_momenta(p, vx, vy)
                        e0 = rng.normal(0, 1, 4) * np.array([0.005, 0.005, 0.3, 0.3])
                        t_in = rng.uniform(0.0, p.T_s)
                        x = alip.transition(p, -(p.T_s - t_in)) @ (alip.desired_state(p, sigma, L_y, L_x) + e0)
                        r = fmu.solve(MpcInput(x=x, t_in_step=t_in, stance=sigma, v_x_des=vx, v_y_des=vy,
                                               terrain=np.tile([0.0, 0.0, 1.0], (8, 1))))
                        if r.status != 0 or r.iterations != 0:
                            skipped += 1
                            continue
                        u_lqr = alip.periodic_foot_placement(p, sigma, L_y, L_x) - K @ e0
                        d = float(np.max(np.abs(r.u - u_lqr)))
                        if key == "lqr":
                            worst, n = max(worst, d), n + 1
                        elif N > 1:
                            lifted = max(lifted, d)
    if n == 0:
        return math.inf, {"error": "no case without active constraints"}
    return worst, {"cases": n, "skipped_constraint_active": skipped,
                   "N_s_periodic_terminal_cost_max_difference_m": lifted}


@check("mpc.infeasible_reports_status", tolerance=0, unit="problems", equations=("(4.13)",))
def infeasible_reports_status():
    """States whose hard problem is infeasible (per the reference, DAQP) must give status 1 or 2 with finite
    outputs inside the outer foot-placement box, slacks that cover the actual violations (status 1), and
    status 2 only when the reference's slack problem is infeasible too. Conversely every status 0 answer of the
    500 random cases must satisfy all hard constraints (1e-9 m). Value: the number of violations of these rules."""
    from controllers.alip_mpc import MpcInput, load_config
    from fmus.alip_mpc_fmu import MpcFmu, fmu_params
    from controllers.alip_mpc_reference import AlipMpcReference
    from models import alip

    problems, examples, n_inf, counts = 0, [], 0, [0, 0, 0]
    for cfg, ref, inp, rf, rr in _sample():                  # honesty of status 0
        if rf.status == 0:
            qp, _ = ref.build(inp, soft=False)
            v = qp.violation(rf.U.ravel())
            if v > 1e-9:
                problems += 1
                examples.append({"status0_violation_m": v})
    rng = np.random.default_rng(SEED + 2)
    for robot, N in (("cassie", 4), ("digit", 4), ("cassie", 8), ("cassie", 2)):
        cfg = load_config(robot, N_s=N)
        ref = AlipMpcReference(cfg)
        p = cfg.p
        sm = cfg.slack_max
        box_x = (cfg.u_x_min - sm[3], cfg.u_x_max + sm[3])
        box_y = (cfg.u_y_min - sm[4], cfg.u_y_max + sm[4])
        with MpcFmu(fmu_params(robot, N_s=N), N, instance_name=f"inf{robot}{N}") as fmu:
            for i in range(40):
                # far too fast for the step-length bounds, or low friction on steep ground ahead
                inp = random_input(rng, p, N, hard_states=True)
                if i % 2:
                    v = rng.uniform(1.2, 3.0) * rng.choice([-1, 1])
                    L_y, _ = alip.desired_momenta(p, v, 0.0)
                    inp.x = inp.x + np.array([0.0, 0.0, 0.0, L_y])
                else:
                    k = np.tan(np.radians(rng.uniform(15.0, 20.0)))
                    inp.terrain = np.tile([k, -k, k + 0.05], (N, 1))
                qp, _ = ref.build(inp, soft=False)
                _, feasible, _, _ = ref.solve_qp(qp)
                if feasible:
                    continue
                n_inf += 1
                r = fmu.solve(inp)
                counts[r.status] += 1
                ok = r.status in (1, 2) and np.all(np.isfinite(r.U))
                ok &= bool(np.all((r.U[:, 0] >= box_x[0] - 1e-12) & (r.U[:, 0] <= box_x[1] + 1e-12)))
                side = np.array([-inp.stance * (-1) ** j for j in range(N)])
                sy = side * r.U[:, 1]
                ok &= bool(np.all((sy >= box_y[0] - 1e-12) & (sy <= box_y[1] + 1e-12)))
                if r.status == 1:
                    qs, _ = ref.build(inp, soft=True)
                    z = _slack_free_z(qs, r.U, True)
                    need = z[2 * N:].reshape(N, 5).max(axis=0)
                    ok &= bool(np.all(need <= r.slacks[0] + 1e-9))
                if r.status == 2:
                    qs, _ = ref.build(inp, soft=True)
                    ok &= not ref.solve_qp(qs)[1]
                if not ok:
                    problems += 1
                    if len(examples) < 5:
                        examples.append({"robot": robot, "N_s": N, "status": r.status, "u": r.u.tolist()})
    if n_inf < 20:
        return math.inf, {"error": f"only {n_inf} infeasible states generated"}
    return problems, {"infeasible_states": n_inf, "fmu_status_counts": counts, "examples": examples}


# ---- the slack problem (4.13) near its boundary -------------------------------------------------------

# The case of issue 16: a fresh Digit instance (impact map (4.12)), every parameter at its default, whose
# slack problem is feasible (slip_x slack 0.014 m, fp_x 0.019 m) but which the subset strategy reported as 2.
ISSUE16_CASE = dict(x=[0.021058773093214984, -0.12944119903874929, -3.518327519775295, 30.164870750141965],
                    t_in_step=0.23185356465707396, stance=1, v_x_des=0.40913445549515232,
                    v_y_des=0.17884887874191618, k_x=-0.17545684105728343, k_y=-0.05226891201184411,
                    mu=0.3113452510196868)
SLACK_FAMILY = 250          # hard-infeasible cases per robot and impact map
SLACK_MARGIN = 1e-6         # relative distance of tau* from 1 below which a case is not judged


def _issue16_input():
    from controllers.alip_mpc import MpcInput

    c = dict(ISSUE16_CASE)
    return MpcInput(x=np.array(c.pop("x")), terrain=np.tile([c["k_x"], c["k_y"], c["mu"]], (8, 1)), **c)


def slack_family_input(rng, p, N):
    """A state far from the commanded orbit on sloped, low-friction ground: most such hard problems are
    infeasible, and their slack problems lie on either side of the slack limits."""
    from controllers.alip_mpc import MpcInput
    from models import alip

    vx, vy = rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)
    sigma = int(rng.choice([-1, 1]))
    t_in = rng.uniform(0.0, p.T_s)
    L_y, L_x = alip.desired_momenta(p, vx, vy)
    x = (alip.transition(p, -(p.T_s - t_in)) @ alip.desired_state(p, sigma, L_y, L_x)
         + rng.normal(0, 1, 4) * np.array([0.15, 0.15, 15.0, 15.0]))
    k = np.tan(np.radians(rng.uniform(-15.0, 15.0, size=(N + 1, 2))))
    if rng.random() < 0.5:                                    # the current ground ahead, or per-step ground
        k[1:] = k[0]
    mu = np.max(np.abs(k), axis=1) + rng.uniform(0.03, 0.6, size=N + 1)
    terrain = np.column_stack([k[1:], mu[1:]])
    return MpcInput(x=x, t_in_step=t_in, stance=sigma, v_x_des=vx, v_y_des=vy, k_x=float(k[0, 0]),
                    k_y=float(k[0, 1]), mu=float(mu[0]), terrain=terrain)


def slack_scale(ref, inp):
    """``(tau*, qp)``: tau* = min over u of the largest ratio (constraint violation of a slack group) / (its limit
    slack_max) in the reference's slack problem (4.13) ``qp`` (endpoint samples; an LP, HiGHS). The slack problem
    is feasible iff tau* <= 1, the hard problem iff tau* = 0."""
    from scipy.optimize import linprog

    qp, _ = ref.build(inp, soft=True, endpoints_only=True)
    nu, N = qp.n_u, ref.cfg.N_s
    body = np.any(qp.A[:, :nu] != 0.0, axis=1)               # drop the slack-limit rows
    tau = qp.A[body, nu:] @ np.tile(ref.cfg.slack_max, N)    # +-slack_max of the row's own slack
    Au, hi, lo = qp.A[body, :nu], qp.hi[body], qp.lo[body]
    up, dn = np.isfinite(hi), np.isfinite(lo)
    A_ub = np.vstack([np.column_stack([Au[up], tau[up]]), -np.column_stack([Au[dn], tau[dn]])])
    b_ub = np.concatenate([hi[up], -lo[dn]])
    c = np.zeros(nu + 1)
    c[-1] = 1.0
    r = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * nu + [(0.0, None)], method="highs")
    if r.status != 0:
        raise RuntimeError(f"slack-scale LP failed: {r.message}")
    return float(r.x[-1]), qp


@check("mpc.slack_problem_never_reported_failed", tolerance=0, unit="cases")
def slack_problem_never_reported_failed():
    """Status 2 exactly when the slack problem (4.13) of (3.16)/(4.6) is infeasible. The issue-16 case (fresh
    Digit instance, (4.12)) and, per robot and impact map ((3.12), (4.12)), 250 random hard-infeasible cases
    with tau* in (0, 2] (``slack_scale``: an LP on the reference's independently built slack problem decides
    feasibility, with a margin of 1e-6 relative), each solved by alip_mpc.fmu cold (warm_start = 0) and warm
    (one instance, warm-started from the previous, unrelated case). Counted as wrong: status 2 while
    tau* < 1 - 1e-6; status 0 or 1 while tau* > 1 + 1e-6; status 0 while tau* > 0 (hard infeasible); a status-1
    answer that violates its slack problem (reference rows, slack limits + 1e-9 m); and the issue case not
    matching the reference's slack optimum (DAQP, u = (0.26863, -0.26297)) within 1e-8 m over the horizon.
    Value: the number of wrong cases."""
    from controllers.alip_mpc import load_config
    from fmus.alip_mpc_fmu import MpcFmu, fmu_params
    from controllers.alip_mpc_reference import AlipMpcReference

    rng = np.random.default_rng(SEED + 16)
    wrong, examples, details = 0, [], {}

    def judge(label, N, qs, tau, r):
        nonlocal wrong
        bad = None
        if r.status == 2 and tau < 1.0 - SLACK_MARGIN:
            bad = "status 2 with a feasible slack problem"
        elif r.status != 2 and tau > 1.0 + SLACK_MARGIN:
            bad = f"status {r.status} with an infeasible slack problem"
        elif r.status == 0 and tau > SLACK_MARGIN:
            bad = "status 0 with an infeasible hard problem"
        elif r.status == 1:
            z = _slack_free_z(qs, r.U, True)
            if np.any(z[2 * N:] > np.tile(cfg.slack_max, N) + 1e-9):
                bad = "status 1 answer beyond the slack limits"
        if bad:
            wrong += 1
            if len(examples) < 8:
                examples.append({"case": label, "problem": bad, "tau_star": tau, "status": r.status,
                                 "u": r.u.tolist()})

    # the issue's case, on a fresh instance with every parameter at its default
    cfg = load_config("digit")
    ref = AlipMpcReference(cfg)
    inp = _issue16_input()
    tau, qs = slack_scale(ref, inp)
    with MpcFmu({"robot": 1}, 4, instance_name="issue16") as fmu:
        r = fmu.solve(inp)
    judge("issue16", cfg.N_s, qs, tau, r)
    rr = ref.solve(inp)                                      # DAQP on the full slack problem
    d = float(np.max(np.abs(r.U - rr.U)))
    if rr.status != 1 or d > 1e-8:
        wrong += 1
    details["issue16"] = {"tau_star": tau, "status": r.status, "u": r.u.tolist(), "reference_status": rr.status,
                          "horizon_difference_from_reference_m": d}

    for robot in ("cassie", "digit"):
        for impact in (0, 1):
            cfg = load_config(robot, impact_map=("3.12", "4.12")[impact])
            ref = AlipMpcReference(cfg.with_(dt=cfg.p.T_s))  # one sample per step: same endpoint problem, faster
            cases = []
            while len(cases) < SLACK_FAMILY:
                inp = slack_family_input(rng, cfg.p, cfg.N_s)
                tau, qs = slack_scale(ref, inp)
                if 0.0 < tau <= 2.0:
                    cases.append((inp, tau, qs))
            counts = {}
            for warm in (0, 1):
                params = fmu_params(robot, impact_map=impact, warm_start=warm)
                with MpcFmu(params, cfg.N_s, instance_name=f"slack{robot}{impact}{warm}") as fmu:
                    for i, (inp, tau, qs) in enumerate(cases):
                        r = fmu.solve(inp)
                        counts[r.status] = counts.get(r.status, 0) + 1
                        judge(f"{robot} impact {('3.12', '4.12')[impact]} warm {warm} #{i}", cfg.N_s, qs, tau, r)
            taus = np.array([t for _, t, _ in cases])
            details[f"{robot}_{('3.12', '4.12')[impact]}"] = {
                "cases": len(cases), "slack_feasible": int(np.sum(taus < 1.0 - SLACK_MARGIN)),
                "slack_infeasible": int(np.sum(taus > 1.0 + SLACK_MARGIN)),
                "fmu_status_counts_warm_and_cold": {str(k): v for k, v in sorted(counts.items())}}
    details["examples"] = examples
    return wrong, details


# ---- closed loop with alip_model.fmu -------------------------------------------------------------------

FEAS_STEPS = 1000
FEAS_SEGMENT = 100     # steps per terrain segment


def feasibility_terrain():
    """Terrain segments of 100 steps: flat, inclines/declines and lateral slopes up to 22 degrees, mu = 0.8."""
    deg = [(0, 0), (5, 0), (0, 11), (22, 0), (-22, 0), (0, 13), (0, -22), (6, 0), (15, 15), (0, 0)]
    table = [(math.tan(math.radians(a)), math.tan(math.radians(b)), 0.8) for a, b in deg]

    def terrain(k, t):
        return table[min(k // FEAS_SEGMENT, len(table) - 1)]
    return terrain, deg


def feasibility_command(T_s):
    """Velocity command changing every 25 steps (seeded): v_x in [-0.6, 0.6], v_y in [-0.3, 0.3] m/s."""
    rng = np.random.default_rng(SEED + 3)
    cmds = np.column_stack([rng.uniform(-0.6, 0.6, 64), rng.uniform(-0.3, 0.3, 64)])

    def command(t):
        return tuple(cmds[int(t / (25 * T_s)) % len(cmds)])
    return command


@check("mpc.closed_loop_recursive_feasibility", tolerance=0, unit="solves", equations=("Sect. 3.3.3",))
def closed_loop_recursive_feasibility():
    """alip_mpc.fmu driving alip_model.fmu (impact (4.12)) for 1000 steps over flat ground and slopes up to 22
    degrees (incline, decline, lateral, combined) with a velocity command that changes every 25 steps: Cassie
    (form (3.16), N_s = 4, 100 Hz) and Digit (form (4.6), (4.12), N_s = 4, 50 Hz). Value: MPC solves that were
    infeasible (status 2); details: slack solves (status 1) and the worst realised violation of the bounds."""
    from cosim.verification.alip_mpc_sim import bound_violations, run_closed_loop
    from models.alip import load_alip_params

    terrain, deg = feasibility_terrain()
    value, details = 0, {"steps_per_robot": FEAS_STEPS, "terrain_segments_deg": deg}
    for robot, dt, params in (("cassie", 0.01, {"impact_map": 1}), ("digit", 0.02, {})):
        p = load_alip_params(robot)
        log = run_closed_loop(robot, 4, FEAS_STEPS, terrain, feasibility_command(p.T_s), dt=dt,
                              mpc_params=params, plant_impact=1)
        st = np.bincount(np.asarray(log.status), minlength=3)
        viol = bound_violations(log, robot, terrain, 0.0)
        value += int(st[2])
        details[robot] = {"solves": int(st.sum()), "status_counts": st.tolist(),
                          "solves_with_active_constraints": int(np.count_nonzero(np.asarray(log.iterations))),
                          "max_iterations": int(max(log.iterations)), "worst_slip_violation_m": viol["slip"],
                          "worst_mech_violation_m": viol["mech"]}
    return value, details


T_ANNOUNCE = 10.1      # s, Fig. 3.5
MU_LOW = 0.2


def _friction_drop_log(N_s: int, n_steps: int, v_x: float, slope_deg: float):
    from cosim.verification.alip_mpc_sim import run_closed_loop
    from models.alip import load_alip_params

    p = load_alip_params("cassie")
    k = math.tan(math.radians(slope_deg))
    k_a = int(T_ANNOUNCE // p.T_s)

    def terrain(step, t):
        return (k, 0.0, MU_LOW if (t >= T_ANNOUNCE and step >= k_a + N_s) else 1.0)

    log = run_closed_loop("cassie", N_s, n_steps, terrain, lambda t: (v_x, 0.0), dt=0.01,
                          mpc_params={"impact_map": 1}, plant_impact=1)
    return log, terrain, k_a


def friction_drop_inputs(N_s: int, n_steps: int = 60) -> list:
    """The MPC inputs of every solve of the friction-drop closed loop (replayed by the solve-time benchmark)."""
    return _friction_drop_log(N_s, n_steps, 0.7, -5.0)[0].inputs


def friction_drop(N_s: int, n_steps: int = 60, v_x: float = 0.7, slope_deg: float = -5.0) -> dict:
    """Cassie walking forward at ``v_x`` down a ``slope_deg`` incline (mu = 1); at t = 10.1 s the controller
    learns that mu drops to 0.2 from the step at the end of its horizon on (step index k_a + N_s, k_a the step
    in progress at 10.1 s), which is also where the plant's ground changes."""
    from cosim.verification.alip_mpc_sim import bound_violations

    log, terrain, k_a = _friction_drop_log(N_s, n_steps, v_x, slope_deg)
    v = bound_violations(log, "cassie", terrain, math.inf, steps=set(range(k_a + N_s, n_steps + 1)))
    first = min(log.steps[k_a + N_s]["x"])
    return {"worst_slip_violation_m": v["slip"], "at_step": v["slip_step"], "drop_step": k_a + N_s,
            "x_c_min_first_low_mu_step_m": first, "status_counts": np.bincount(log.status, minlength=3).tolist()}


@check("mpc.friction_drop_horizon", tolerance=0.5, unit="-", equations=("(3.20)",))
def friction_drop_horizon():
    """Thesis Fig. 3.5 on the reduced model: the worst closed-loop slip-bound violation on the low-friction
    ground with N_s = 8, divided by the one with N_s = 2 (both reported). Passing needs the 8-step horizon to
    at least halve the 2-step violation (and the 2-step one to be non-zero, else the scenario tests nothing)."""
    r2, r8 = friction_drop(2), friction_drop(8)
    v2, v8 = r2["worst_slip_violation_m"], r8["worst_slip_violation_m"]
    ratio = v8 / v2 if v2 > 0 else math.inf
    return ratio, {"N_s=2": r2, "N_s=8": r8, "violation_N2_m": v2, "violation_N8_m": v8}
