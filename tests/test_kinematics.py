"""The symbolic kinematics of models/kinematics.py against the plant (Simbody) at random states.

The plant computes the same quantities independently (Simbody's mobilisers built by plant/src/model.cpp), so
agreement to round-off at random states checks the frame conventions of docs/plant.md "3D robots" (joint
quaternions, axes in the child frame, ball speeds in F, free-base speeds in the world). Tolerances are absolute
unless stated: positions 1e-12 m (values ~1 m, round-off ~1e-15), velocities and Jacobian entries 1e-10.
"""
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import plant
from models.kinematics import Kinematics, skew
from models.kinematics_c import CompiledKinematics
from plant.robot import reference_configuration

DATA = Path(__file__).resolve().parent / "data"
#: The robot files, a fixed-base planar closed chain and a free-base chain with every joint type (prismatic too).
ROBOTS = ["rabbit", "cassie", "digit", "digit_no_rods", str(DATA / "plant" / "four_bar.toml"),
          str(DATA / "kinematics" / "every_joint.toml")]
N_STATES = 20
POSITION_TOL = 1e-12  # m
JACOBIAN_TOL = 1e-10  # m/s per unit speed, or rad/s per unit speed


@pytest.fixture(scope="module", params=ROBOTS, ids=lambda r: Path(r).stem)
def robot(request):
    return Kinematics(request.param), plant.Plant(request.param)


def random_states(k: Kinematics, n=N_STATES, seed=0):
    """(q, u) pairs: joints uniform in [-1.5, 1.5] rad, unit quaternions uniform on the sphere, base origin in a
    1 m box, speeds standard normal (rad/s, m/s)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = rng.uniform(-1.5, 1.5, k.nq)
        for i, name in enumerate(k.coordinate_names):
            if name == "qw" or name.endswith(":qw"):
                v = rng.normal(size=4)
                q[i:i + 4] = v / np.linalg.norm(v)
        out.append((q, rng.normal(size=k.nu)))
    return out


def evaluate(f, q, u=None):
    args = {"q": q} if u is None or "u" not in f.name_in() else {"q": q, "u": u}
    return {n: np.array(v) for n, v in f(**args).items()}


def test_coordinate_and_speed_names_are_the_plants(robot):
    k, p = robot
    assert (k.nq, k.nu) == (p.nq, p.nu)
    assert k.coordinate_names == p.coordinate_names
    assert k.speed_names == list(p.core.speed_names)


def test_contact_positions_and_jacobians_equal_the_plant(robot):
    k, p = robot
    names = [c.name for c in k.data.contacts]
    f = k.function("contacts", {**{f"p_{n}": k.contact_position(n) for n in names},
                                **{f"J_{n}": k.contact_jacobian(n) for n in names}})
    worst_p = worst_J = 0.0
    for q, _ in random_states(k):
        out = evaluate(f, q)
        for n in names:
            worst_p = max(worst_p, np.abs(out[f"p_{n}"].ravel() - p.contact_position(n, q)).max())
            worst_J = max(worst_J, np.abs(out[f"J_{n}"] - p.contact_jacobian(n, q)).max())
    assert worst_p <= POSITION_TOL
    assert worst_J <= JACOBIAN_TOL


def test_body_rotations_origins_and_velocities_equal_the_plant(robot):
    """Every body frame: R_WB and origin vs Simbody's, and (Jw u, J_origin u) vs its body velocity (world)."""
    k, p = robot
    outs = {}
    for b in k.body_names:
        outs.update({f"R_{b}": k.rotation(b), f"o_{b}": k.position(b),
                     f"w_{b}": k.angular_velocity_jacobian(b) @ k.u, f"v_{b}": k.point_jacobian(b) @ k.u})
    f = k.function("frames", outs)
    worst_pose = worst_vel = 0.0
    for q, u in random_states(k):
        out = evaluate(f, q, u)
        for b, (R, o, w, v) in zip(k.body_names, p.core.body_frames(q, u)):
            worst_pose = max(worst_pose, np.abs(out[f"R_{b}"] - R).max(), np.abs(out[f"o_{b}"].ravel() - o).max())
            worst_vel = max(worst_vel, np.abs(out[f"w_{b}"].ravel() - w).max(),
                            np.abs(out[f"v_{b}"].ravel() - v).max())
    assert worst_pose <= POSITION_TOL
    assert worst_vel <= JACOBIAN_TOL


def test_com_and_com_velocity_equal_the_plant(robot):
    k, p = robot
    f = k.function("com", {"com": k.com(), "J": k.com_jacobian()})
    worst_c = worst_v = 0.0
    for q, u in random_states(k):
        out = evaluate(f, q)
        worst_c = max(worst_c, np.abs(out["com"].ravel() - p.com(q, u)).max())
        worst_v = max(worst_v, np.abs(out["J"] @ u - p.com_velocity(q, u)).max())
    assert worst_c <= POSITION_TOL
    assert worst_v <= JACOBIAN_TOL


def test_rotation_of_a_non_unit_quaternion_is_that_of_the_normalised_one():
    """Simbody normalises the quaternion it is given; so do the expressions (to round-off, 1e-14)."""
    k, p = Kinematics("cassie"), plant.Plant("cassie")
    f = k.function("pelvis_toe", {"R": k.rotation("pelvis"), "toe": k.contact_position("left-toe")})
    for q, _ in random_states(k, 5, seed=1):
        unit = evaluate(f, q)
        q_scaled = q.copy()
        q_scaled[0:4] *= 1.3
        scaled = evaluate(f, q_scaled)
        assert np.abs(scaled["R"] - unit["R"]).max() <= 1e-14
        assert np.abs(scaled["toe"].ravel() - p.contact_position("left-toe", q_scaled)).max() <= POSITION_TOL


def test_unknown_names_are_refused_with_the_valid_ones():
    k = Kinematics("cassie")
    with pytest.raises(KeyError, match="no body 'left-ankle'.*Valid names: .*'left-foot'"):
        k.position("left-ankle")
    with pytest.raises(KeyError, match="no contact 'left_toe'.*Valid names: .*'left-toe'"):
        k.contact_point("left_toe")
    k.function("f", {"a": k.com()})
    with pytest.raises(ValueError, match="'f' already exists with outputs \\['a'\\], got \\['b'\\]"):
        k.function("f", {"b": k.com()})


def test_angular_momentum_about_a_random_point_equals_the_plant(robot):
    """Both sum (c_i - a) x m_i v_i + R_i I_i R_i^T w_i (no rotor inertia); 1e-9 relative to |L|."""
    k, p = robot
    about = ca.SX.sym("a", 3)
    f = k.function("L", {"L": k.angular_momentum(about)}, {"q": k.q, "u": k.u, "a": about})
    rng = np.random.default_rng(2)
    worst = 0.0
    for q, u in random_states(k):
        a = rng.uniform(-1, 1, 3)
        ref = p.angular_momentum(a, q, u)
        worst = max(worst, np.linalg.norm(np.array(f(q, u, a)).ravel() - ref) / np.linalg.norm(ref))
    assert worst <= 1e-9


def test_loop_residuals_and_jacobians_equal_the_plants_station_kinematics(robot):
    """Point rows p_a - p_b and distance rows |p_a - p_b| - L from the plant's station positions (1e-12 m);
    the Jacobian rows J_a - J_b, e^T (J_a - J_b) from its station Jacobians (1e-10)."""
    k, p = robot
    if not k.data.loops:
        pytest.skip(f"{k.data.name} has no [[loop]]")
    f = k.function("loops", {"r": k.loop_residuals(), "J": k.loop_jacobian()})
    worst_r = worst_J = 0.0
    for q, _ in random_states(k):
        out = evaluate(f, q)
        r, J = [], []
        for lp in k.data.loops:
            ia, ib = p.core.body_index(lp.body_a), p.core.body_index(lp.body_b)
            d = p.core.station_position(q, ia, lp.point_a) - p.core.station_position(q, ib, lp.point_b)
            Jd = p.core.station_jacobian(q, ia, lp.point_a) - p.core.station_jacobian(q, ib, lp.point_b)
            if lp.kind == "point":
                r.append(d)
                J.append(Jd)
            else:
                r.append([np.linalg.norm(d) - lp.length])
                J.append((d / np.linalg.norm(d)) @ Jd)
        worst_r = max(worst_r, np.abs(out["r"].ravel() - np.concatenate(r)).max())
        worst_J = max(worst_J, np.abs(out["J"] - np.vstack(J)).max())
    assert worst_r <= POSITION_TOL
    assert worst_J <= JACOBIAN_TOL


@pytest.mark.parametrize("name,gap", [("cassie", 1e-6), ("digit", 1e-6), ("digit_no_rods", 1e-6)])
def test_loops_close_at_the_reference_pose(name, gap):
    """The files' loop points were derived at [reference_pose] from 6-9 published digits: gaps 4.6e-7 m
    (Cassie), 6.6e-7 m (Digit) (docs/robots.md), so the bar is 1e-6 m."""
    k = Kinematics(name)
    q = reference_configuration(k.data.source, k.coordinate_names)
    r = np.array(k.function("r", {"r": k.loop_residuals()})(q)).ravel()
    assert r.size > 0 and np.abs(r).max() <= gap


def central_difference(f, q, qd, h):
    """d/dt f(q(t)) along q' = qd, by central differences of step h (s)."""
    return (np.array(f(q + h * qd)) - np.array(f(q - h * qd))) / (2 * h)


FD_STEP = 1e-6  # s; truncation ~h^2 |q'|^3 ~ 1e-11, round-off ~1e-16 / h = 1e-10
FD_TOL = 1e-6  # relative to max(1, |J u|)


def test_qdot_makes_position_rates_equal_point_jacobian_times_u(robot):
    """d/dt of every body's origin and rotation along q + qdot(q, u) dt equals (J u, skew(Jw u) R), and of the
    loop residuals their Jacobian times u: checks qdot (quaternion rates of the free base and the ball joints)
    against the speeds the Jacobians are built on."""
    k, p = robot
    bodies = k.body_names
    pose = ca.vertcat(*[ca.vertcat(k.position(b), ca.vec(k.rotation(b))) for b in bodies], k.loop_residuals())
    rate = ca.vertcat(*[ca.vertcat(k.point_jacobian(b) @ k.u,
                                   ca.vec(skew(k.angular_velocity_jacobian(b) @ k.u) @ k.rotation(b)))
                        for b in bodies], k.loop_jacobian() @ k.u)
    f_pose = k.function("pose", {"pose": pose})
    f_rate = k.function("rate", {"rate": rate, "qdot": k.qdot()})
    worst = 0.0
    for q, u in random_states(k):
        out = evaluate(f_rate, q, u)
        fd = central_difference(lambda x: f_pose(x), q, out["qdot"].ravel(), FD_STEP)
        worst = max(worst, np.abs(fd.ravel() - out["rate"].ravel()).max() / max(1.0, np.abs(out["rate"]).max()))
    assert worst <= FD_TOL


def test_qdot_keeps_quaternions_unit(robot):
    """Q . Qdot = 0 for the base and every ball quaternion (to 1e-15 per unit speed)."""
    k, p = robot
    qd = k.function("qd", {"qdot": k.qdot()})
    idx = [i for i, n in enumerate(k.coordinate_names) if n == "qw" or n.endswith(":qw")]
    for q, u in random_states(k, 5):
        rates = np.array(qd(q, u)).ravel()
        for i in idx:
            assert abs(q[i:i + 4] @ rates[i:i + 4]) <= 1e-15 * np.abs(u).max()



C_TOL = 1e-12  # |C - CasADi| / max(1, |CasADi|): the same operations in C99 doubles (-O2, no fast-math)


def test_generated_c_equals_the_casadi_functions(tmp_path):
    """Cassie's contact points, CoM, angular momentum about a given point, loops and qdot generated into one C
    file, compiled with cc -O2 -shared (no Python in the library) and called through ctypes."""
    k = Kinematics("cassie")
    about = ca.SX.sym("about", 3)
    names = [c.name for c in k.data.contacts]
    functions = [
        k.function("contacts", {"p": ca.horzcat(*[k.contact_position(n) for n in names]),
                                "J": ca.vertcat(*[k.contact_jacobian(n) for n in names])}),
        k.function("com", {"com": k.com(), "J_com": k.com_jacobian()}),
        k.function("momentum", {"L": k.angular_momentum(about)}, {"q": k.q, "u": k.u, "about": about}),
        k.function("loops", {"r": k.loop_residuals(), "J": k.loop_jacobian()}),
        k.function("qdot", {"qdot": k.qdot()}),
    ]
    c_file, header = k.generate_c(functions, tmp_path, "cassie_kin")
    assert "cassie_kin_momentum(const casadi_real** arg" in header.read_text()
    lib = CompiledKinematics(c_file, "cassie_kin", functions)
    rng = np.random.default_rng(3)
    worst = 0.0
    for q, u in random_states(k):
        a = rng.uniform(-1, 1, 3)
        for f in functions:
            inputs = {"q": q, "u": u, "about": a}
            args = [inputs[n] for n in f.name_in()]
            ref = [np.array(v) for v in f(*args)] if f.n_out() > 1 else [np.array(f(*args))]
            for c, r in zip(lib(f.name(), *args), ref):
                assert c.shape == r.shape
                worst = max(worst, (np.abs(c - r) / np.maximum(1.0, np.abs(r))).max())
    assert worst <= C_TOL
