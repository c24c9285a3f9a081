"""Landing from a drop and standing on springy legs: state feedback about the stance equilibrium with a contact
force safety filter.

A diagonal joint PD law cannot land Cassie or Digit from a drop on rigid ground (docs/plant.md, "Drop
landing"). Their leaf springs sit in series with the knee and ankle motors, so the ground force along a leg is
the spring force: the motors cannot change it at once, the leg bounces on its springs (Cassie's heel spring is
undamped), and the ankle torques of the PD law pull the front contact points off the ground while it does.
MuJoCo's compliant contact under the same law loses both robots too.

:class:`StanceLQR` is a linear state feedback about the static equilibrium (q*, tau*) of
``controllers/standing.py``. Every coordinate takes part, pelvis and springs included, and the gains come
from the linearised stance dynamics:

* With every foot point in stick, the loops closed and the contacts held, the motion lies on a manifold. Its
  velocities are ``u = N nu``, where N is an orthonormal basis of the null space of the stacked loop and contact
  velocity Jacobians at q*. Positions near q* are ``q = q* (+) N delta``, a tangent step ``q* + Q(q*) N delta``
  where ``Q = dqdot/du`` is the coordinate map, followed by renormalised quaternions.
* Linearising ``N^T udot(q* (+) N delta, N nu, tau* + dtau)`` by central differences of the plant's own
  constrained dynamics (A.1) gives

  .. math::

      \\dot x = \\begin{bmatrix} 0 & I \\\\ A_{21} & A_{22} \\end{bmatrix} x + \\begin{bmatrix} 0 \\\\ B_2
      \\end{bmatrix} d\\tau, \\qquad x = (\\delta, \\nu).

* Directions with almost no inertia are dropped from the design: a two-ball rod spinning about its own axis,
  with ``N^T M N`` below 1e-6 of its largest eigenvalue. They are neutral and cannot be controlled.
* The gain is that of the continuous LQR (python-control ``lqr``): ``dtau = -K x``. Its weights are set per
  speed of the plant (pelvis, actuated joints, springs) and carried to the reduced coordinates as N^T W N.

The measured state gives ``x``: ``delta = N^T Q(q*)^+ (q - q*)``, with the quaternion signs aligned and the target
moved with the feet (the pelvis x, y of q* shifted by the mean displacement of the sticking points from their
equilibrium anchors), and ``nu = N^T u``.

:class:`ContactSafetyFilter` keeps the feedback torques from pulling on the ground. For the plant's current modes,
the contact forces are affine in the torques, ``f_i(tau) = f_{0,i} + F_i tau``. This is (A.1) with the loops and the
sticking points as constraints; the maps come from n_a + 1 evaluations of the plant's dynamics. The applied
torques are

.. math::

    \\min_\\tau (\\tau - \\tau_{fb})^T R (\\tau - \\tau_{fb}) \\quad\\text{s.t.}\\quad n_i^T f_i \\ge f_{min},\\;
    |t_{k,i}^T f_i| \\le \\mu_c\\, n_i^T f_i,\\; |\\tau| \\le \\tau_{max}

for every sticking point i: a normal-force floor, which keeps each foot's centre of pressure strictly inside its
support, and a friction pyramid inside the cone. If this is infeasible, the floor is dropped, then the cone.
Each fallback is counted.

:class:`LandingController` puts the pieces together:

* in flight (no point in contact): a joint PD law that holds the free-fall pose;
* with a point in contact: the LQR torques through the filter.

Torques are recomputed at every impact before the plant judges the post-impact contact modes
(``Plant.advance(..., defer_settle=True)``). They are the torques of the post-impact state, as a continuous
feedback law would give.
"""
from __future__ import annotations

import numpy as np

from .standing import quaternion_blocks, loop_closures, terrain_normal


def coordinate_map(model, q) -> np.ndarray:
    """Q(q) = d qdot / d u (nq x nu) of the plant ``model`` at q: qdot = Q(q) u (linear in u; from its rhs)."""
    nq, nu = model.core.nq, model.core.nu
    Q = np.empty((nq, nu))
    for k in range(nu):
        e = np.zeros(nu)
        e[k] = 1.0
        model.core.set_state(0.0, np.asarray(q, float), e)
        Q[:, k] = model.core.eval_rhs()[:nq]
    return Q


class StanceModel:
    """The stance linearisation of the plant about an equilibrium with the contact points ``stance`` in stick
    (module docstring): the basis N (nu x m), the coordinate map Q(q*) and its pseudo-inverse, and (A, B) of
    ``xdot = A x + B dtau``, x = (delta, nu) in R^{2m}."""

    def __init__(self, model, q_eq, tau_eq, stance, eps: float = 1e-6, inertia_floor: float = 1e-6):
        self.model = model
        self.q_eq = np.asarray(q_eq, float).copy()
        self.tau_eq = np.asarray(tau_eq, float).copy()
        self.stance = list(stance)
        self.quats = quaternion_blocks(model.core.coordinate_names)
        C = [loop_closures(model, self.q_eq)[1]] + [model.contact_jacobian(c, self.q_eq) for c in self.stance]
        C = np.vstack([c for c in C if len(c)])
        _, sv, Vt = np.linalg.svd(C)
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        N = Vt[rank:].T                                               # constraint-consistent velocities
        # drop the directions without inertia (a rod's spin about its own axis)
        Mr = N.T @ model.mass_matrix(self.q_eq) @ N
        w, V = np.linalg.eigh(0.5 * (Mr + Mr.T))
        keep = w > inertia_floor * w.max()
        self.dropped = int(np.sum(~keep))
        self.N = N @ V[:, keep]
        self.m = self.N.shape[1]
        self.Q = coordinate_map(model, self.q_eq)
        self.Q_pinv = np.linalg.pinv(self.Q)
        self.A, self.B = self._linearise(eps)

    def retract(self, delta) -> np.ndarray:
        """q* (+) N delta: the tangent step, quaternions renormalised."""
        q = self.q_eq + self.Q @ (self.N @ delta)
        for j in self.quats:
            q[j:j + 4] /= np.linalg.norm(q[j:j + 4])
        return q

    def deviation(self, q, q_ref=None) -> np.ndarray:
        """N^T Q^+ (q - q_ref) (q_ref = q* unless given), quaternion signs aligned with q_ref."""
        q_ref = self.q_eq if q_ref is None else q_ref
        q = np.asarray(q, float).copy()
        for j in self.quats:
            if q[j:j + 4] @ q_ref[j:j + 4] < 0:
                q[j:j + 4] *= -1.0
        return self.N.T @ (self.Q_pinv @ (q - q_ref))

    def reduced_accelerations(self, delta, nu, tau) -> np.ndarray:
        """N^T udot of the plant at q* (+) N delta, u = N nu, torques tau, every stance point in stick."""
        m = self.model
        m.set_torques(tau)
        m.set_state(self.retract(delta), self.N @ nu, modes={c: "stick" for c in self.stance})
        modes = m.modes()
        if any(modes[c] != "stick" for c in self.stance):
            raise RuntimeError(f"StanceModel: a stance point leaves stick in the linearisation: {modes}")
        return self.N.T @ np.asarray(m.core.dynamics()["udot"])

    def _linearise(self, eps):
        m, na = self.m, len(self.tau_eq)
        z = np.zeros(m)
        A21, A22, B2 = np.empty((m, m)), np.empty((m, m)), np.empty((m, na))
        acc = self.reduced_accelerations
        for k in range(m):
            e = np.zeros(m)
            e[k] = eps
            A21[:, k] = (acc(e, z, self.tau_eq) - acc(-e, z, self.tau_eq)) / (2 * eps)
            A22[:, k] = (acc(z, e, self.tau_eq) - acc(z, -e, self.tau_eq)) / (2 * eps)
        a0 = acc(z, z, self.tau_eq)
        for k in range(na):
            t = self.tau_eq.copy()
            t[k] += 1.0
            B2[:, k] = acc(z, z, t) - a0                                # exact: udot is affine in tau
        self.a_eq = a0                                                  # ~0 at a true equilibrium
        A = np.block([[np.zeros((m, m)), np.eye(m)], [A21, A22]])
        B = np.vstack([np.zeros((m, na)), B2])
        return A, B


class StanceLQR:
    """``tau = tau* - K x`` with K the continuous LQR gain of a :class:`StanceModel` for the weights
    ``position_weights`` and ``velocity_weights`` (one per speed of the plant, carried to the reduced coordinates as
    N^T W N) and ``torque_weights`` (one per actuator)."""

    def __init__(self, stance: StanceModel, position_weights, velocity_weights, torque_weights):
        import control
        N = stance.N
        Wq, Wu = np.diag(np.asarray(position_weights, float)), np.diag(np.asarray(velocity_weights, float))
        nu = N.shape[0]
        if Wq.shape != (nu, nu) or Wu.shape != (nu, nu):
            raise ValueError(f"StanceLQR: position_weights and velocity_weights need one weight per speed ({nu})")
        Q = np.block([[N.T @ Wq @ N, np.zeros((stance.m, stance.m))], [np.zeros((stance.m, stance.m)), N.T @ Wu @ N]])
        Q = 0.5 * (Q + Q.T)
        R = np.diag(np.asarray(torque_weights, float))
        self.stance = stance
        self.K, self.S, self.poles = control.lqr(stance.A, stance.B, Q, R)
        self.K = np.asarray(self.K)
        if np.max(np.real(self.poles)) >= 0:
            raise RuntimeError(f"StanceLQR: closed loop not stable (largest real part {np.max(np.real(self.poles)):.3g})")

    def state(self, q, u, q_ref=None) -> np.ndarray:
        s = self.stance
        return np.concatenate([s.deviation(q, q_ref), s.N.T @ np.asarray(u, float)])

    def torques(self, q, u, q_ref=None) -> np.ndarray:
        return self.stance.tau_eq - self.K @ self.state(q, u, q_ref)


class ContactSafetyFilter:
    """The torques closest to a request (weighted by ``torque_weights``) that keep every sticking point of the
    plant ``p`` pushing with at least ``f_min`` inside a friction pyramid of slope ``mu_c`` and inside the torque
    limits (module docstring); a QP in tau (DAQP)."""

    def __init__(self, p, torque_weights, f_min: float = 5.0, mu_c: float = 0.5, probe: float = 10.0):
        self.p = p
        self.R = np.diag(np.asarray(torque_weights, float))
        self.f_min, self.mu_c, self.probe = float(f_min), float(mu_c), float(probe)
        self.limit = np.array([a.torque_limit if a.torque_limit > 0 else 1e4 for a in p.spec.actuators])
        self.fallbacks = {"no_force_floor": 0, "no_cone": 0, "unfiltered": 0}
        self.solves = 0
        self.active = 0  # solves that changed the request by more than 1e-6 N m

    def force_map(self):
        """(f0, F): contact forces f = f0 + F tau (n_c x 3 world, F: n_c x 3 x n_a) at the plant's state and modes."""
        p, na = self.p, len(self.limit)
        p.set_torques(np.zeros(na))
        f0 = np.asarray(p.core.dynamics()["force"])
        F = np.empty(f0.shape + (na,))
        for k in range(na):
            e = np.zeros(na)
            e[k] = self.probe
            p.set_torques(e)
            F[:, :, k] = (np.asarray(p.core.dynamics()["force"]) - f0) / self.probe
        return f0, F

    def _rows(self, sticking, f0, F, floor: float, cone: bool):
        """G tau <= h: the normal-force floor and the friction pyramid of the sticking points."""
        p = self.p
        G, h = [], []
        for c in sticking:
            i = p.contact_names.index(c)
            n = terrain_normal(p, p.contact_position(c))
            t1 = np.cross([0.0, 1.0, 0.0], n)
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n, t1)
            fn0, Fn = n @ f0[i], n @ F[i]
            G.append(-Fn)                                               # n.f >= floor
            h.append(fn0 - floor)
            if cone:
                for t in (t1, t2):
                    ft0, Ft = t @ f0[i], t @ F[i]
                    for s in (1.0, -1.0):                               # s t.f <= mu_c n.f
                        G.append(s * Ft - self.mu_c * Fn)
                        h.append(self.mu_c * fn0 - s * ft0)
        return np.array(G).reshape(-1, len(self.limit)), np.array(h)

    def filter(self, tau_request, sticking) -> np.ndarray:
        import daqp
        tau_request = np.clip(np.asarray(tau_request, float), -self.limit, self.limit)
        f0, F = self.force_map()
        H = 2.0 * self.R
        g = -2.0 * self.R @ tau_request
        self.solves += 1
        for floor, cone, key in ((self.f_min, True, None), (0.0, True, "no_force_floor"), (0.0, False, "no_cone")):
            G, h = self._rows(sticking, f0, F, floor, cone)
            M = np.vstack([np.eye(len(self.limit)), G])
            hi = np.concatenate([self.limit, h])
            lo = np.concatenate([-self.limit, np.full(len(h), -1e30)])
            tau, _, flag, _ = daqp.solve(H, g, M, hi, lo, np.zeros(len(hi), dtype=np.int32))
            if flag in (1, 2):
                if key:
                    self.fallbacks[key] += 1
                tau = np.clip(np.asarray(tau), -self.limit, self.limit)
                self.active += int(np.max(np.abs(tau - tau_request)) > 1e-6)
                return tau
        self.fallbacks["unfiltered"] += 1
        return tau_request


class LandingController:
    """Flight: ``flight.torques(q, u)`` (a joint PD law holding the free-fall pose). In contact: the
    :class:`StanceLQR` torques about the equilibrium, moved with the feet, through the :class:`ContactSafetyFilter`
    (module docstring). ``anchors_eq``: {contact: position} of the stance points at the equilibrium."""

    def __init__(self, p, lqr: StanceLQR, safety: ContactSafetyFilter, flight, anchors_eq: dict):
        self.p, self.lqr, self.safety, self.flight = p, lqr, safety, flight
        self.anchors_eq = {c: np.asarray(x, float) for c, x in anchors_eq.items()}
        self.ix = p.core.coordinate_names.index("x")

    def target(self, sticking) -> np.ndarray:
        """q* with the pelvis moved horizontally by the mean displacement of the sticking points."""
        q_ref = self.lqr.stance.q_eq.copy()
        pts = [c for c in sticking if c in self.anchors_eq]
        if pts:
            d = np.mean([self.p.contact_position(c) - self.anchors_eq[c] for c in pts], axis=0)
            q_ref[self.ix:self.ix + 2] += d[:2]
        return q_ref

    def torques(self, q, u):
        sticking = [c for c, m in self.p.modes().items() if m == "stick"]
        if not sticking:
            return self.flight.torques(q, u)
        return self.safety.filter(self.lqr.torques(q, u, self.target(sticking)), sticking)

    def step(self, dt: float = 1e-3):
        """Hold the torques of the current state over ``dt`` s, recomputed at once after every impact or contact
        mode change inside the step (at an impact before the plant judges the post-impact modes:
        ``defer_settle``). Returns the events."""
        p = self.p
        t_end = p.t + dt
        events = []
        while p.t < t_end - 1e-12:
            p.set_torques(self.torques(p.q, p.u))
            events.extend(p.advance(t_end, stop_on=["impact", "liftoff", "stick_to_slip", "slip_to_stick"],
                                    defer_settle=True))
        return events


# The stance LQR of the drop landings about the flat-ground equilibrium. Weights per speed: pelvis (orientation
# and position), actuated joints, springs (velocities: 1/100 of these); torques 1/tau_max^2 scaled.
LANDING_WEIGHTS = {"pelvis": 1e4, "actuated": 1e2, "springs": 1e2, "torque": 1e2}
LANDING_FORCE_FLOOR = 5.0  # N per sticking point kept by the safety filter


def landing_controller(p, robot: str, eq, q_free):
    """The landing controller of the plant ``p`` of ``robot``: the free-fall joint PD law about ``q_free`` in
    flight (:func:`controllers.standing_pd.standing_controller`), the stance LQR about ``eq`` (linearised on a
    second plant of the same robot and terrain, every contact point in stick) through the contact safety filter
    once a point is down."""
    import plant

    from .standing_pd import standing_controller
    model = plant.Plant(robot, terrain=p.terrain)
    stance = StanceModel(model, eq.q, eq.tau, p.contact_names)
    sn = p.core.speed_names
    w = LANDING_WEIGHTS
    wq = np.full(p.core.nu, 1e-6)
    wq[[sn.index(k) for k in ("wx", "wy", "wz", "vx", "vy", "vz")]] = w["pelvis"]
    wq[[sn.index(j) for j in p.actuated_joints]] = w["actuated"]
    wq[[sn.index(s.joint) for s in p.spec.springs]] = w["springs"]
    limit = np.array([a.torque_limit for a in p.spec.actuators])
    lqr = StanceLQR(stance, wq, wq / 100.0, w["torque"] / limit ** 2)
    safety = ContactSafetyFilter(p, 1.0 / limit ** 2, f_min=LANDING_FORCE_FLOOR)
    anchors = {c: p.contact_position(c, eq.q) for c in p.contact_names}
    return LandingController(p, lqr, safety, standing_controller(p, robot, eq, q_unloaded=q_free), anchors)
