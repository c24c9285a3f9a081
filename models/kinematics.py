r"""Symbolic kinematics (CasADi SX) of a robot file: body poses, point and CoM Jacobians, angular momentum,
closed-chain loops and the map from speeds to coordinate rates, for code generation to C.

One job: the kinematic tree of ``models/robots/<name>.toml`` (read by :func:`models.robot_file.read_robot_file`)
as expressions of the plant's coordinates ``q`` (nq) and speeds ``u`` (nu), in the plant's order and with the
plant's conventions (docs/plant.md "3D robots"), so that controllers can generate their kinematics to C
(no Python or Simbody at run time).

Frames (docs/robots.md). A joint of coordinate :math:`q_j` places its child frame in the parent frame at

.. math::

    R_{PC} = R(\mathtt{joint\_quat\_wxyz})\,\mathrm{Rot}(a, q_j), \qquad p_{PC} = \mathtt{joint\_origin}

(revolute, axis ``a`` in the child frame); prismatic: :math:`R_{PC} = R_0`, :math:`p_{PC} = o + R_0 a q_j`;
ball: the joint quaternion :math:`Q` replaces :math:`\mathrm{Rot}(a, q_j)`; fixed: :math:`R_{PC} = R_0`.
Base: ``free`` = quaternion (w, x, y, z) and origin in the world; ``planar`` = (x, z, pitch about +y);
``fixed`` = the world frame.

Speeds (the plant's ``u``): free base ``wx, wy, wz, vx, vy, vz`` = angular velocity and origin velocity, both in
the WORLD frame; planar base the rates of (x, z, pitch); 1-DoF joints their rates; a ball joint ``j:wx..wz`` the
angular velocity of the child relative to the parent expressed in the joint's parent-side frame F
(:math:`R_{WF} = R_{WP} R_0`). The Jacobians are built geometrically from these speeds, so
:math:`v = J(q)\,u` without any quaternion derivative; :meth:`Kinematics.qdot` gives :math:`\dot q = N(q)\,u`:

.. math::

    \dot Q = \tfrac12 \begin{bmatrix} 0 \\ \omega \end{bmatrix} \otimes Q
    \quad\text{(free base: } \omega \text{ in the world; ball: the relative angular velocity in F)}.

Quaternions enter the rotation matrices divided by their squared norm, so a slightly non-unit quaternion gives
the rotation of the normalised one (as Simbody does).
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from .mjcf import quat_to_matrix
from .robot_file import BASE_COORDINATES, JOINT_NQ, RobotData, read_robot_file

__all__ = ["Kinematics", "quaternion_rate", "rotation_of_quaternion", "skew"]

#: Speed names of each base type, plant order.
BASE_SPEEDS = {"free": ["wx", "wy", "wz", "vx", "vy", "vz"], "planar": ["x", "z", "pitch"], "fixed": []}
#: Joint types and their numbers of speeds (nu).
JOINT_NU = {"revolute": 1, "prismatic": 1, "ball": 3, "fixed": 0}


def rotation_of_quaternion(Q) -> ca.SX:
    """Rotation matrix (3 x 3 SX) of the quaternion ``Q`` = (w, x, y, z), exact for any non-zero norm (the
    homogeneous form divided by :math:`|Q|^2`)."""
    w, x, y, z = Q[0], Q[1], Q[2], Q[3]
    n2 = w * w + x * x + y * y + z * z
    R = ca.vertcat(ca.horzcat(w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)),
                   ca.horzcat(2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)),
                   ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z))
    return R / n2


def quaternion_rate(Q, w) -> ca.SX:
    r""":math:`\dot Q = \frac12 [0; \omega] \otimes Q` (4 SX): the rate of the quaternion ``Q`` (w, x, y, z) of a
    frame turning at ``w`` (3), ``w`` expressed in the frame that ``Q`` rotates into (the world for the base)."""
    q0, v = Q[0], ca.vertcat(Q[1], Q[2], Q[3])
    w = ca.vertcat(w[0], w[1], w[2])
    return 0.5 * ca.vertcat(-ca.dot(w, v), q0 * w + ca.cross(w, v))


def skew(v) -> ca.SX:
    """The cross-product matrix (3 x 3 SX) of a 3-vector: skew(a) b = a x b."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _axis_rotation(axis: np.ndarray, angle) -> ca.SX:
    """Rodrigues' formula, numeric unit ``axis``, symbolic ``angle``."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.DM.eye(3) + ca.sin(angle) * ca.DM(K) + (1 - ca.cos(angle)) * ca.DM(K @ K)


def _column(n: int, k: int, v) -> ca.SX:
    """A 3 x n SX, zero (structurally) except column ``k`` = ``v``."""
    J = ca.SX(3, n)
    J[:, k] = v
    return J


class Kinematics:
    """Symbolic kinematics of one robot file.

    Parameters
    ----------
    robot : str or Path or RobotData
        A robot name in ``models/robots/`` (``"cassie"``), a path, or an already read :class:`RobotData`.

    Attributes
    ----------
    q, u : casadi.SX
        Coordinates (nq x 1) and speeds (nu x 1), the plant's order (``coordinate_names``, ``speed_names``).
    data : RobotData
        The robot file as read.
    """

    def __init__(self, robot):
        self.data: RobotData = robot if isinstance(robot, RobotData) else read_robot_file(robot)
        d = self.data
        self.coordinate_names: list[str] = list(d.coordinates)
        self.speed_names: list[str] = list(BASE_SPEEDS[d.base_type])
        for b in d.joints:
            self.speed_names += [b.joint] if JOINT_NQ[b.joint_type] == 1 else [f"{b.joint}:w{c}" for c in "xyz"]
        self.nq, self.nu = len(self.coordinate_names), len(self.speed_names)
        self.q = ca.SX.sym("q", self.nq)
        self.u = ca.SX.sym("u", self.nu)
        self.body_names = [b.name for b in d.bodies]
        self._functions: dict[str, ca.Function] = {}
        # Per body: world rotation R (3x3), origin p (3), angular velocity Jacobian Jw and origin velocity
        # Jacobian Jo (3 x nu).
        self._frames: dict[str, tuple[ca.SX, ca.SX, ca.SX, ca.SX]] = {}
        self._build()

    # ------------------------------------------------------------------------------------------ the tree
    def _build(self) -> None:
        d, q, n = self.data, self.q, self.nu
        iq = len(BASE_COORDINATES[d.base_type])  # the first joint coordinate and speed
        iu = len(BASE_SPEEDS[d.base_type])
        base = d.bodies[0]
        if d.base_type == "free":
            R, p = rotation_of_quaternion(q[0:4]), q[4:7]
            Jw = ca.horzcat(ca.SX.eye(3), ca.SX(3, n - 3))
            Jo = ca.horzcat(ca.SX(3, 3), ca.SX.eye(3), ca.SX(3, n - 6))
        elif d.base_type == "planar":  # (x, z, pitch): R = Rot(+y, pitch), origin (x, 0, z)
            R, p = _axis_rotation(np.array([0.0, 1.0, 0.0]), q[2]), ca.vertcat(q[0], 0, q[1])
            Jw = _column(n, 2, ca.DM([0, 1, 0]))
            Jo = _column(n, 0, ca.DM([1, 0, 0])) + _column(n, 1, ca.DM([0, 0, 1]))
        else:  # fixed
            R, p, Jw, Jo = ca.SX.eye(3), ca.SX(3, 1), ca.SX(3, n), ca.SX(3, n)
        self._frames[base.name] = (R, p, Jw, Jo)
        for b in d.bodies[1:]:
            Rp, pp, Jwp, Jop = self._frames[b.parent]
            RF = Rp @ ca.DM(quat_to_matrix(b.quat))  # the joint's parent-side frame F in the world (R_WP R_0)
            o = b.origin
            Jw = Jwp
            if b.joint_type == "revolute":
                R, p = RF @ _axis_rotation(b.axis, q[iq]), pp + Rp @ o
                Jw = Jwp + _column(n, iu, RF @ b.axis)
            elif b.joint_type == "prismatic":
                R, p = RF, pp + Rp @ o + RF @ b.axis * q[iq]
            elif b.joint_type == "ball":
                R, p = RF @ rotation_of_quaternion(q[iq:iq + 4]), pp + Rp @ o
                Jw = Jwp + ca.horzcat(ca.SX(3, iu), RF, ca.SX(3, n - iu - 3))
            else:  # fixed
                R, p = RF, pp + Rp @ o
            Jo = Jop - skew(p - pp) @ Jwp  # the parent's rotation carries the child origin
            if b.joint_type == "prismatic":
                Jo = Jo + _column(n, iu, RF @ b.axis)
            iq += JOINT_NQ[b.joint_type]
            iu += JOINT_NU[b.joint_type]
            self._frames[b.name] = (R, p, Jw, Jo)

    def _frame(self, body: str):
        try:
            return self._frames[body]
        except KeyError:
            raise KeyError(f"{self.data.source}: no body '{body}'. Valid names: {self.body_names}") from None

    # ------------------------------------------------------------------------------------------ points and bodies
    def rotation(self, body: str) -> ca.SX:
        """World rotation R_WB (3 x 3) of the body frame: v_world = R v_body."""
        return self._frame(body)[0]

    def position(self, body: str, point=(0.0, 0.0, 0.0)) -> ca.SX:
        """World position (3, m) of the body-fixed ``point`` (m, body frame; default the frame origin)."""
        R, p, _, _ = self._frame(body)
        return p + R @ ca.DM(np.asarray(point, float))

    def point_jacobian(self, body: str, point=(0.0, 0.0, 0.0)) -> ca.SX:
        """J (3 x nu): the world velocity of the body-fixed ``point`` is J u."""
        R, _, Jw, Jo = self._frame(body)
        return Jo - skew(R @ ca.DM(np.asarray(point, float))) @ Jw

    def angular_velocity_jacobian(self, body: str) -> ca.SX:
        """Jw (3 x nu): the body's angular velocity in the world is Jw u."""
        return self._frame(body)[2]

    def contact_point(self, name: str) -> tuple[str, np.ndarray]:
        """Body and point (body frame, m) of the ``[[contact]]`` ``name``: its sphere centre ``pos`` (the point
        the plant's ``contact_position`` and ``contact_jacobian`` use; the touching point is ``radius`` below)."""
        for c in self.data.contacts:
            if c.name == name:
                return c.body, np.array(c.pos, float)
        raise KeyError(f"{self.data.source}: no contact '{name}'. Valid names: {[c.name for c in self.data.contacts]}")

    def contact_position(self, name: str) -> ca.SX:
        """World position (3, m) of the contact sphere centre ``name``."""
        return self.position(*self.contact_point(name))

    def contact_jacobian(self, name: str) -> ca.SX:
        """World Jacobian (3 x nu) of the contact sphere centre ``name``."""
        return self.point_jacobian(*self.contact_point(name))

    # ------------------------------------------------------------------------------------------ mass
    @property
    def total_mass(self) -> float:
        return self.data.total_mass

    def com(self) -> ca.SX:
        """Whole-robot centre of mass (3, m, world)."""
        return sum(b.mass * self.position(b.name, b.com) for b in self.data.bodies) / self.total_mass

    def com_jacobian(self) -> ca.SX:
        """J_com (3 x nu): the CoM velocity is J_com u."""
        return sum(b.mass * self.point_jacobian(b.name, b.com) for b in self.data.bodies) / self.total_mass

    # ------------------------------------------------------------------------------------------ functions
    def function(self, name: str, outputs: dict, inputs: dict | None = None) -> ca.Function:
        """A ``casadi.Function`` ``name`` of the expressions ``outputs`` (name -> SX, densified: the generated C
        writes every entry, column-major).

        ``inputs`` (name -> SX symbol) defaults to ``{"q": k.q}``, plus ``"u": k.u`` when an output depends on
        ``u``. Functions are cached by name: a second call with the same name returns the first function (with
        other output names it is an error).
        """
        if name in self._functions:
            f = self._functions[name]
            if f.name_out() != list(outputs):
                raise ValueError(f"Kinematics.function: '{name}' already exists with outputs {f.name_out()}, "
                                 f"got {list(outputs)}; use another name")
            return f
        exprs = [ca.densify(ca.SX(v)) for v in outputs.values()]
        if inputs is None:
            inputs = {"q": self.q}
            if any(ca.depends_on(e, self.u) for e in exprs):
                inputs["u"] = self.u
        f = ca.Function(name, list(inputs.values()), exprs, list(inputs), list(outputs))
        self._functions[name] = f
        return f

    def angular_momentum(self, about=(0.0, 0.0, 0.0)) -> ca.SX:
        r"""Angular momentum (3, kg m^2/s, world) of the whole robot about the world point ``about`` (3: numbers
        or SX), a function of ``q`` and ``u``:

        .. math:: L = \sum_i (c_i - a) \times m_i \dot c_i + R_i I_i R_i^T \omega_i

        with the bodies' central inertias :math:`I_i` (body axes) and no rotor inertia, as the plant's
        ``angular_momentum``.
        """
        a = ca.vertcat(*[about[i] for i in range(3)])
        L = ca.SX.zeros(3)
        for b in self.data.bodies:
            R = self.rotation(b.name)
            c = self.position(b.name, b.com)
            v = self.point_jacobian(b.name, b.com) @ self.u
            w = self.angular_velocity_jacobian(b.name) @ self.u
            L += b.mass * ca.cross(c - a, v) + R @ (ca.DM(b.inertia_matrix()) @ (R.T @ w))
        return L

    # ------------------------------------------------------------------------------------------ loops
    def loop_residuals(self) -> ca.SX:
        """The closed-chain equations of the ``[[loop]]`` tables, in file order, as the plant writes them:
        ``point``: p_a - p_b (3 rows, m); ``distance``: |p_a - p_b| - length (1 row, m). Zero when closed."""
        rows = []
        for lp in self.data.loops:
            d = self.position(lp.body_a, lp.point_a) - self.position(lp.body_b, lp.point_b)
            rows.append(d if lp.kind == "point" else ca.norm_2(d) - lp.length)
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def loop_jacobian(self) -> ca.SX:
        """The rows of :meth:`loop_residuals` differentiated along the motion: d/dt residuals = J u (rows x nu);
        a distance row is e^T (J_a - J_b) with e the unit vector from p_b to p_a."""
        rows = []
        for lp in self.data.loops:
            J = self.point_jacobian(lp.body_a, lp.point_a) - self.point_jacobian(lp.body_b, lp.point_b)
            if lp.kind == "distance":
                d = self.position(lp.body_a, lp.point_a) - self.position(lp.body_b, lp.point_b)
                J = (d / ca.norm_2(d)).T @ J
            rows.append(J)
        return ca.vertcat(*rows) if rows else ca.SX(0, self.nu)

    # ------------------------------------------------------------------------------------------ qdot
    def qdot(self, q=None, u=None) -> ca.SX:
        r"""The coordinate rates :math:`\dot q = N(q) u` (nq): the free base's quaternion and the ball joints'
        quaternions by :func:`quaternion_rate`, every other coordinate at its speed. ``q``, ``u`` default to
        ``k.q``, ``k.u``."""
        q = self.q if q is None else q
        u = self.u if u is None else u
        if self.data.base_type == "free":
            rates = [quaternion_rate(q[0:4], u[0:3]), u[3:6]]
        else:
            rates = [u[0:len(BASE_SPEEDS[self.data.base_type])]]
        iq, iu = len(BASE_COORDINATES[self.data.base_type]), len(BASE_SPEEDS[self.data.base_type])
        for b in self.data.joints:
            rates.append(quaternion_rate(q[iq:iq + 4], u[iu:iu + 3]) if b.joint_type == "ball" else u[iu])
            iq, iu = iq + JOINT_NQ[b.joint_type], iu + JOINT_NU[b.joint_type]
        return ca.vertcat(*rates)

    def generate_c(self, functions, directory, prefix: str) -> tuple[Path, Path]:
        """Generate C for ``functions`` (from :meth:`function`): one file ``<directory>/<prefix>.c`` and its
        header ``<prefix>.h``, each function ``f`` as ``<prefix>_<f>`` with CasADi's calling convention
        (``int <prefix>_<f>(const double **arg, double **res, long long int *iw, double *w, int mem)``, work
        sizes from ``<prefix>_<f>_work``; dense column-major inputs and outputs in the function's order).
        Plain C99 with ``libm``: no Python or CasADi at run time. Returns the paths (.c, .h)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        cg = ca.CodeGenerator(f"{prefix}.c", {"with_header": True, "casadi_real": "double",
                                               "casadi_int": "long long int"})
        for f in functions:
            sx_in = f.sx_in()
            cg.add(ca.Function(f"{prefix}_{f.name()}", sx_in, f.call(sx_in), f.name_in(), f.name_out()))
        cg.generate(str(directory) + "/")
        return directory / f"{prefix}.c", directory / f"{prefix}.h"
