r"""Digit's inverse kinematics: Algorithm B.1 (the constrained IK of the legs) and the arms' pseudo-inverse IK.

Gibson (2023), Appendix B.2 and Sect. 4.4.

Legs (Algorithm B.1)
--------------------
Tasks: the CoM from each foot, :math:`x = [p_{CoM} - p_{L}; p_{CoM} - p_{R}]` (6; (B.1)'s :math:`p_{LT\to CoM},
p_{RT\to CoM}`; the foot point is the centre of the foot's sole contact points), in a frame given by the caller
(world by default, e.g. the heading frame). Unknowns: each leg's hip roll, hip pitch and knee (6). Every other
coordinate is held (the torso orientation, hip yaw, springs, toes, arms: tasks that are joint values already).
The closed chain (B.3), :math:`q_{knee} + q_{tarsus} = 0` with the springs rigid, is enforced with the measured
spring deflections kept (``chain_springs``, as the Cassie law does): :math:`q_{tarsus} = -q_{knee} - \sum
q_{spring}`, so a knee step moves the tarsus by minus the same amount and the knee's Jacobian column is
:math:`J_{knee} - J_{tarsus}` (B.6). Iteration (B.5) with :math:`J^\dagger = (J^T J)^{-1} J^T` (B.4):

.. math:: q_{k+1} = q_k - J^\dagger (f(q_k) - x^{des}),

at most ``iterations`` steps, stopping once every task error is at most ``tolerance`` (the printed loop
condition "while error <= eps" is read as "while error > eps"). Then :math:`\dot q = J^\dagger \dot x^{des}`.

Arms
----
Task: the hand point (``hand_point`` on ``hand_body``) relative to the torso, in the torso frame; unknowns the
arm's four joints (4.5). The 3 x 4 Jacobian is wide, so the pseudo-inverse is the minimum-norm one,
:math:`J^\dagger = J^T (J J^T)^{-1}` (the (B.4) form needs full column rank), iterated as (B.5).

The kinematics are CasADi functions of the robot file (``models.kinematics``), so the FMU can generate them to C.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.kinematics import Kinematics

__all__ = ["IKResult", "LegIK", "ArmIK", "pseudo_inverse_step"]


@dataclass
class IKResult:
    q: np.ndarray            # all coordinates (nq), the solved joints replaced
    qdot: np.ndarray         # rates of the solved joints (their order: ``joints``)
    joints: list             # the solved joints
    residual: float          # largest |task error| at q (m)
    iterations: int          # Newton steps taken
    converged: bool          # residual <= tolerance


def pseudo_inverse_step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    r"""``J^+ r``: :math:`(J^T J)^{-1} J^T r` (B.4) for a tall or square J, :math:`J^T (J J^T)^{-1} r` for a wide
    one (minimum norm). ``r`` may have several columns."""
    if J.shape[0] >= J.shape[1]:
        return np.linalg.solve(J.T @ J, J.T @ r)
    return J.T @ np.linalg.solve(J @ J.T, r)


class _Solver:
    """Shared Newton loop (B.5) over ``joints`` of a task function ``f(q) -> (x, J over the joints)``."""

    def __init__(self, kin: Kinematics, joints, iterations: int, tolerance: float):
        self.k = kin
        self.joints = list(joints)
        self.iq = [kin.coordinate_names.index(j) for j in self.joints]
        self.iu = [kin.speed_names.index(j) for j in self.joints]
        self.iterations, self.tolerance = int(iterations), float(tolerance)

    def _solve(self, q, x_des, xdot_des, task, enforce) -> IKResult:
        q = enforce(np.array(q, float))
        x_des = np.asarray(x_des, float)
        x, J = task(q)
        err = x - x_des
        it = 0
        while it < self.iterations and np.max(np.abs(err)) > self.tolerance:
            q[self.iq] -= pseudo_inverse_step(J, err)          # (B.5)
            q = enforce(q)                                      # (B.3)
            x, J = task(q)
            err = x - x_des
            it += 1
        res = float(np.max(np.abs(err)))
        qdot = pseudo_inverse_step(J, np.asarray(xdot_des, float)) if xdot_des is not None else \
            np.zeros(len(self.joints))
        return IKResult(q=q, qdot=qdot, joints=list(self.joints), residual=res, iterations=it,
                        converged=res <= self.tolerance)


class LegIK(_Solver):
    """Algorithm B.1 for both legs (module docstring).

    Parameters
    ----------
    kin : Kinematics
        The robot's kinematics (``Kinematics("digit")``).
    data : controllers.walking.WalkingConfig (Digit's)
        Joint names, foot contacts, chain springs, ``ik_iterations`` and ``ik_tolerance``.
    """

    def __init__(self, kin: Kinematics, data):
        J = data.joint
        joints = [f"{leg}-{J[r]}" for leg in data.legs for r in ("hip_roll", "hip_pitch", "knee")]
        super().__init__(kin, joints, data.ik_iterations, data.ik_tolerance)
        self.legs = tuple(data.legs)
        self.knee = {leg: f"{leg}-{J['knee']}" for leg in self.legs}
        self.tarsus = {leg: f"{leg}-{J['tarsus']}" for leg in self.legs}
        self.springs = {leg: [f"{leg}-{s}" for s in data.chain_springs] for leg in self.legs}
        names = kin.coordinate_names
        self.iq_knee = {leg: names.index(self.knee[leg]) for leg in self.legs}
        self.iq_tarsus = {leg: names.index(self.tarsus[leg]) for leg in self.legs}
        self.iq_springs = {leg: [names.index(s) for s in self.springs[leg]] for leg in self.legs}
        # speed columns: the six joints, a knee column minus its tarsus column (B.6)
        S = np.zeros((kin.nu, len(joints)))
        for c, j in enumerate(joints):
            S[kin.speed_names.index(j), c] = 1.0
            for leg in self.legs:
                if j == self.knee[leg]:
                    S[kin.speed_names.index(self.tarsus[leg]), c] = -1.0
        self.S = S
        contacts = {c.name: c for c in kin.data.contacts}
        rows, jac = [], []
        com, J_com = kin.com(), kin.com_jacobian()
        for leg in self.legs:
            pts = [contacts[f"{leg}-{n}"] for n in data.foot_contacts]
            foot = sum(kin.position(c.body, c.pos) for c in pts) / len(pts)
            J_foot = sum(kin.point_jacobian(c.body, c.pos) for c in pts) / len(pts)
            rows.append(com - foot)
            jac.append(J_com - J_foot)
        self.f = kin.function("digit_leg_ik_task", {"x": ca.vertcat(*rows), "J": ca.vertcat(*jac) @ ca.DM(S)})

    def enforce_chain(self, q) -> np.ndarray:
        """(B.3) with the measured springs: q_tarsus = -q_knee - sum(springs), per leg."""
        q = np.array(q, float)
        for leg in self.legs:
            q[self.iq_tarsus[leg]] = -q[self.iq_knee[leg]] - sum(q[i] for i in self.iq_springs[leg])
        return q

    def task(self, q, R=None) -> tuple[np.ndarray, np.ndarray]:
        """(x (6), J (6 x 6)): the CoM from the left and right foot points, in the frame ``R`` (world default;
        components R^T v), and their Jacobian over the six joints (knee columns by (B.6))."""
        out = self.f(q=q)
        x, J = np.array(out["x"]).ravel(), np.array(out["J"])
        if R is None:
            return x, J
        Rt = np.kron(np.eye(2), np.asarray(R, float).T)
        return Rt @ x, Rt @ J

    def solve(self, q, x_des, xdot_des=None, R=None) -> IKResult:
        """Algorithm B.1 from the guess ``q`` (the measured state): hip roll, hip pitch, knee of both legs so that
        the CoM-from-foot vectors are ``x_des`` (6: left, then right; in the frame ``R``); ``xdot_des`` (6)
        gives the joint rates (B.4)."""
        return self._solve(q, x_des, xdot_des, lambda qq: self.task(qq, R), self.enforce_chain)


class ArmIK(_Solver):
    """The arms' pseudo-inverse IK to Cartesian hand targets in the torso frame (module docstring)."""

    def __init__(self, kin: Kinematics, data):
        joints = [f"{arm}-{j}" for arm in data.arms for j in data.arm_joints]
        super().__init__(kin, joints, data.arm_iterations, data.arm_tolerance)
        base = kin.body_names[0]
        Rb, pb = kin.rotation(base), kin.position(base)
        rows, jac = [], []
        cols = [kin.speed_names.index(j) for j in joints]
        for arm in data.arms:
            body = f"{arm}-{data.hand_body}"
            rows.append(Rb.T @ (kin.position(body, data.hand_point) - pb))
            jac.append(Rb.T @ kin.point_jacobian(body, data.hand_point)[:, cols])  # the arm moves no base
        self.f = kin.function("digit_arm_ik_task", {"x": ca.vertcat(*rows), "J": ca.vertcat(*jac)})

    def task(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(x (6), J (6 x 8)): both hand points in the torso frame and their Jacobian over the eight arm joints
        (block diagonal: each hand moves with its own arm only)."""
        out = self.f(q=q)
        return np.array(out["x"]).ravel(), np.array(out["J"])

    def solve(self, q, x_des, xdot_des=None) -> IKResult:
        """Both arms' joints so that the hands are at ``x_des`` (6: left, right; torso frame, m)."""
        return self._solve(q, x_des, xdot_des, self.task, lambda qq: qq)
