r"""Digit's toe linkage: the map from a desired foot orientation (toe pitch and roll, relative to the tarsus) to
the two toe motor positions, and back, from the robot file's own closed-chain kinematics.

Gibson (2023), Sect. 4.4: "Each toe has two linear actuators that modify their relative pitch and roll. A
data-based quadratic nonlinear regression algorithm maps desired orientation values to motor position values".
In the robot file (``models/robots/digit.toml``) each toe motor is a crank (``<leg>-toe-a``, ``<leg>-toe-b``,
revolute on the tarsus) carrying a rod on a ball joint (``<leg>-toe-a-rod``, ``<leg>-toe-b-rod``) whose far end
is tied to the foot (``<leg>-toe-roll``, after the ``toe-pitch`` and ``toe-roll`` hinges) by a point loop.

The loop of rod ``j`` closes exactly when the foot anchor ``a_j`` (``point_a`` on the foot) lies at the rod length
from the ball centre ``c_j`` (the rod body's origin on the crank), both in the tarsus frame:

.. math::

    g_j(\theta_p, \theta_r, m_j) = |a_j(\theta_p, \theta_r) - c_j(m_j)|^2 - L_j^2 = 0, \qquad
    L_j = |\mathtt{point\_b}_j|,

because the ball joint then turns the rod so that its ``point_b`` meets ``a_j`` (:func:`rod_quaternion`; the spin
of the rod about its own axis is free and is set to the smallest rotation from the reference pose). So

- the **forward map** (desired toe pitch and roll -> motors) is one scalar Newton solve per motor, each motor
  appearing in its own rod's equation only;
- the **inverse** (motors -> toe pitch and roll) is a 2 x 2 Newton solve of :math:`g_a = g_b = 0`.

Both start on the branch of the reference pose (every joint 0, where the source model's loops close) and are
solved to :data:`NEWTON_TOL` (m^2); inputs or results outside the robot file's joint ranges, and Newton failures,
raise :class:`ToeLinkageError`. :meth:`ToeLinkage.fit_quadratic` fits the
thesis' quadratic regression ``m = c^T [1, p, r, p^2, p r, r^2]`` to the exact map over a box of toe angles and
reports its largest error there (tests/test_walking_digit_toe.py bounds it); :meth:`ToeLinkage.motor_function`
refines it by two unrolled Newton steps into a CasADi function (exact to 1e-13 rad, generated to C like the
rest of the kinematics).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .kinematics import Kinematics
from .mjcf import quat_to_matrix

__all__ = ["ToeLinkage", "ToeLinkageError", "QuadraticToeMap", "rod_quaternion", "NEWTON_TOL"]

#: Newton tolerance on |g_j| (m^2): |a - c| - L below ~1e-14 m for L ~ 0.3 m.
NEWTON_TOL = 1e-15
NEWTON_MAX_ITERATIONS = 30


class ToeLinkageError(ValueError):
    """The toe linkage has no solution (Newton did not converge: the toe angles or motor positions are out of
    the linkage's reach); the message names the leg, the inputs and the residual."""


def _quat_from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (w, x, y, z) that turns the direction of ``a`` into that of ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    w = 1.0 + float(a @ b)
    v = np.cross(a, b)
    if w < 1e-12:  # opposite: any axis perpendicular to a
        v = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        w = 0.0
    qt = np.concatenate([[w], v])
    return qt / np.linalg.norm(qt)


def rod_quaternion(R_tf: np.ndarray, point_b: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The ball-joint quaternion (w, x, y, z) that points the rod's far end ``point_b`` (rod frame) along
    ``direction`` (tarsus frame), given the rotation ``R_tf`` of the ball joint's parent-side frame in the tarsus
    frame: ``R_tf R(Q) point_b`` is parallel to ``direction``; the smallest such rotation (no spin)."""
    return _quat_from_two_vectors(np.asarray(point_b, float), R_tf.T @ np.asarray(direction, float))


@dataclass(frozen=True)
class QuadraticToeMap:
    """The regression ``[m_a, m_b] = C^T phi(p, r)``, ``phi = [1, p, r, p^2, p r, r^2]`` (Sect. 4.4), fitted to
    the exact map over ``pitch_range`` x ``roll_range`` (rad); ``max_error`` (rad) is its largest deviation from
    the exact map on the fitting grid and on a grid twice as fine."""

    coefficients: np.ndarray  # (6 x 2): column 0 motor a, column 1 motor b
    pitch_range: tuple
    roll_range: tuple
    max_error: float

    @staticmethod
    def features(pitch, roll) -> np.ndarray:
        p, r = np.asarray(pitch, float), np.asarray(roll, float)
        return np.stack([np.ones_like(p), p, r, p * p, p * r, r * r], axis=-1)

    def motors(self, pitch: float, roll: float) -> np.ndarray:
        """(m_a, m_b) rad from the regression."""
        return self.features(pitch, roll) @ self.coefficients


class ToeLinkage:
    """The two toe linkages (one per leg) of a robot file with Digit's toe layout.

    Parameters
    ----------
    robot : str or Kinematics
        Robot name (``"digit"``) or its :class:`models.kinematics.Kinematics`.
    legs : sequence of str
        Leg prefixes (``"left"``, ``"right"``).
    tarsus, pitch, roll : str
        Body / joint suffixes: the frame the toe angles are relative to, the toe pitch and toe roll joints (the
        foot body is the roll joint's body).
    motors, rods : sequence of two str
        Joint suffixes of the two motor cranks and of their rods (ball joints), in the same order.
    """

    def __init__(self, robot="digit", legs=("left", "right"), tarsus="tarsus", pitch="toe-pitch", roll="toe-roll",
                 motors=("toe-a", "toe-b"), rods=("toe-a-rod", "toe-b-rod")):
        self.k = robot if isinstance(robot, Kinematics) else Kinematics(robot)
        d = self.k.data
        self.legs = tuple(legs)
        self.names = {"tarsus": tarsus, "pitch": pitch, "roll": roll, "motors": tuple(motors), "rods": tuple(rods)}
        coords = self.k.coordinate_names
        q0 = np.zeros(self.k.nq)
        for i, n in enumerate(coords):  # the reference pose: joints 0, unit quaternions
            if n == "qw" or n.endswith(":qw"):
                q0[i] = 1.0
        self.q_reference = q0
        self._g, self._dg, self._frames = {}, {}, {}
        self.rod_point, self.rod_length = {}, {}
        loops = {lp.body_b: lp for lp in d.loops}  # rod body -> its loop
        for leg in self.legs:
            foot = d.body_of_joint(f"{leg}-{roll}").name
            tb = d.body_of_joint(f"{leg}-{tarsus}").name
            s = ca.SX.sym("s", 4)  # pitch, roll, m_a, m_b
            q = ca.SX(ca.DM(q0))
            for j, n in enumerate((f"{leg}-{pitch}", f"{leg}-{roll}", f"{leg}-{motors[0]}", f"{leg}-{motors[1]}")):
                if n not in coords:
                    raise KeyError(f"{d.source}: no coordinate '{n}'. Valid names: {coords}")
                q[coords.index(n)] = s[j]
            Rt, pt = self.k.rotation(tb), self.k.position(tb)
            g, frames = [], []
            for rod in rods:
                rod_body = d.body_of_joint(f"{leg}-{rod}")
                lp = loops.get(rod_body.name)
                if lp is None or lp.body_a != foot:
                    raise KeyError(f"{d.source}: no [[loop]] ties rod '{rod_body.name}' to the foot '{foot}'")
                a = Rt.T @ (self.k.position(foot, lp.point_a) - pt)           # foot anchor, tarsus frame
                c = Rt.T @ (self.k.position(rod_body.name) - pt)               # ball centre, tarsus frame
                # the rod's parent-side frame F in the tarsus frame (the rod rotation at its identity quaternion)
                R_tf = Rt.T @ self.k.rotation(rod_body.parent) @ ca.DM(quat_to_matrix(rod_body.quat))
                L = float(np.linalg.norm(lp.point_b))
                self.rod_point[(leg, rod)] = np.asarray(lp.point_b, float)
                self.rod_length[(leg, rod)] = L
                g.append(ca.sumsqr(a - c) - L * L)
                frames += [a, c, R_tf]
            f_q = ca.Function("f", [self.k.q], [ca.vertcat(*g)] + frames)
            out = f_q.call([q])
            gv = out[0]
            self._g[leg] = ca.Function(f"toe_g_{leg}", [s], [gv])
            self._dg[leg] = ca.Function(f"toe_dg_{leg}", [s], [ca.jacobian(gv, s)])
            self._frames[leg] = ca.Function(f"toe_frames_{leg}", [s], out[1:])

    # ------------------------------------------------------------------------------------------ residuals
    def residual(self, leg: str, pitch: float, roll: float, m_a: float, m_b: float) -> np.ndarray:
        """(g_a, g_b) (m^2) of the module docstring: zero when both rods reach their foot anchors."""
        return np.array(self._g[leg]([pitch, roll, m_a, m_b])).ravel()

    def _jac(self, leg, x) -> np.ndarray:
        return np.array(self._dg[leg](x))

    # ------------------------------------------------------------------------------------------ the maps
    def motors(self, leg: str, pitch: float, roll: float, guess=(0.0, 0.0)) -> np.ndarray:
        """Motor positions (m_a, m_b) (rad) that give the foot the toe ``pitch`` and ``roll`` (rad, relative to the
        tarsus): Newton on each g_j(m_j) from ``guess`` (default the reference pose's branch)."""
        self._check_range(leg, (self.names["pitch"], self.names["roll"]), (pitch, roll), "toe angle")
        x = np.array([pitch, roll, *guess], float)
        for j in range(2):
            for _ in range(NEWTON_MAX_ITERATIONS):
                gj = self.residual(leg, *x)[j]
                if abs(gj) < NEWTON_TOL:
                    break
                x[2 + j] -= gj / self._jac(leg, x)[j, 2 + j]
            else:
                raise ToeLinkageError(f"toe linkage {leg}: no motor position reaches toe pitch {pitch!r}, roll "
                                      f"{roll!r} rad (motor {j}: |g| = {abs(gj):.3g} m^2 after "
                                      f"{NEWTON_MAX_ITERATIONS} Newton steps)")
        self._check_range(leg, self.names["motors"], x[2:], f"motor position for toe pitch {pitch!r}, roll {roll!r}")
        return x[2:].copy()

    def _check_range(self, leg, joints, values, what):
        """Raise ToeLinkageError if a value lies outside its joint's ``joint_range`` in the robot file."""
        for j, v in zip(joints, values):
            rng = self.k.data.body_of_joint(f"{leg}-{j}").range
            if rng is not None and not rng[0] <= v <= rng[1]:
                raise ToeLinkageError(f"toe linkage {leg}: {what}: '{leg}-{j}' = {float(v)!r} rad is outside its "
                                      f"joint range [{rng[0]:.4f}, {rng[1]:.4f}] rad")

    def toe_angles(self, leg: str, m_a: float, m_b: float, guess=(0.0, 0.0)) -> np.ndarray:
        """Toe (pitch, roll) (rad, relative to the tarsus) at the motor positions (m_a, m_b): 2 x 2 Newton on
        g_a = g_b = 0 from ``guess``."""
        x = np.array([*guess, m_a, m_b], float)
        for _ in range(NEWTON_MAX_ITERATIONS):
            g = self.residual(leg, *x)
            if np.max(np.abs(g)) < NEWTON_TOL:
                self._check_range(leg, (self.names["pitch"], self.names["roll"]), x[:2],
                                  f"toe angle at motors ({m_a!r}, {m_b!r})")
                return x[:2].copy()
            x[:2] -= np.linalg.solve(self._jac(leg, x)[:, :2], g)
        raise ToeLinkageError(f"toe linkage {leg}: motors ({m_a!r}, {m_b!r}) rad give no toe orientation "
                              f"(|g| = {np.max(np.abs(g)):.3g} m^2 after {NEWTON_MAX_ITERATIONS} Newton steps)")

    def motor_jacobian(self, leg: str, pitch: float, roll: float, m_a: float, m_b: float) -> np.ndarray:
        """d(m_a, m_b)/d(pitch, roll) (2 x 2) on the closed linkage (implicit function theorem): the map of
        toe angle rates to motor rates, for the PD's velocity targets."""
        J = self._jac(leg, np.array([pitch, roll, m_a, m_b], float))
        return -np.linalg.solve(J[:, 2:], J[:, :2])

    def close(self, q, leg: str) -> np.ndarray:
        """``q`` (plant coordinates) with the leg's two motors and rod quaternions set so that every toe loop
        closes at the leg's toe pitch and roll in ``q``."""
        q = np.array(q, float)
        names = self.k.coordinate_names
        nm = self.names
        pitch, roll = q[names.index(f"{leg}-{nm['pitch']}")], q[names.index(f"{leg}-{nm['roll']}")]
        guess = tuple(q[names.index(f"{leg}-{m}")] for m in nm["motors"])
        m = self.motors(leg, pitch, roll, guess if np.all(np.isfinite(guess)) else (0.0, 0.0))
        for j, motor in enumerate(nm["motors"]):
            q[names.index(f"{leg}-{motor}")] = m[j]
        fr = [np.array(v) for v in self._frames[leg]([pitch, roll, *m])]
        for j, rod in enumerate(nm["rods"]):
            a, c, R_tf = fr[3 * j].ravel(), fr[3 * j + 1].ravel(), fr[3 * j + 2]
            i = names.index(f"{leg}-{rod}:qw")
            q[i:i + 4] = rod_quaternion(R_tf, self.rod_point[(leg, rod)], a - c)
        return q

    def motor_function(self, leg: str, fit: QuadraticToeMap, iterations: int = 2) -> ca.Function:
        """A CasADi function ``digit_toe_motors_<leg>`` of ``angles`` = (pitch, roll) giving ``motors`` = (m_a, m_b):
        the regression ``fit`` as first guess, then ``iterations`` Newton steps on each g_j, unrolled (no loop, no
        branch), so that it generates to plain C with the rest of the law's kinematics
        (:meth:`models.kinematics.Kinematics.generate_c`). Two steps from the regression's 2e-3 rad reach the exact
        map to 1e-13 rad on the walking box (tests/test_walking_digit_toe.py); outside the fitted box it is not
        checked."""
        a = ca.SX.sym("angles", 2)
        phi = ca.vertcat(1, a[0], a[1], a[0] ** 2, a[0] * a[1], a[1] ** 2)
        m = ca.mtimes(ca.DM(np.asarray(fit.coefficients, float).T), phi)
        m = [m[0], m[1]]
        for _ in range(iterations):
            for j in range(2):
                x = ca.vertcat(a[0], a[1], m[0], m[1])
                m[j] = m[j] - self._g[leg](x)[j] / self._dg[leg](x)[j, 2 + j]
        return ca.Function(f"digit_toe_motors_{leg}", [a], [ca.vertcat(*m)], ["angles"], ["motors"])

    def fit_quadratic(self, leg: str, pitch_range, roll_range, n: int = 11) -> QuadraticToeMap:
        """The quadratic regression of Sect. 4.4 fitted (least squares) to the exact map on an ``n`` x ``n`` grid
        of ``pitch_range`` x ``roll_range`` (rad); its ``max_error`` is taken on that grid and one twice as
        fine."""
        def grid(m):
            P, R = np.meshgrid(np.linspace(*pitch_range, m), np.linspace(*roll_range, m))
            return P.ravel(), R.ravel()

        def exact(P, R):
            out, guess = [], (0.0, 0.0)
            for p, r in zip(P, R):
                guess = tuple(self.motors(leg, p, r, guess))
                out.append(guess)
            return np.array(out)

        P, R = grid(n)
        M = exact(P, R)
        C = np.linalg.lstsq(QuadraticToeMap.features(P, R), M, rcond=None)[0]
        P2, R2 = grid(2 * n - 1)
        err = np.max(np.abs(QuadraticToeMap.features(P2, R2) @ C - exact(P2, R2)))
        return QuadraticToeMap(coefficients=C, pitch_range=tuple(pitch_range), roll_range=tuple(roll_range),
                               max_error=float(err))


