"""Digit's toe map (models/toe_linkage.py): desired toe pitch and roll -> the two toe motor positions through the
toe rods, from the robot file's closed-chain kinematics (thesis Sect. 4.4), and the quadratic regression of
Sect. 4.4 checked against it."""
import casadi as ca
import numpy as np
import pytest

from controllers.walking import load_walking_config
from models.mjcf import quat_to_matrix
from models.toe_linkage import ToeLinkage, ToeLinkageError

LEGS = ("left", "right")


@pytest.fixture(scope="module")
def linkage():
    return ToeLinkage("digit")


@pytest.fixture(scope="module")
def data():
    return load_walking_config("digit")


@pytest.fixture(scope="module")
def fits(linkage, data):
    """The quadratic regression of each leg on the walking box (Sect. 4.4)."""
    return {leg: linkage.fit_quadratic(leg, data.toe_pitch_range, data.toe_roll_range, data.toe_fit_points)
            for leg in LEGS}


def walking_grid(d, n=7):
    P, R = np.meshgrid(np.linspace(*d.toe_pitch_range, n), np.linspace(*d.toe_roll_range, n))
    return list(zip(P.ravel(), R.ravel()))


def toe_loop_rows(k, leg):
    """Indices of the six residual rows of the leg's two toe loops in Kinematics.loop_residuals()."""
    rows, i = [], 0
    for lp in k.data.loops:
        n = 3 if lp.kind == "point" else 1
        if lp.name in (f"{leg}-toe-a-rod", f"{leg}-toe-b-rod"):
            rows += list(range(i, i + n))
        i += n
    return rows


def test_motor_map_and_its_inverse_agree(linkage, data):
    """toe_angles(motors(p, r)) = (p, r) over the walking box, both legs (Newton to |g| < 1e-15 m^2)."""
    worst = 0.0
    for leg in LEGS:
        for p, r in walking_grid(data):
            m = linkage.motors(leg, p, r)
            back = linkage.toe_angles(leg, *m)
            worst = max(worst, float(np.max(np.abs(back - [p, r]))))
    assert worst < 1e-10  # rad


def test_loop_constraints_hold_at_the_solution(linkage, data):
    """With the motors and rod quaternions of ToeLinkage.close, the robot file's toe loops (p_a - p_b, the plant's
    loop equations, CasADi kinematics) are closed to 1e-9 m over the walking box."""
    k = linkage.k
    f = ca.Function("loops", [k.q], [k.loop_residuals()])
    names = k.coordinate_names
    worst = 0.0
    for leg in LEGS:
        rows = toe_loop_rows(k, leg)
        for p, r in walking_grid(data):
            q = linkage.q_reference.copy()
            q[names.index(f"{leg}-toe-pitch")], q[names.index(f"{leg}-toe-roll")] = p, r
            res = np.array(f(linkage.close(q, leg))).ravel()
            worst = max(worst, float(np.max(np.abs(res[rows]))))
    assert worst < 1e-9  # m


def test_motor_positions_leave_the_reference_branch_continuously(linkage):
    """At toe pitch = roll = 0 the motors are at the reference pose's 0 (to the 7.6e-6 rad that the published
    rod lengths' 5-6 digits leave), i.e. the map is on the source model's assembly branch."""
    for leg in LEGS:
        assert np.max(np.abs(linkage.motors(leg, 0.0, 0.0))) < 2e-5  # rad


def test_motor_jacobian_matches_finite_differences(linkage):
    """d(motors)/d(toe angles) of the implicit function theorem equals central differences (h = 1e-6) to 1e-7."""
    for leg in LEGS:
        p, r = 0.2, -0.1
        m = linkage.motors(leg, p, r)
        J = linkage.motor_jacobian(leg, p, r, *m)
        h = 1e-6
        fd = np.column_stack([(linkage.motors(leg, p + h, r) - linkage.motors(leg, p - h, r)) / (2 * h),
                              (linkage.motors(leg, p, r + h) - linkage.motors(leg, p, r - h)) / (2 * h)])
        assert np.max(np.abs(J - fd)) < 1e-7


def test_plant_at_the_motor_positions_has_the_commanded_toe_orientation(linkage):
    """Simbody (plant.Plant('digit')) at the map's coordinates: its own station positions close both toe loops
    to 1e-9 m, its foot frame relative to the tarsus is Rot(pitch) Rot(roll) of the robot file's joint frames
    (1e-12), and its loop rows restricted to the toe pitch and roll speeds have rank 2 (singular values > 1e-3
    m/rad): the motors fix the foot orientation locally, so it is the commanded one."""
    import plant

    P = plant.Plant("digit")
    names, snames = P.core.coordinate_names, P.core.speed_names
    for leg in LEGS:
        for p, r in ((0.3, 0.15), (-0.4, -0.25), (0.1, 0.28)):
            q = linkage.q_reference.copy()
            q[names.index(f"{leg}-toe-pitch")], q[names.index(f"{leg}-toe-roll")] = p, r
            q = linkage.close(q, leg)
            rows = []
            for lp in P.spec.loops:
                if lp.name not in (f"{leg}-toe-a-rod", f"{leg}-toe-b-rod"):
                    continue
                a, b = P.core.body_index(lp.body_a), P.core.body_index(lp.body_b)
                gap = P.core.station_position(q, a, np.array(lp.point_a)) - \
                    P.core.station_position(q, b, np.array(lp.point_b))
                assert np.max(np.abs(gap)) < 1e-9  # m
                rows.append(np.asarray(P.core.station_jacobian(q, a, np.array(lp.point_a))) -
                            np.asarray(P.core.station_jacobian(q, b, np.array(lp.point_b))))
            frames = P.core.body_frames(q, np.zeros(P.core.nu))
            R_t = frames[P.core.body_index(f"{leg}-tarsus")][0]
            R_f = frames[P.core.body_index(f"{leg}-toe-roll")][0]
            bp, br = linkage.k.data.body(f"{leg}-toe-pitch"), linkage.k.data.body(f"{leg}-toe-roll")
            expected = quat_to_matrix(bp.quat) @ _rot(bp.axis, p) @ quat_to_matrix(br.quat) @ _rot(br.axis, r)
            assert np.max(np.abs(R_t.T @ R_f - expected)) < 1e-12
            cols = [snames.index(f"{leg}-toe-pitch"), snames.index(f"{leg}-toe-roll")]
            sv = np.linalg.svd(np.vstack(rows)[:, cols], compute_uv=False)
            assert sv[-1] > 1e-3


def test_quadratic_regression_within_2e_3_rad_of_the_exact_map(linkage, fits):
    """The thesis' quadratic regression (Sect. 4.4) fitted on the walking box deviates from the exact linkage by
    at most 2e-3 rad of motor angle there (measured 1.88e-3 rad, on a grid twice as fine as the fit's)."""
    for leg in LEGS:
        fit = fits[leg]
        assert fit.max_error < 2e-3
        m = linkage.motors(leg, 0.33, -0.21)
        assert np.max(np.abs(fit.motors(0.33, -0.21) - m)) <= fit.max_error + 1e-12


def test_out_of_range_toe_angle_or_unassemblable_motors_are_errors(linkage):
    """A toe pitch outside its joint range raises ToeLinkageError naming the leg, the joint and the value; motor
    positions the linkage cannot assemble raise it naming the leg and the motors."""
    with pytest.raises(ToeLinkageError, match=r"toe linkage left: toe angle: 'left-toe-pitch' = 3\.0 rad is outside"):
        linkage.motors("left", 3.0, 0.0)
    with pytest.raises(ToeLinkageError, match=r"toe linkage left: motors \(0\.78, 0\.78\) rad give no toe orientation"):
        linkage.toe_angles("left", 0.78, 0.78)


def _rot(axis, angle):
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_unrolled_newton_function_equals_the_exact_map_and_generates_c(linkage, data, fits, tmp_path):
    """The code-generatable map (regression + 2 unrolled Newton steps) equals the exact linkage to 1e-12 rad over
    the walking box (measured 9e-14), and its generated C compiles (cc -c, warnings as errors)."""
    import shutil
    import subprocess

    for leg in LEGS:
        f = linkage.motor_function(leg, fits[leg])
        worst = max(float(np.max(np.abs(np.array(f(np.array([p, r]))).ravel() - linkage.motors(leg, p, r))))
                    for p, r in walking_grid(data, 9))
        assert worst < 1e-12
    c_file, _ = linkage.k.generate_c([f], tmp_path, "digit_toe")
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "a C compiler is part of the project's toolchain (FMU builds)"
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-Wno-unused-parameter", "-c", str(c_file), "-o",
                    str(tmp_path / "digit_toe.o")], check=True)


@pytest.mark.parametrize("case", ["flat", "slope5"])
def test_map_agrees_with_the_plant_equilibrium_solver(linkage, case):
    """The standing starts were solved on the plant (Simbody station positions close every loop,
    controllers/standing.py): their toe motor positions equal the map's motors at their toe angles to 1e-9 rad
    (measured 2.8e-11), an independent check of the map."""
    from controllers.walking_digit_data import load_digit_standing

    st = load_digit_standing(case)
    for leg in LEGS:
        m = linkage.motors(leg, st.q[f"{leg}-toe-pitch"], st.q[f"{leg}-toe-roll"])
        assert np.max(np.abs(m - [st.q[f"{leg}-toe-a"], st.q[f"{leg}-toe-b"]])) < 1e-9


def test_plant_driven_to_the_map_motors_settles_at_the_commanded_toe_orientation(linkage):
    """End to end on Simbody: Digit in free fall (no contact), toe angles starting 0.2-0.45 rad away; joint PD
    (controllers/standing_pd.py gains, toe motors 1500/10) drives the toe motors to the map's positions for the
    commanded (pitch, roll) and holds every other actuator. After 0.2 s the plant's own loop dynamics put each foot
    at the commanded toe angles within 1e-4 rad (measured 1.0e-5; the quadratic regression's 2e-3 rad would
    fail). About 10 s wall."""
    import plant
    from controllers.standing_pd import STANDING, gain_for

    P = plant.Plant("digit")
    names, snames = P.core.coordinate_names, P.core.speed_names
    start = {"left": (0.1, 0.05), "right": (0.1, -0.05)}
    target = {"left": (0.3, -0.15), "right": (-0.25, 0.12)}
    q = linkage.q_reference.copy()
    q[names.index("z")] = 2.0
    for leg, (p, r) in start.items():
        q[names.index(f"{leg}-toe-pitch")], q[names.index(f"{leg}-toe-roll")] = p, r
        q = linkage.close(q, leg)
    P.set_state(q, np.zeros(P.core.nu))
    iq = np.array([names.index(j) for j in P.actuated_joints])
    iu = np.array([snames.index(j) for j in P.actuated_joints])
    kp = np.array([gain_for(j, STANDING["digit"]["kp"]) for j in P.actuated_joints])
    kd = np.array([gain_for(j, STANDING["digit"]["kd"]) for j in P.actuated_joints])
    q_target = q[iq].copy()
    for leg, (p, r) in target.items():
        for motor, m in zip(("toe-a", "toe-b"), linkage.motors(leg, p, r)):
            q_target[P.actuated_joints.index(f"{leg}-{motor}")] = m
    for _ in range(200):  # 1 ms control steps
        P.set_torques(kp * (q_target - P.q[iq]) - kd * P.u[iu])
        P.advance(P.t + 1e-3)
    assert P.impact_count == 0
    for leg, (p, r) in target.items():
        got = np.array([P.q[names.index(f"{leg}-toe-pitch")], P.q[names.index(f"{leg}-toe-roll")]])
        assert np.max(np.abs(got - [p, r])) < 1e-4
