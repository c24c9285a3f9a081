"""Properties of the ALIP-MPC formulation and its C core (controllers/alip_mpc*.py, fmus/alip_mpc)."""
import numpy as np
import pytest

from fmus import alip_mpc_c
from controllers.alip_mpc import MpcInput, config_vector, load_config, preset_function
from controllers.alip_mpc_reference import AlipMpcReference
from models import alip
from models.errors import ParameterError, SlipBoundError


def _near_orbit(rng, p, N, noise=1.0, slope_deg=10.0):
    vx, vy = rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
    sigma = int(rng.choice([-1, 1]))
    t_in = rng.uniform(0, p.T_s)
    L_y, L_x = alip.desired_momenta(p, vx, vy)
    x = alip.transition(p, -(p.T_s - t_in)) @ alip.desired_state(p, sigma, L_y, L_x)
    x = x + noise * rng.normal(0, 1, 4) * np.array([0.03, 0.03, 3.0, 3.0])
    terr = np.column_stack([np.tan(np.radians(rng.uniform(-slope_deg, slope_deg, (N, 2)))), rng.uniform(0.5, 1, N)])
    return MpcInput(x=x, t_in_step=t_in, stance=sigma, v_x_des=vx, v_y_des=vy, terrain=terr)


def test_interior_extremum_of_the_com_path_is_beyond_zero():
    """x_c(t) = a e^{lt} + b e^{-lt}: an interior maximum is negative, an interior minimum positive, so bounds
    that bracket 0 hold on the whole step iff they hold at both ends (the reduction used by the C core)."""
    p = load_config("cassie").p
    rng = np.random.default_rng(1)
    ts = np.linspace(0.0, p.T_s, 3001)
    Phi = np.array([alip.transition(p, t) for t in ts])
    for _ in range(2000):
        x = rng.normal(0, 1, 4) * np.array([0.2, 0.2, 20.0, 20.0])
        path = Phi @ x
        for c in (0, 1):
            q = path[:, c]
            # tolerance: rounding of the closed-form transition, ~1e-15 of the values
            assert q.max() <= max(q[0], q[-1], 0.0) + 1e-13
            assert q.min() >= min(q[0], q[-1], 0.0) - 1e-13


@pytest.mark.parametrize("robot", ["cassie", "digit"])
def test_status0_solution_satisfies_the_bounds_on_a_dense_grid(robot):
    cfg = load_config(robot, N_s=4)
    ref = AlipMpcReference(cfg)
    p = cfg.p
    rng = np.random.default_rng(2)
    ts = np.linspace(0.0, p.T_s, 301)
    n_checked = 0
    for _ in range(15):
        inp = _near_orbit(rng, p, 4, noise=2.0)
        res, _ = alip_mpc_c.run(cfg, [inp])
        r = res[0]
        if r.status != 0:
            continue
        n_checked += 1
        _, meta = ref.build(inp, soft=False)
        x = meta["x0"]
        for j in range(4):
            xp = x + meta["B"][j] @ r.U[j]
            path = np.array([alip.transition(p, t) @ xp for t in ts])
            kx, ky, mu = meta["terrain"][j]
            lx, hx = alip.slip_bounds(mu, kx, p.z_H)
            ly, hy = alip.slip_bounds(mu, ky, p.z_H)
            lx, hx = max(lx, cfg.x_com_min), min(hx, cfg.x_com_max)
            assert np.all(path[:, 0] <= hx + 1e-9) and np.all(path[:, 0] >= lx - 1e-9)
            assert np.all(path[:, 1] <= hy + 1e-9) and np.all(path[:, 1] >= ly - 1e-9)
            s = -inp.stance * (-1) ** j
            assert cfg.u_y_min - 1e-9 <= s * r.U[j, 1] <= cfg.u_y_max + 1e-9
            x = path[-1]
    assert n_checked >= 8


@pytest.mark.parametrize("robot,N,policy", [("cassie", 4, 0), ("digit", 4, 0), ("cassie", 8, 0), ("digit", 4, 1)])
def test_c_core_matches_the_reference(robot, N, policy):
    """Sequences of solves (warm starts, slack subsets carried between calls) give the reference's answers."""
    cfg = load_config(robot, N_s=N, slack_policy=policy)
    ref = AlipMpcReference(cfg)
    rng = np.random.default_rng(3)
    inputs = [_near_orbit(rng, cfg.p, N, noise=3.0 if i % 3 == 0 else 1.0) for i in range(30)]
    res, _ = alip_mpc_c.run(cfg, inputs)
    statuses = set()
    for inp, rc in zip(inputs, res):
        rr = ref.solve(inp)
        statuses.add(rr.status)
        assert rc.status == rr.status
        # N_s = 8: the condensed Hessian's condition number is ~1e9, two correct solvers agree to ~1e-8 m
        assert np.max(np.abs(rc.U - rr.U)) <= 1e-7
        assert abs(rc.objective - rr.objective) <= 1e-8 * max(1.0, abs(rr.objective))
    assert {0, 1} <= statuses       # both the hard and the slack path are exercised


def test_warm_start_does_not_change_the_solution():
    cfg = load_config("digit", N_s=4)
    rng = np.random.default_rng(4)
    inputs = [_near_orbit(rng, cfg.p, 4, noise=2.0) for _ in range(40)]
    warm, _ = alip_mpc_c.run(cfg, inputs, warm_start=True)
    cold, _ = alip_mpc_c.run(cfg, inputs, warm_start=False)
    for a, b in zip(warm, cold):
        assert a.status == b.status
        np.testing.assert_allclose(a.U, b.U, rtol=0, atol=1e-10)  # same optimum, different rounding path


def test_literal_slack_policy_violates_binding_bounds_and_says_so():
    """With quadratic-only slack penalties (4.13) a binding bound is always exceeded by y/(2S): policy 1 (thesis-
    literal) reports status 1 there, policy 0 solves the hard problem and reports status 0 with no violation."""
    cfg0 = load_config("cassie", N_s=4)
    cfg1 = cfg0.with_(slack_policy=1)
    p = cfg0.p
    L_y, _ = alip.desired_momenta(p, 0.8, 0.0)                 # fast: the step-length bound binds
    x = alip.transition(p, -0.2) @ alip.desired_state(p, 1, L_y, 0.0)
    inp = MpcInput(x=x, t_in_step=p.T_s - 0.2, stance=1, v_x_des=0.0)
    r0 = alip_mpc_c.run(cfg0, [inp])[0][0]
    r1 = alip_mpc_c.run(cfg1, [inp])[0][0]
    assert r0.status == 0 and np.all(r0.slacks == 0.0)
    assert np.max(np.abs(r0.U[:, 0])) == pytest.approx(cfg0.u_x_max, abs=1e-12)
    assert r1.status == 1 and r1.slacks.max() > 1e-6
    assert np.max(np.abs(r1.U[:, 0])) > cfg0.u_x_max


def test_preset_function_carries_the_data_files():
    f = preset_function()
    for i, robot in enumerate(("cassie", "digit")):
        np.testing.assert_array_equal(np.array(f(i)).ravel(), config_vector(load_config(robot)))


def test_config_messages_name_the_parameter():
    with pytest.raises(ParameterError, match=r"N_s must be an integer in \[1, 8\], got 9"):
        load_config("cassie", N_s=9)
    with pytest.raises(ParameterError, match="form must be one of"):
        load_config("cassie", form="atlas")
    with pytest.raises(ParameterError, match="dt must divide T_s"):
        load_config("cassie", dt=0.007)


def test_slip_bound_must_contain_zero():
    cfg = load_config("cassie")
    ref = AlipMpcReference(cfg)
    inp = MpcInput(x=np.zeros(4), t_in_step=0.0, stance=1, terrain=np.tile([0.5, 0.0, 0.4], (4, 1)))
    with pytest.raises(SlipBoundError, match="terrain of horizon step 0"):
        ref.solve(inp)
    with pytest.raises(alip_mpc_c.CoreError, match="mu > \\|k\\|"):
        alip_mpc_c.run(cfg, [inp])


@pytest.mark.parametrize("robot,soft", [("cassie", False), ("digit", False), ("cassie", True)])
def test_endpoint_samples_give_the_sampled_solution(robot, soft):
    """The dt-sampled QP (3.14) (plus the post-impact sample) and its two-samples-per-step reduction have the same
    solution: the reduction is exact, not an approximation."""
    cfg = load_config(robot, N_s=4)
    ref = AlipMpcReference(cfg)
    rng = np.random.default_rng(5)
    n_active = 0
    for _ in range(15):
        inp = _near_orbit(rng, cfg.p, 4, noise=3.0)
        full, _ = ref.build(inp, soft=soft)
        ends, _ = ref.build(inp, soft=soft, endpoints_only=True)
        zf, okf, _, lam = ref.solve_qp(full)
        ze, oke, _, _ = ref.solve_qp(ends)
        assert okf == oke
        if okf:
            n_active += int(np.any(lam != 0))
            np.testing.assert_allclose(ze, zf, rtol=0, atol=1e-9)
    assert n_active >= 3   # the comparison must include solutions with active constraints


def _hard_infeasible(ref, inp) -> bool:
    """The hard problem of ``inp`` (the reference's endpoint problem) is infeasible: HiGHS's verdict on its rows."""
    from scipy.optimize import linprog

    qp, _ = ref.build(inp, soft=False, endpoints_only=True)
    up, lo = np.isfinite(qp.hi), np.isfinite(qp.lo)
    r = linprog(np.zeros(qp.A.shape[1]), A_ub=np.vstack([qp.A[up], -qp.A[lo]]),
                b_ub=np.concatenate([qp.hi[up], -qp.lo[lo]]), bounds=[(None, None)] * qp.A.shape[1], method="highs")
    return r.status == 2


def test_carried_over_infeasibility_proof_is_used_only_when_the_hard_problem_is_infeasible():
    """A warm call after a hard-infeasible one skips the hard solve when the last proof's rows still prove
    infeasibility on the new rows (Farkas, alip_mpc_core.c proof_holds). Every skipped call must have an infeasible
    hard problem (HiGHS on the reference's endpoint problem), including calls moved towards feasible states."""
    from cosim.verification.mpc_checks import slack_family_input

    cfg = load_config("cassie", N_s=4, impact_map="4.12")
    ref = AlipMpcReference(cfg.with_(dt=cfg.p.T_s))
    rng = np.random.default_rng(16)

    seq = []
    while len(seq) < 2 * 120:
        a = slack_family_input(rng, cfg.p, cfg.N_s)
        if not _hard_infeasible(ref, a):
            continue
        o = _near_orbit(rng, cfg.p, cfg.N_s)
        lam = rng.uniform(0.0, 0.1) if len(seq) % 4 else rng.uniform(0.0, 1.0)   # a little or far towards o
        b = MpcInput(x=(1 - lam) * a.x + lam * o.x, t_in_step=a.t_in_step, stance=a.stance, v_x_des=a.v_x_des,
                     v_y_des=a.v_y_des, k_x=a.k_x, k_y=a.k_y, mu=a.mu, terrain=a.terrain)
        seq += [a, b]
    res, _ = alip_mpc_c.run(cfg, seq, warm_start=True)
    skipped = [k for k in range(1, len(seq), 2) if res[k].qp_solves == 1 and res[k].slack_columns > 0]
    assert len(skipped) > 10                                # the proof is used
    assert all(_hard_infeasible(ref, seq[k]) for k in skipped)
    assert any(res[k].status == 0 for k in range(1, len(seq), 2))   # and feasible calls are among the tested


def test_carried_over_proof_with_fewer_active_rows_than_variables_is_used_only_when_infeasible():
    """In closed loop the hard problem's infeasibility proof often has fewer active rows than the variables they
    involve (the Fig. 3.5 friction-drop loop at N_s = 4: 4 rows in 8 variables); proof_holds then finds the Farkas
    weights by least squares. Every call of that loop that skips the hard solve must have an infeasible hard problem
    (HiGHS on the reference's endpoint problem), and the carried-over proof must be used in most of the loop's
    slack-problem calls (689 of 690; before the least-squares branch: none)."""
    from cosim.verification.mpc_checks import friction_drop_inputs

    cfg = load_config("cassie", N_s=4, impact_map="4.12")
    ref = AlipMpcReference(cfg.with_(dt=cfg.p.T_s))
    seq = friction_drop_inputs(4)
    res, _ = alip_mpc_c.run(cfg, seq, warm_start=True)

    slack_calls = [k for k in range(len(seq)) if res[k].slack_columns > 0]
    skipped = [k for k in slack_calls if res[k].qp_solves == 1]
    assert len(skipped) > 0.9 * len(slack_calls)
    assert all(_hard_infeasible(ref, seq[k]) for k in skipped)


@pytest.mark.parametrize("impact_map", ["3.12", "4.12"])
def test_cold_status_zero_exactly_when_the_hard_problem_is_feasible(impact_map):
    """Cold calls (no warm start) first solve the first horizon step's rows as a 2-variable QP, whose infeasibility
    proof replaces the hard solve (alip_mpc_core.c first_step_proof). On 200 cases around the slack boundary and
    near the orbit (Cassie, N_s = 4), status 0 must come exactly when the hard problem is feasible (HiGHS on the
    reference's endpoint problem, margin 1e-9 m either way); both branches (first step infeasible: 2 QPs; first step
    feasible, hard problem infeasible: 3 QPs) must occur."""
    from scipy.optimize import linprog

    from cosim.verification.mpc_checks import slack_family_input

    cfg = load_config("cassie", N_s=4, impact_map=impact_map)
    ref = AlipMpcReference(cfg.with_(dt=cfg.p.T_s))
    rng = np.random.default_rng(1616)

    def hard_lp(inp, margin):
        qp, _ = ref.build(inp, soft=False, endpoints_only=True)
        up, lo = np.isfinite(qp.hi), np.isfinite(qp.lo)
        r = linprog(np.zeros(qp.A.shape[1]), A_ub=np.vstack([qp.A[up], -qp.A[lo]]),
                    b_ub=np.concatenate([qp.hi[up], -qp.lo[lo]]) + margin, bounds=[(None, None)] * qp.A.shape[1],
                    method="highs")
        return r.status == 0                               # feasible

    inputs = [slack_family_input(rng, cfg.p, cfg.N_s) if k % 3 else _near_orbit(rng, cfg.p, cfg.N_s)
              for k in range(200)]
    res, _ = alip_mpc_c.run(cfg, inputs, warm_start=False)
    branches = set()
    for inp, r in zip(inputs, res):
        if r.status == 0:
            assert hard_lp(inp, 1e-9)
        else:
            assert not hard_lp(inp, -1e-9)
            branches.add(r.qp_solves)
    assert branches >= {2, 3}
