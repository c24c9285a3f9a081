"""Symbolic Lagrangian model of RABBIT, the planar five-link biped, in CasADi.

The model follows Appendix A of the thesis (Gibson 2023, "Terrain-Aware Bipedal Locomotion"): the
floating-base Euler-Lagrange dynamics (A.1) with the stance contact constraint (A.2), the inelastic impact map
(A.3) and the stance-relabelling reset (A.4).  It also provides the pinned-stance (5-DoF) model used by HZD gait
optimisation, and the absolute stance-leg angle that defines the phase variable (A.7).

It is written independently of the Simbody plant (``plant/``) so the two can be compared; every controller of the
project that needs the RABBIT equations of motion (IO-L, IO-NMPC, HZD gait optimisation) builds on the CasADi
Functions exposed here.  All parameters are read from ``models/robots/rabbit.toml``.

Conventions (see also ``docs/rabbit_model.md``)
-----------------------------------------------
* World frame x forward, z up; the motion is in the x-z plane and every rotation is about +y.
* ``q = [x, z, pitch, right_hip, right_knee, left_hip, left_knee]`` (m, m, rad, rad, rad, rad, rad): (x, z) is the
  hip (torso frame origin), ``pitch`` the torso angle (0 upright), joint angles are relative to the parent link.
* A rotation by ``a`` about +y maps a link's +z axis to ``(sin a, cos a)`` in (x, z), so a leg hanging straight
  down below an upright torso has hip angle ``pi`` and knee angle 0.  The absolute angle of a link is the sum of
  ``pitch`` and the joint angles from the torso to it.
* Angular momentum and positive rotation are about +y: a point at ``r`` moving with ``v`` has
  ``L_y = r_z v_x - r_x v_z`` (a positive pitch rate moves the head forward, +x).
* ``u = [tau_right_hip, tau_right_knee, tau_left_hip, tau_left_knee]`` (N m), each acting on the child link about
  +y, with the opposite torque on the parent; ``B = [0_{3x4}; I_4]``.
* Contact forces ``lambda = [F_x, F_z]`` (N) and impulses ``F = [F_x, F_z]`` (N s) act *on* the foot, in world
  axes; ``F_z > 0`` is the ground pushing up.

Example
-------
>>> import casadi as ca, numpy as np
>>> from models.rabbit_symbolic import RabbitModel
>>> rabbit = RabbitModel.from_toml()
>>> q = np.array([0.0, 0.8, 0.0, np.pi, 0.0, np.pi, 0.0])   # standing, legs straight down, feet at z = 0
>>> rabbit.mass_matrix(q).shape                              # numpy wrapper
(7, 7)
>>> rabbit.D_fun(ca.SX.sym("q", 7)).shape                    # CasADi Function, for controllers
(7, 7)
>>> round(float(rabbit.gravity_vector(q)[1]), 6)             # M g
313.92
"""
from __future__ import annotations

import inspect
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import casadi as ca
import numpy as np

from .robot_file import RobotFileError, read_robot_file

__all__ = [
    "NQ",
    "NQ_PINNED",
    "NU",
    "COORDINATES",
    "PINNED_COORDINATES",
    "ACTUATED_JOINTS",
    "LEGS",
    "DEFAULT_TOML",
    "DimensionError",
    "RabbitParameterError",
    "Body",
    "RabbitParameters",
    "RabbitModel",
    "PinnedRabbitModel",
    "reset_matrix",
]

NQ = 7
"""Number of floating-base generalised coordinates."""
NQ_PINNED = 5
"""Number of pinned-stance generalised coordinates."""
NU = 4
"""Number of actuated joints (inputs)."""
NC = 2
"""Number of contact force components of one point foot (x, z)."""
COORDINATES = ("x", "z", "pitch", "right_hip", "right_knee", "left_hip", "left_knee")
"""Floating-base coordinate names, in order."""
PINNED_COORDINATES = COORDINATES[2:]
"""Pinned-stance coordinate names, in order (the floating coordinates without the hip position)."""
ACTUATED_JOINTS = COORDINATES[3:]
"""Actuated joints, in the order of ``u``."""
LEGS = ("right", "left")
"""Leg names, as used for the ``leg`` / ``stance`` / ``new_stance`` arguments."""
DEFAULT_TOML = Path(__file__).resolve().parent / "robots" / "rabbit.toml"
"""The project's RABBIT description file."""

_LEG_JOINTS = {"right": ("right_hip", "right_knee"), "left": ("left_hip", "left_knee")}
_FUN_OPTS = {"cse": True}
# The arguments most methods of the two models take, documented once as numpydoc entries (type, description).
# In a method decorated with :func:`_shared_arguments`, the docstring line ``{parameters}`` stands for the
# Parameters section header and the entries of those of its arguments listed here (in signature order); the
# entries of its other arguments follow that line in the docstring itself.
_SHARED_ARGUMENTS = {
    "q": ("array_like, shape (7,)", "Coordinates (m, rad)."),
    "dq": ("array_like, shape (7,)", "Velocities (m/s, rad/s)."),
    "leg": ('{"right", "left"}', "Leg."),
    "q5": ("array_like, shape (5,)", "Pinned coordinates, rad."),
    "dq5": ("array_like, shape (5,)", "Pinned velocities, rad/s."),
}
_PARAMETERS_SLOT = "{parameters}"


def _shared_arguments(method):
    """Write the Parameters header and the entries of ``method``'s shared arguments (:data:`_SHARED_ARGUMENTS`)
    into the ``{parameters}`` line of its docstring, at that line's indentation."""
    doc = method.__doc__
    if doc is None:  # python -OO
        return method
    at = doc.index(_PARAMETERS_SLOT)
    indent = doc[doc.rindex("\n", 0, at) + 1:at]
    names = [n for n in inspect.signature(method).parameters
             if n in _SHARED_ARGUMENTS and not re.search(rf"^\s*{n} :", doc, re.M)]
    lines = ["Parameters", "----------"]
    for n in names:
        lines += [f"{n} : {_SHARED_ARGUMENTS[n][0]}", f"    {_SHARED_ARGUMENTS[n][1]}"]
    method.__doc__ = doc[:at] + f"\n{indent}".join(lines) + doc[at + len(_PARAMETERS_SLOT):]
    return method


class DimensionError(ValueError):
    """An argument has the wrong shape."""


#: The robot description file is missing a key or holds an invalid value (the reader's error, by its name here).
RabbitParameterError = RobotFileError


# ----------------------------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Body:
    """One rigid link of the planar tree.

    Attributes
    ----------
    name : str
        Body name (``torso``, ``right_femur``, ...).
    parent : str
        Parent body name, ``"world"`` for the floating base.
    joint : str or None
        Name of the revolute joint (about +y) to the parent; ``None`` for the floating base.
    joint_origin : tuple of float, shape (2,)
        Joint position in the parent frame, (x, z) components, m.
    mass : float
        Mass, kg.
    com : tuple of float, shape (2,)
        Centre of mass in the body frame, (x, z) components, m.
    inertia_yy : float
        Moment of inertia about the centre of mass, axis +y, kg m^2.
    """

    name: str
    parent: str
    joint: str | None
    joint_origin: tuple[float, float]
    mass: float
    com: tuple[float, float]
    inertia_yy: float


@dataclass(frozen=True)
class RabbitParameters:
    """Parameters of the planar RABBIT model, as read from ``rabbit.toml``.

    Attributes
    ----------
    gravity : float
        Gravitational acceleration g (acting along -z), m/s^2.
    bodies : tuple of Body
        The links, parents before children.
    contacts : Mapping[str, tuple[str, tuple[float, float]]]
        Per leg (``"right"``, ``"left"``): the body holding the point foot and the foot's (x, z) position in that
        body's frame, m.
    reflected_inertia : Mapping[str, float]
        Per actuated joint: the reflected rotor inertia ``I_rotor * N^2``, kg m^2.
    """

    gravity: float
    bodies: tuple[Body, ...]
    contacts: Mapping[str, tuple[str, tuple[float, float]]]
    reflected_inertia: Mapping[str, float]

    @property
    def total_mass(self) -> float:
        """Sum of the link masses, kg."""
        return float(sum(b.mass for b in self.bodies))

    def body(self, name: str) -> Body:
        """Return the body called ``name``.

        Parameters
        ----------
        name : str
            Body name.

        Returns
        -------
        Body
        """
        for b in self.bodies:
            if b.name == name:
                return b
        raise RabbitParameterError(
            f"Invalid body '{name}'. Valid names: {[b.name for b in self.bodies]}")

    @property
    def is_symmetric(self) -> bool:
        """True when the right and left legs have identical parameters (needed by the reset (A.4))."""
        def leg(side):
            return [(b.joint_origin, b.mass, b.com, b.inertia_yy) for b in self.bodies
                    if b.joint is not None and b.joint.startswith(side)]
        return leg("right_") == leg("left_") and self.contacts["right"][1] == self.contacts["left"][1]

    @classmethod
    def from_toml(cls, path: str | Path = DEFAULT_TOML) -> "RabbitParameters":
        """Read the parameters from a robot description file.

        Parameters
        ----------
        path : str or pathlib.Path, optional
            TOML file in the format of ``models/robots/rabbit.toml`` (default: that file).

        Returns
        -------
        RabbitParameters

        Raises
        ------
        RabbitParameterError
            (:class:`models.robot_file.RobotFileError`) If a key is missing or invalid, the coordinates differ
            from :data:`COORDINATES`, a mass is not positive or the contacts are not right_foot and left_foot.
        """
        data = read_robot_file(path)
        src = data.source
        if tuple(data.coordinates) != COORDINATES:
            raise RobotFileError(f"{src}: [meta] key 'coordinates': expected {list(COORDINATES)} (the RABBIT "
                                 f"model's coordinates: a planar base, then the four joints), got {data.coordinates}")

        def xz(vec) -> tuple[float, float]:
            return (float(vec[0]), float(vec[2]))   # the y component does not enter planar dynamics

        bodies = []
        for i, b in enumerate(data.bodies):
            if not b.mass > 0.0:
                raise RobotFileError(f"{src}: [[body]] #{i + 1} ('{b.name}'): key 'mass': expected a number > 0 (kg) "
                                     f"for the RABBIT model, got {b.mass!r}")
            bodies.append(Body(name=b.name, parent=b.parent, joint=b.joint or None, joint_origin=xz(b.origin),
                               mass=b.mass, com=xz(b.com), inertia_yy=float(b.inertia[1])))
        feet = sorted(c.name for c in data.contacts)
        if feet != sorted(f"{leg}_foot" for leg in LEGS):
            raise RobotFileError(f"{src}: [[contact]] key 'name': expected the contacts right_foot and left_foot "
                                 f"(one each), got {feet}")
        contacts = {c.name.removesuffix("_foot"): (c.body, xz(c.pos)) for c in data.contacts}
        reflected = {j: 0.0 for j in ACTUATED_JOINTS}
        for act in data.actuators:
            reflected[act.joint] = act.armature
        return cls(gravity=data.gravity, bodies=tuple(bodies), contacts=MappingProxyType(contacts),
                   reflected_inertia=MappingProxyType(reflected))


def reset_matrix() -> np.ndarray:
    r"""Stance-relabelling matrix :math:`H_{reset}` of (A.4).

    .. math::

        H_{reset} = \begin{bmatrix} I_3 & 0 & 0 \\ 0 & 0 & I_2 \\ 0 & I_2 & 0 \end{bmatrix}

    Returns
    -------
    numpy.ndarray, shape (7, 7)
        Swaps ``(right_hip, right_knee)`` with ``(left_hip, left_knee)``; ``H @ H = I``.
    """
    H = np.zeros((NQ, NQ))
    H[:3, :3] = np.eye(3)
    H[3:5, 5:7] = np.eye(2)
    H[5:7, 3:5] = np.eye(2)
    return H


# ----------------------------------------------------------------------------------------------------------------
# Symbolic building blocks
# ----------------------------------------------------------------------------------------------------------------
def _rot(a, v):
    """Rotate the (x, z) vector ``v`` by ``a`` about +y: the +z axis goes to (sin a, cos a)."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(c * v[0] + s * v[1], -s * v[0] + c * v[1])


def _frames(params: RabbitParameters, hip, pitch, joint_angle: Mapping[str, ca.SX]):
    """Origin (2,) and absolute angle of every body frame, given the hip position and the angles."""
    frames = {}
    for b in params.bodies:
        if b.parent == "world":
            frames[b.name] = (hip, pitch)
        else:
            po, pa = frames[b.parent]
            frames[b.name] = (po + _rot(pa, ca.DM(b.joint_origin)), pa + joint_angle[b.joint])
    return frames


def _point(frames, body: str, local):
    o, a = frames[body]
    return o + _rot(a, ca.DM(local))


class _Lagrangian:
    """Euler-Lagrange terms of a planar tree for one choice of generalised coordinates.

    Built from the link kinematics only: ``T`` from the link velocities, ``D = d^2 T / d dq^2``,
    ``C dq`` from the Euler-Lagrange equations applied to ``T`` (not to ``D``), the Christoffel matrix ``C``
    from ``D``, ``G = dV/dq``.
    """

    def __init__(self, params, q, dq, frames, rotor_diag):
        g = params.gravity
        self.q, self.dq = q, dq
        T = 0
        V = 0
        mr = 0
        self.link_terms = []           # (mass, inertia, r_com, v_com, theta, omega)
        for b in params.bodies:
            r = _point(frames, b.name, b.com)
            th = frames[b.name][1]
            v = ca.jtimes(r, q, dq)
            w = ca.jtimes(th, q, dq)
            T += 0.5 * b.mass * ca.dot(v, v) + 0.5 * b.inertia_yy * w ** 2
            V += b.mass * g * r[1]
            mr += b.mass * r
            self.link_terms.append((b.mass, b.inertia_yy, r, v, th, w))
        # Reflected rotor inertia: T_rotor = 1/2 sum_j (I_rotor N^2)_j dq_j^2 (constant diagonal of D).
        T += 0.5 * ca.dot(ca.DM(rotor_diag), dq ** 2)
        self.T, self.V = T, V
        self.com = mr / params.total_mass
        self.D = ca.hessian(T, dq)[0]
        dTddq = ca.gradient(T, dq)
        # Euler-Lagrange: d/dt(dT/d dq) - dT/dq = D ddq + [d(dT/d dq)/dq] dq - dT/dq
        self.Cdq = ca.jtimes(dTddq, q, dq) - ca.gradient(T, q)
        # Christoffel symbols of the first kind: C = 1/2 (Ddot + Jq - Jq^T), Jq = d(D dq)/dq
        n = q.numel()
        Ddot = ca.reshape(ca.jtimes(ca.reshape(self.D, n * n, 1), q, dq), n, n)
        Jq = ca.jacobian(ca.mtimes(self.D, dq), q)
        self.C = 0.5 * (Ddot + Jq - Jq.T)
        self.G = ca.gradient(V, q)

    def angular_momentum(self, point):
        L = 0
        for m, inertia, r, v, _, w in self.link_terms:
            d = r - point
            L += inertia * w + m * (d[1] * v[0] - d[0] * v[1])
        return L


def _spd_solve(A, b):
    """Solve ``A x = b`` for a symmetric positive definite SX matrix by a symbolic LDL^T factorisation.

    More accurate (and about three times shorter) than the symbolic QR of ``casadi.solve``; no pivoting is
    needed because ``A`` (a mass matrix) is positive definite.
    """
    d, lt, p = ca.ldl(A)
    return ca.ldl_solve(b, d, lt, p)


def _check(value, shape, name) -> np.ndarray:
    """Return ``value`` as a float64 array of ``shape``; accept (n, 1) columns for (n,) vectors."""
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        if len(shape) == 1 and a.shape == (shape[0], 1):
            a = a[:, 0]
        else:
            raise DimensionError(
                f"Incompatible dimensions of {name}; expected {shape} but found {a.shape}")
    return a


def _check_leg(leg, name) -> str:
    if leg not in LEGS:
        raise ValueError(f"Invalid {name} {leg!r}. Valid names: {list(LEGS)}")
    return leg


def _vec(dm) -> np.ndarray:
    return np.asarray(dm, dtype=float).reshape(-1)


def _mat(dm) -> np.ndarray:
    return np.asarray(dm, dtype=float)


# ----------------------------------------------------------------------------------------------------------------
# Floating-base model
# ----------------------------------------------------------------------------------------------------------------
class RabbitModel:
    r"""Floating-base RABBIT model (7 DoF), its contact, impact and reset maps.

    The equations of motion are (A.1) of the thesis,

    .. math::

        D(q)\,\ddot q + C(q,\dot q)\,\dot q + G(q) = B\,u + J_c^T(q)\,\lambda ,

    with :math:`q \in \mathbb{R}^7` (:data:`COORDINATES`), :math:`u \in \mathbb{R}^4` (N m) and, in single
    support, the stance contact force :math:`\lambda \in \mathbb{R}^2` (N) with the constraint (A.2)
    :math:`J_c\ddot q + \dot J_c \dot q = 0`.  :math:`D, C, G` come from the Lagrangian
    :math:`\mathcal L = T - V`,

    .. math::

        T = \sum_i \tfrac12 m_i \lVert v_i \rVert^2 + \tfrac12 I_i \omega_i^2
            \;[+\; \tfrac12 \sum_{j} I_{r} N^2 \dot q_j^2], \qquad V = \sum_i m_i g\, z_i ,

    where :math:`v_i` is the velocity of the centre of mass of link :math:`i`, :math:`\omega_i` its absolute
    angular rate (about +y) and :math:`z_i` the height of its centre of mass.  :math:`C` is the Christoffel
    matrix, :math:`C_{kj} = \sum_i \tfrac12 (\partial_{q_i} D_{kj} + \partial_{q_j} D_{ki} - \partial_{q_k}
    D_{ij})\dot q_i`, so :math:`\dot D - 2C` is skew-symmetric.

    Create it with :meth:`from_toml` (or from :class:`RabbitParameters`).  Every quantity exists twice: as a
    CasADi ``Function`` attribute ending in ``_fun`` (SX, code-generatable, for the controllers) and as a numpy
    method (for tests and scripts).  Nothing is modified after construction (no hidden state).

    Parameters
    ----------
    params : RabbitParameters
        Link, contact and actuator parameters.
    reflected_rotor_inertia : bool, optional
        If True, add :math:`I_{rotor} N^2` of each actuator (0.83 kg m^2 for RABBIT) to the diagonal of
        :math:`D` at its joint coordinate (indices 3-6).  This is the kinetic energy
        :math:`\tfrac12 I_r N^2 \dot q_j^2` of a rotor spinning at :math:`N \dot q_j`; the rotor's own mass,
        its carrier-link rate and its gyroscopic coupling are neglected.  The added term is constant, so
        :math:`C` and :math:`G` are unchanged, :math:`T` includes it, and the link-based angular momentum
        and CoM do not (rotation and translation of the whole robot leave the joint coordinates unchanged, so
        the conserved momenta are unaffected).  Default False.

    Attributes
    ----------
    params : RabbitParameters
    reflected_rotor_inertia : bool
    rotor_diagonal : numpy.ndarray, shape (7,)
        What is added to the diagonal of D, kg m^2 (zeros when the option is off).
    B : numpy.ndarray, shape (7, 4)
        Input matrix ``[0_{3x4}; I_4]``.
    H_reset : numpy.ndarray, shape (7, 7)
        Relabelling matrix of (A.4).
    D_fun, C_fun, Cdq_fun, G_fun : casadi.Function
        ``D(q)``, ``C(q, dq)``, ``Cdq(q, dq)``, ``G(q)``.
    foot_position_fun, foot_velocity_fun, J_fun, Jdot_dq_fun : dict of casadi.Function
        Keyed by leg (``"right"``, ``"left"``): ``p(q)`` (2,), ``v(q, dq)`` (2,), ``J(q)`` (2x7),
        ``Jdot_dq(q, dq)`` (2,).
    J_right_fun, J_left_fun : casadi.Function
        ``J_fun["right"]``, ``J_fun["left"]``.
    com_fun, com_velocity_fun : casadi.Function
        ``p_com(q)`` (2,), ``v_com(q, dq)`` (2,).
    kinetic_energy_fun, potential_energy_fun, energy_fun : casadi.Function
        ``T(q, dq)``, ``V(q)``, ``E(q, dq)`` (J).
    angular_momentum_fun : casadi.Function
        ``L(q, dq, p)`` about the world point ``p`` (2,), kg m^2/s.
    flight_dynamics_fun : casadi.Function
        ``ddq(q, dq, u)`` with no contact.
    stance_dynamics_fun : dict of casadi.Function
        Keyed by stance leg: ``(ddq, lam)(q, dq, u)``, (A.1)-(A.2).
    impact_fun : dict of casadi.Function
        Keyed by the new stance leg: ``(dq_plus, F)(q, dq_minus)``, (A.3).
    reset_fun : casadi.Function
        ``(q_plus, dq_plus)(q, dq)``, (A.4).
    stance_leg_angle_fun : dict of casadi.Function
        Keyed by leg: ``qbar(q)``, (A.7).
    """

    def __init__(self, params: RabbitParameters, reflected_rotor_inertia: bool = False):
        self.params = params
        self.reflected_rotor_inertia = bool(reflected_rotor_inertia)
        rotor = np.zeros(NQ)
        if self.reflected_rotor_inertia:
            for j, val in params.reflected_inertia.items():
                rotor[COORDINATES.index(j)] = val
        self.rotor_diagonal = rotor
        self.B = np.vstack([np.zeros((3, NU)), np.eye(NU)])
        self.H_reset = reset_matrix()

        q = ca.SX.sym("q", NQ)
        dq = ca.SX.sym("dq", NQ)
        u = ca.SX.sym("u", NU)
        p = ca.SX.sym("p", 2)
        frames = _frames(params, q[0:2], q[2], {name: q[i] for i, name in enumerate(COORDINATES) if i >= 3})
        lag = _Lagrangian(params, q, dq, frames, rotor)

        def fun(name, ins, in_names, outs, out_names):
            return ca.Function("rabbit_" + name, ins, outs, in_names, out_names, _FUN_OPTS)

        self.D_fun = fun("D", [q], ["q"], [lag.D], ["D"])
        self.C_fun = fun("C", [q, dq], ["q", "dq"], [lag.C], ["C"])
        self.Cdq_fun = fun("Cdq", [q, dq], ["q", "dq"], [lag.Cdq], ["Cdq"])
        self.G_fun = fun("G", [q], ["q"], [lag.G], ["G"])
        self.com_fun = fun("com", [q], ["q"], [lag.com], ["p_com"])
        self.com_velocity_fun = fun("com_velocity", [q, dq], ["q", "dq"], [ca.jtimes(lag.com, q, dq)], ["v_com"])
        self.kinetic_energy_fun = fun("kinetic_energy", [q, dq], ["q", "dq"], [lag.T], ["T"])
        self.potential_energy_fun = fun("potential_energy", [q], ["q"], [lag.V], ["V"])
        self.energy_fun = fun("energy", [q, dq], ["q", "dq"], [lag.T + lag.V], ["E"])
        self.angular_momentum_fun = fun("angular_momentum", [q, dq, p], ["q", "dq", "p"],
                                        [lag.angular_momentum(p)], ["L"])

        h = lag.Cdq + lag.G
        Bu = ca.mtimes(ca.DM(self.B), u)
        self.flight_dynamics_fun = fun("flight_dynamics", [q, dq, u], ["q", "dq", "u"],
                                       [_spd_solve(lag.D, Bu - h)], ["ddq"])

        self.foot_position_fun, self.foot_velocity_fun, self.J_fun, self.Jdot_dq_fun = {}, {}, {}, {}
        self.stance_dynamics_fun, self.impact_fun, self.stance_leg_angle_fun = {}, {}, {}
        dqp = ca.SX.sym("dq_minus", NQ)
        for leg in LEGS:
            body, local = params.contacts[leg]
            pf = _point(frames, body, local)
            J = ca.jacobian(pf, q)
            Jdot_dq = ca.jtimes(ca.mtimes(J, dq), q, dq)
            self.foot_position_fun[leg] = fun(f"{leg}_foot_position", [q], ["q"], [pf], ["p"])
            self.foot_velocity_fun[leg] = fun(f"{leg}_foot_velocity", [q, dq], ["q", "dq"],
                                              [ca.mtimes(J, dq)], ["v"])
            self.J_fun[leg] = fun(f"J_{leg}", [q], ["q"], [J], ["J"])
            self.Jdot_dq_fun[leg] = fun(f"Jdot_dq_{leg}", [q, dq], ["q", "dq"], [Jdot_dq], ["Jdot_dq"])
            # Both saddle-point systems [D -J^T; J 0] are solved by the range-space (Schur complement) method:
            # one LDL^T of D, then the 2x2 S = J D^-1 J^T.  This keeps J dq+ and J ddq + Jdot dq at rounding level.
            sol = _spd_solve(lag.D, ca.horzcat(Bu - h, J.T))
            Dinv_tau, Dinv_JT = sol[:, 0], sol[:, 1:]
            S = ca.mtimes(J, Dinv_JT)
            # (A.1)-(A.2), lam as in (A.12): lam = S^-1 [J D^-1 (C dq + G - B u) - Jdot dq]
            lam = -ca.solve(S, ca.mtimes(J, Dinv_tau) + Jdot_dq)
            self.stance_dynamics_fun[leg] = fun(f"stance_dynamics_{leg}", [q, dq, u], ["q", "dq", "u"],
                                                [Dinv_tau + ca.mtimes(Dinv_JT, lam), lam], ["ddq", "lam"])
            # (A.3): D dq+ - J^T F = D dq-, J dq+ = 0  =>  F = -S^-1 J dq-, dq+ = dq- + D^-1 J^T F
            F = -ca.solve(S, ca.mtimes(J, dqp))
            self.impact_fun[leg] = fun(f"impact_{leg}", [q, dqp], ["q", "dq_minus"],
                                       [dqp + ca.mtimes(Dinv_JT, F), F], ["dq_plus", "F"])
            hip, knee = (COORDINATES.index(j) for j in _LEG_JOINTS[leg])
            self.stance_leg_angle_fun[leg] = fun(f"stance_leg_angle_{leg}", [q], ["q"],
                                                 [q[2] + q[hip] + 0.5 * q[knee]], ["qbar"])
        self.J_right_fun = self.J_fun["right"]
        self.J_left_fun = self.J_fun["left"]
        H = ca.DM(self.H_reset)
        self.reset_fun = fun("reset", [q, dq], ["q", "dq"], [ca.mtimes(H, q), ca.mtimes(H, dq)],
                             ["q_plus", "dq_plus"])
        for name in ("foot_position_fun", "foot_velocity_fun", "J_fun", "Jdot_dq_fun", "stance_dynamics_fun",
                     "impact_fun", "stance_leg_angle_fun"):
            setattr(self, name, MappingProxyType(getattr(self, name)))
        self._pinned = MappingProxyType({leg: PinnedRabbitModel(self, leg) for leg in LEGS})

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_toml(cls, path: str | Path = DEFAULT_TOML, reflected_rotor_inertia: bool = False) -> "RabbitModel":
        """Build the model from a robot description file.

        Parameters
        ----------
        path : str or pathlib.Path, optional
            Description file (default: ``models/robots/rabbit.toml``).
        reflected_rotor_inertia : bool, optional
            Add ``I_rotor * N^2`` to the joint diagonal of D (see the class docstring). Default False.

        Returns
        -------
        RabbitModel
        """
        return cls(RabbitParameters.from_toml(path), reflected_rotor_inertia=reflected_rotor_inertia)

    def casadi_functions(self) -> dict[str, ca.Function]:
        """All CasADi Functions of the floating and pinned models, by their (``rabbit_``-prefixed) names.

        Returns
        -------
        dict of str to casadi.Function
            Ready for ``casadi.CodeGenerator``.
        """
        out = {}
        for obj in (self, *self._pinned.values()):
            for value in vars(obj).values():
                for f in (value.values() if isinstance(value, Mapping) else [value]):
                    if isinstance(f, ca.Function):
                        out[f.name()] = f
        return out

    def pinned(self, stance: str) -> "PinnedRabbitModel":
        """The pinned-stance (5-DoF) model with the foot of ``stance`` fixed.

        Parameters
        ----------
        stance : {"right", "left"}
            Stance leg.

        Returns
        -------
        PinnedRabbitModel
        """
        return self._pinned[_check_leg(stance, "stance")]

    # ------------------------------------------------------------------ dynamics terms
    @_shared_arguments
    def mass_matrix(self, q) -> np.ndarray:
        r"""Mass matrix :math:`D(q)` of (A.1), :math:`T = \tfrac12 \dot q^T D(q) \dot q`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (7, 7)
            Symmetric positive definite; units kg (x, z rows/columns), kg m (mixed), kg m^2 (angles).
        """
        return _mat(self.D_fun(_check(q, (NQ,), "q")))

    @_shared_arguments
    def coriolis_matrix(self, q, dq) -> np.ndarray:
        r"""Christoffel (Coriolis/centrifugal) matrix :math:`C(q, \dot q)` of (A.1).

        .. math::

            C_{kj} = \sum_i \tfrac12 \left(\frac{\partial D_{kj}}{\partial q_i} + \frac{\partial D_{ki}}{\partial
            q_j} - \frac{\partial D_{ij}}{\partial q_k}\right) \dot q_i , \qquad \dot D - 2C = -(\dot D - 2C)^T

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (7, 7)
            Units kg/s (x, z rows/columns), kg m/s (mixed), kg m^2/s (angles), so that ``C dq`` is in N and N m.
        """
        return _mat(self.C_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def coriolis_vector(self, q, dq) -> np.ndarray:
        r"""Coriolis/centrifugal vector :math:`C(q,\dot q)\dot q`, from the Euler-Lagrange equations of T.

        .. math::

            C(q,\dot q)\dot q = \frac{\partial}{\partial q}\left(\frac{\partial T}{\partial \dot q}\right)\dot q
            - \frac{\partial T}{\partial q}

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (7,)
            Generalised forces, N (x, z) and N m (angles).
        """
        return _vec(self.Cdq_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def gravity_vector(self, q) -> np.ndarray:
        r"""Gravity vector :math:`G(q) = \partial V / \partial q`, :math:`V = \sum_i m_i g z_i`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (7,)
            Generalised forces, N (x, z) and N m (angles); ``G[1] = M g``.
        """
        return _vec(self.G_fun(_check(q, (NQ,), "q")))

    # ------------------------------------------------------------------ kinematics
    @_shared_arguments
    def foot_position(self, q, leg: str) -> np.ndarray:
        """World (x, z) position of the point foot of ``leg`` (0.4 m along the tibia's +z).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m.
        """
        return _vec(self.foot_position_fun[_check_leg(leg, "leg")](_check(q, (NQ,), "q")))

    @_shared_arguments
    def foot_velocity(self, q, dq, leg: str) -> np.ndarray:
        r"""World velocity of the foot of ``leg``, :math:`\dot p = J(q)\dot q`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m/s.
        """
        return _vec(self.foot_velocity_fun[_check_leg(leg, "leg")](_check(q, (NQ,), "q"),
                                                                    _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def contact_jacobian(self, q, leg: str) -> np.ndarray:
        r"""Contact Jacobian :math:`J(q) = \partial p_{foot} / \partial q` of ``leg`` (x and z rows).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2, 7)
            Dimensionless (x, z columns) and m (angle columns).
        """
        return _mat(self.J_fun[_check_leg(leg, "leg")](_check(q, (NQ,), "q")))

    @_shared_arguments
    def contact_jacobian_dot_times_dq(self, q, dq, leg: str) -> np.ndarray:
        r""":math:`\dot J(q,\dot q)\,\dot q` of ``leg``, the velocity-product term of (A.2).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m/s^2.
        """
        return _vec(self.Jdot_dq_fun[_check_leg(leg, "leg")](_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def com_position(self, q) -> np.ndarray:
        r"""Centre of mass :math:`p_{com} = \sum_i m_i r_i / M` in world (x, z).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m.
        """
        return _vec(self.com_fun(_check(q, (NQ,), "q")))

    @_shared_arguments
    def com_velocity(self, q, dq) -> np.ndarray:
        r"""Centre-of-mass velocity :math:`\dot p_{com} = J_{com}(q)\dot q`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m/s.
        """
        return _vec(self.com_velocity_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def stance_leg_angle(self, q, leg: str) -> float:
        r"""Absolute leg angle :math:`\bar q_{st} = \psi + q_{1} + \tfrac12 q_{2}` of (A.7) for ``leg``.

        With equal femur and tibia lengths it is the world angle of the hip-to-foot line in the link-angle
        convention of this model: :math:`\pi` for a vertical leg, :math:`\pi - \delta` with the foot ahead of the
        hip and :math:`\pi + \delta` behind it, so it increases as the hip moves forward over the stance foot.

        {parameters}
        leg : {"right", "left"}
            Leg whose hip and knee angles are used.

        Returns
        -------
        float
            rad.
        """
        return float(self.stance_leg_angle_fun[_check_leg(leg, "leg")](_check(q, (NQ,), "q")))

    # ------------------------------------------------------------------ energy and momentum
    @_shared_arguments
    def kinetic_energy(self, q, dq) -> float:
        r"""Kinetic energy :math:`T = \tfrac12 \dot q^T D(q) \dot q` (includes the rotor term when enabled).

        {parameters}

        Returns
        -------
        float
            J.
        """
        return float(self.kinetic_energy_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def potential_energy(self, q) -> float:
        r"""Gravitational potential :math:`V = \sum_i m_i g z_i`, zero at world z = 0.

        {parameters}

        Returns
        -------
        float
            J.
        """
        return float(self.potential_energy_fun(_check(q, (NQ,), "q")))

    @_shared_arguments
    def total_energy(self, q, dq) -> float:
        r"""Total mechanical energy :math:`E = T + V`.

        {parameters}

        Returns
        -------
        float
            J.
        """
        return float(self.energy_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq")))

    @_shared_arguments
    def angular_momentum(self, q, dq, point=(0.0, 0.0)) -> float:
        r"""Angular momentum about +y of the robot about a fixed world point :math:`p`.

        .. math::

            L_p = \sum_i I_i \omega_i + m_i \left[(z_i - p_z)\dot x_i - (x_i - p_x)\dot z_i\right]

        {parameters}
        point : array_like, shape (2,), optional
            World (x, z) of the reference point, m (default the origin).  Pass the CoM for the centroidal
            momentum, the stance foot for the ALIP ``L_y``.

        Returns
        -------
        float
            kg m^2/s; positive when the robot rotates forward (pitching +x at the top) about ``point``.
        """
        return float(self.angular_momentum_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq"),
                                               _check(point, (2,), "point")))

    # ------------------------------------------------------------------ forward dynamics
    @_shared_arguments
    def flight_dynamics(self, q, dq, u) -> np.ndarray:
        r"""Accelerations with no contact: :math:`\ddot q = D^{-1}(B u - C\dot q - G)`.

        {parameters}
        u : array_like, shape (4,)
            Joint torques, N m.

        Returns
        -------
        numpy.ndarray, shape (7,)
            m/s^2, rad/s^2.
        """
        return _vec(self.flight_dynamics_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq"),
                                             _check(u, (NU,), "u")))

    @_shared_arguments
    def stance_dynamics(self, q, dq, u, stance: str) -> tuple[np.ndarray, np.ndarray]:
        r"""Single-support accelerations and contact force, (A.1) with the constraint (A.2).

        .. math::

            \begin{bmatrix} D & -J^T \\ J & 0 \end{bmatrix}
            \begin{bmatrix} \ddot q \\ \lambda \end{bmatrix} =
            \begin{bmatrix} B u - C\dot q - G \\ -\dot J \dot q \end{bmatrix},
            \qquad \lambda = (J D^{-1} J^T)^{-1}\left[J D^{-1}(C\dot q + G - Bu) - \dot J\dot q\right]

        (the second form is the one written in (A.12)).  The contact is bilateral here: the sign of
        :math:`\lambda_z` and the friction cone are not enforced.

        {parameters}
        dq : array_like, shape (7,)
            Velocities (m/s, rad/s); the stance foot velocity should be zero.
        u : array_like, shape (4,)
            Joint torques, N m.
        stance : {"right", "left"}
            Stance leg.

        Returns
        -------
        ddq : numpy.ndarray, shape (7,)
            m/s^2, rad/s^2.
        lam : numpy.ndarray, shape (2,)
            Ground reaction force on the stance foot, world (x, z), N.
        """
        ddq, lam = self.stance_dynamics_fun[_check_leg(stance, "stance")](
            _check(q, (NQ,), "q"), _check(dq, (NQ,), "dq"), _check(u, (NU,), "u"))
        return _vec(ddq), _vec(lam)

    # ------------------------------------------------------------------ impact and reset
    def impact(self, q, dq_minus, new_stance: str) -> tuple[np.ndarray, np.ndarray]:
        r"""Inelastic impact of the foot of ``new_stance``, (A.3); the old stance foot is released.

        .. math::

            \begin{bmatrix} D(q) & -J^T(q) \\ J(q) & 0 \end{bmatrix}
            \begin{bmatrix} \dot q^+ \\ F \end{bmatrix} =
            \begin{bmatrix} D(q)\dot q^- \\ 0 \end{bmatrix}

        with :math:`J` the contact Jacobian of the new stance foot.  The configuration is continuous
        (:math:`q^+ = q^-`); the new stance foot has zero velocity afterwards, kinetic energy does not increase
        and the angular momentum about the impact point is conserved.  (The thesis prints :math:`J^T` in the
        lower-left block and calls the collision elastic; the map is the standard plastic one above.)
        Unilateral consistency (:math:`F_z \ge 0`, old stance foot lifting off) is not checked here.
        Solved by the range-space method, :math:`F = -(J D^{-1} J^T)^{-1} J \dot q^-`,
        :math:`\dot q^+ = \dot q^- + D^{-1} J^T F` (one LDL^T factorisation of D).

        Parameters
        ----------
        q : array_like, shape (7,)
            Pre-impact coordinates (m, rad).
        dq_minus : array_like, shape (7,)
            Pre-impact velocities (m/s, rad/s).
        new_stance : {"right", "left"}
            The leg whose foot strikes the ground.

        Returns
        -------
        dq_plus : numpy.ndarray, shape (7,)
            Post-impact velocities (m/s, rad/s), in the same (un-relabelled) coordinates.
        F : numpy.ndarray, shape (2,)
            Impulse on the new stance foot, world (x, z), N s.
        """
        dqp, F = self.impact_fun[_check_leg(new_stance, "new_stance")](
            _check(q, (NQ,), "q"), _check(dq_minus, (NQ,), "dq_minus"))
        return _vec(dqp), _vec(F)

    @_shared_arguments
    def reset(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        r"""Stance relabelling (A.4): swap the right and left leg coordinates.

        .. math::

            q^+ = H_{reset}\, q, \qquad \dot q^+ = H_{reset}\, \dot q

        (A.4) writes :math:`x^+ = [H_{reset} q^-; \dot q^+]`; the velocities must be relabelled too, as done
        here.  The hip position and pitch are unchanged.  Valid because the legs are identical
        (:attr:`RabbitParameters.is_symmetric`).

        {parameters}
        dq : array_like, shape (7,)
            Velocities (m/s, rad/s), normally the output of :meth:`impact`.

        Returns
        -------
        q_plus : numpy.ndarray, shape (7,)
        dq_plus : numpy.ndarray, shape (7,)
        """
        H = self.H_reset
        return H @ _check(q, (NQ,), "q"), H @ _check(dq, (NQ,), "dq")


# ----------------------------------------------------------------------------------------------------------------
# Pinned-stance model
# ----------------------------------------------------------------------------------------------------------------
class PinnedRabbitModel:
    r"""Pinned-stance (5-DoF) RABBIT model: the stance foot is a fixed pivot.

    Coordinates :math:`q_5 = [\psi, q_{1R}, q_{2R}, q_{1L}, q_{2L}]` (:data:`PINNED_COORDINATES`, the floating
    coordinates without the hip position).  With the stance foot at :math:`p_{st}` the hip is

    .. math::

        [x, z]^T = p_{st} - r_{st}(q_5), \qquad [\dot x, \dot z]^T = -\frac{\partial r_{st}}{\partial q_5}\dot q_5 ,

    where :math:`r_{st}` is the stance foot relative to the hip.  The dynamics

    .. math::

        D_5(q_5)\ddot q_5 + C_5(q_5,\dot q_5)\dot q_5 + G_5(q_5) = B_5 u, \qquad B_5 = [0_{1\times4}; I_4],

    are derived from their own Lagrangian (link kinematics with the hip expressed as above), not by projecting
    the floating model, so that comparing the two is a check of both.  :math:`D_5, C_5, G_5` do not depend on
    :math:`p_{st}`; the potential is referenced to the stance foot height.

    Obtain instances from :meth:`RabbitModel.pinned`.

    Parameters
    ----------
    floating : RabbitModel
        The floating-base model (its parameters and rotor option are reused).
    stance : {"right", "left"}
        The pinned leg.

    Attributes
    ----------
    stance : str
    B : numpy.ndarray, shape (5, 4)
    D_fun, C_fun, Cdq_fun, G_fun : casadi.Function
        ``D5(q5)``, ``C5(q5, dq5)``, ``Cdq5(q5, dq5)``, ``G5(q5)``.
    dynamics_fun : casadi.Function
        ``(ddq5, lam)(q5, dq5, u)``: accelerations and ground reaction force on the stance foot (N).
    to_floating_fun : casadi.Function
        ``(q, dq)(q5, dq5, p_st)``.
    from_floating_fun : casadi.Function
        ``(q5, dq5, p_st)(q, dq)``.
    swing_foot_position_fun, swing_foot_velocity_fun : casadi.Function
        Swing foot relative to the stance foot, ``p(q5)`` and ``v(q5, dq5)``, (2,).
    energy_fun : casadi.Function
        ``E(q5, dq5)``, J, potential zero at the stance foot height.
    impact_reset_fun : casadi.Function
        ``(q5_plus, dq5_plus, F)(q5, dq5_minus)``: (A.3) at swing-foot touchdown followed by (A.4), so the new
        stance leg is again called ``stance``.
    """

    def __init__(self, floating: RabbitModel, stance: str):
        params = floating.params
        self.stance = _check_leg(stance, "stance")
        swing = LEGS[1 - LEGS.index(stance)]
        self.B = np.vstack([np.zeros((1, NU)), np.eye(NU)])
        q5 = ca.SX.sym("q5", NQ_PINNED)
        dq5 = ca.SX.sym("dq5", NQ_PINNED)
        u = ca.SX.sym("u", NU)
        angles = {name: q5[i] for i, name in enumerate(PINNED_COORDINATES) if i >= 1}

        # Stance foot relative to the hip, from the kinematics with the hip at the origin.
        rel = _frames(params, ca.DM.zeros(2), q5[0], angles)
        body, local = params.contacts[stance]
        r_st = _point(rel, body, local)
        hip = -r_st
        frames = _frames(params, hip, q5[0], angles)
        lag = _Lagrangian(params, q5, dq5, frames, floating.rotor_diagonal[2:])

        def fun(name, ins, in_names, outs, out_names):
            return ca.Function(f"rabbit_pinned_{stance}_" + name, ins, outs, in_names, out_names, _FUN_OPTS)

        self.D_fun = fun("D", [q5], ["q5"], [lag.D], ["D5"])
        self.C_fun = fun("C", [q5, dq5], ["q5", "dq5"], [lag.C], ["C5"])
        self.Cdq_fun = fun("Cdq", [q5, dq5], ["q5", "dq5"], [lag.Cdq], ["Cdq5"])
        self.G_fun = fun("G", [q5], ["q5"], [lag.G], ["G5"])
        self.energy_fun = fun("energy", [q5, dq5], ["q5", "dq5"], [lag.T + lag.V], ["E"])
        ddq5 = _spd_solve(lag.D, ca.mtimes(ca.DM(self.B), u) - lag.Cdq - lag.G)
        # Ground reaction from Newton's law for the whole robot: lam = M (a_com + g e_z).
        a_com = ca.jtimes(ca.jtimes(lag.com, q5, dq5), ca.vertcat(q5, dq5), ca.vertcat(dq5, ddq5))
        lam = params.total_mass * (a_com + ca.DM([0.0, params.gravity]))
        self.dynamics_fun = fun("dynamics", [q5, dq5, u], ["q5", "dq5", "u"], [ddq5, lam], ["ddq5", "lam"])

        p_st = ca.SX.sym("p_st", 2)
        v_hip = ca.jtimes(hip, q5, dq5)
        q7 = ca.vertcat(p_st + hip, q5)
        dq7 = ca.vertcat(v_hip, dq5)
        self.to_floating_fun = fun("to_floating", [q5, dq5, p_st], ["q5", "dq5", "p_st"], [q7, dq7], ["q", "dq"])
        q = ca.SX.sym("q", NQ)
        dq = ca.SX.sym("dq", NQ)
        self.from_floating_fun = fun(
            "from_floating", [q, dq], ["q", "dq"],
            [q[2:], dq[2:], floating.foot_position_fun[stance](q)], ["q5", "dq5", "p_st"])
        sw_body, sw_local = params.contacts[swing]
        p_sw = _point(frames, sw_body, sw_local)
        self.swing_foot_position_fun = fun("swing_foot_position", [q5], ["q5"], [p_sw], ["p"])
        self.swing_foot_velocity_fun = fun("swing_foot_velocity", [q5, dq5], ["q5", "dq5"],
                                           [ca.jtimes(p_sw, q5, dq5)], ["v"])
        qa, dqa = self.to_floating_fun(q5, dq5, ca.DM.zeros(2))
        dq_plus, F = floating.impact_fun[swing](qa, dqa)
        qr, dqr = floating.reset_fun(qa, dq_plus)
        self.impact_reset_fun = fun("impact_reset", [q5, dq5], ["q5", "dq5_minus"], [qr[2:], dqr[2:], F],
                                    ["q5_plus", "dq5_plus", "F"])

    @_shared_arguments
    def mass_matrix(self, q5) -> np.ndarray:
        r"""Pinned mass matrix :math:`D_5(q_5)`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (5, 5)
            kg m^2.
        """
        return _mat(self.D_fun(_check(q5, (NQ_PINNED,), "q5")))

    @_shared_arguments
    def coriolis_matrix(self, q5, dq5) -> np.ndarray:
        r"""Pinned Christoffel matrix :math:`C_5(q_5, \dot q_5)` (:math:`\dot D_5 - 2C_5` skew-symmetric).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (5, 5)
            kg m^2/s.
        """
        return _mat(self.C_fun(_check(q5, (NQ_PINNED,), "q5"), _check(dq5, (NQ_PINNED,), "dq5")))

    @_shared_arguments
    def coriolis_vector(self, q5, dq5) -> np.ndarray:
        r"""Pinned Coriolis/centrifugal vector :math:`C_5\dot q_5`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (5,)
            N m.
        """
        return _vec(self.Cdq_fun(_check(q5, (NQ_PINNED,), "q5"), _check(dq5, (NQ_PINNED,), "dq5")))

    @_shared_arguments
    def gravity_vector(self, q5) -> np.ndarray:
        r"""Pinned gravity vector :math:`G_5 = \partial V / \partial q_5`.

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (5,)
            N m.
        """
        return _vec(self.G_fun(_check(q5, (NQ_PINNED,), "q5")))

    @_shared_arguments
    def dynamics(self, q5, dq5, u) -> tuple[np.ndarray, np.ndarray]:
        r"""Pinned accelerations and the stance-foot ground reaction force.

        .. math::

            \ddot q_5 = D_5^{-1}(B_5 u - C_5\dot q_5 - G_5), \qquad \lambda = M(\ddot p_{com} + g\,e_z)

        {parameters}
        u : array_like, shape (4,)
            Joint torques, N m.

        Returns
        -------
        ddq5 : numpy.ndarray, shape (5,)
            rad/s^2.
        lam : numpy.ndarray, shape (2,)
            Force of the ground on the stance foot, world (x, z), N.
        """
        ddq5, lam = self.dynamics_fun(_check(q5, (NQ_PINNED,), "q5"), _check(dq5, (NQ_PINNED,), "dq5"),
                                      _check(u, (NU,), "u"))
        return _vec(ddq5), _vec(lam)

    @_shared_arguments
    def to_floating(self, q5, dq5, p_st=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        r"""Floating coordinates of a pinned state: :math:`[x,z] = p_{st} - r_{st}(q_5)`.

        {parameters}
        p_st : array_like, shape (2,), optional
            World (x, z) of the stance foot, m (default the origin).

        Returns
        -------
        q : numpy.ndarray, shape (7,)
        dq : numpy.ndarray, shape (7,)
            The stance foot velocity of ``(q, dq)`` is zero.
        """
        q, dq = self.to_floating_fun(_check(q5, (NQ_PINNED,), "q5"), _check(dq5, (NQ_PINNED,), "dq5"),
                                     _check(p_st, (2,), "p_st"))
        return _vec(q), _vec(dq)

    @_shared_arguments
    def from_floating(self, q, dq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pinned coordinates of a floating state, and the stance foot position.

        The hip velocity is dropped, so the result is exact only if the stance foot velocity of ``(q, dq)`` is
        zero.

        {parameters}

        Returns
        -------
        q5 : numpy.ndarray, shape (5,)
        dq5 : numpy.ndarray, shape (5,)
        p_st : numpy.ndarray, shape (2,)
            World (x, z) of the stance foot, m.
        """
        q5, dq5, p = self.from_floating_fun(_check(q, (NQ,), "q"), _check(dq, (NQ,), "dq"))
        return _vec(q5), _vec(dq5), _vec(p)

    @_shared_arguments
    def swing_foot_position(self, q5) -> np.ndarray:
        """Swing foot position relative to the stance foot, world (x, z).

        {parameters}

        Returns
        -------
        numpy.ndarray, shape (2,)
            m; ``[1]`` is the swing foot height above the stance foot (the touchdown guard on flat ground).
        """
        return _vec(self.swing_foot_position_fun(_check(q5, (NQ_PINNED,), "q5")))

    @_shared_arguments
    def total_energy(self, q5, dq5) -> float:
        """Total energy ``T + V`` with the potential zero at the stance foot height.

        {parameters}

        Returns
        -------
        float
            J.
        """
        return float(self.energy_fun(_check(q5, (NQ_PINNED,), "q5"), _check(dq5, (NQ_PINNED,), "dq5")))

    def impact_reset(self, q5, dq5_minus) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""Swing-foot touchdown: impact (A.3) on the floating model, then relabelling (A.4).

        .. math::

            (q_5^+, \dot q_5^+) = \Delta(q_5, \dot q_5^-): \quad (q, \dot q^-) = \Phi(q_5, \dot q_5^-),\;
            \dot q^+ = \text{(A.3)},\; (q_5^+, \dot q_5^+) = \Phi^{-1}(H_{reset} q, H_{reset}\dot q^+)

        After the reset the new stance leg carries the label ``stance`` again, so the result is a state of this
        same pinned model.

        Parameters
        ----------
        q5 : array_like, shape (5,)
            Pre-impact pinned coordinates, rad.
        dq5_minus : array_like, shape (5,)
            Pre-impact pinned velocities, rad/s.

        Returns
        -------
        q5_plus : numpy.ndarray, shape (5,)
        dq5_plus : numpy.ndarray, shape (5,)
        F : numpy.ndarray, shape (2,)
            Impulse on the striking foot, world (x, z), N s.
        """
        q5p, dq5p, F = self.impact_reset_fun(_check(q5, (NQ_PINNED,), "q5"),
                                             _check(dq5_minus, (NQ_PINNED,), "dq5_minus"))
        return _vec(q5p), _vec(dq5p), _vec(F)
