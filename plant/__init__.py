"""Hybrid multibody plant: Simbody dynamics, SUNDIALS CVODE time, modes and events.

The C++ core is the extension module :mod:`plant._plant`; :class:`Plant` is its Python face. The continuous
dynamics are (A.1)-(A.2) of the thesis (Gibson 2023, Appendix A), generalised to any contact set,

.. math::

    D(q)\\ddot q + C(q,\\dot q)\\dot q + G(q) = B u + J_c^T \\lambda, \\qquad J_c \\ddot q + \\dot J_c \\dot q = 0,

and touchdowns apply the impact map (A.3) generalised (unilateral, friction cone, restitution).
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from . import _plant
from ._plant import IntegratorError
from .robot import RobotFileError, load_robot, terrain_spec

__all__ = ["Plant", "IntegratorError", "RobotFileError", "load_robot", "terrain_spec"]

_OPTION_NAMES = ("method", "erk_table", "rtol", "atol", "max_step", "init_step", "continue_tol", "max_num_steps", "baumgarte_omega",
                 "zeno_speed", "zeno_count", "zeno_window", "gap_tol", "vel_tol")


class Plant:
    """A hybrid multibody plant built from a robot file and a terrain.

    Parameters
    ----------
    robot : str or Path or RobotSpec
        Robot description (``models/robots/<name>.toml``, a path, or a spec from :func:`load_robot`).
    terrain : None, dict, str or Path
        Terrain (see :func:`terrain_spec`); default flat ground with mu = 1.
    reflected_inertia : bool, optional
        Override the file's choice of adding rotor inertia ``I_r N^2`` to D(q).
    **options
        Integrator/event options: method ('adams' | 'bdf': CVODE; 'erk': ARKODE's explicit Runge-Kutta pair
        erk_table, 'bs3' | 'dp5' | 'verner6' | 'fehlberg8'), rtol, atol, max_step (s), init_step (s, the first
        step after every restart; 0 = the integrator's estimate), continue_tol (new torques or pushes alone continue
        CVODE's history when the jump's error estimate is at most this, method erk at any jump; 0 = restart at
        every advance), max_num_steps,
        baumgarte_omega (rad/s), zeno_speed (m/s), zeno_count, zeno_window (s), gap_tol (m), vel_tol (m/s).
    """

    def __init__(self, robot, terrain=None, reflected_inertia: bool | None = None, **options):
        unknown = sorted(set(options) - set(_OPTION_NAMES))
        if unknown:
            raise TypeError(f"unrecognized option(s) {unknown}; valid: {list(_OPTION_NAMES)}")
        spec = robot if isinstance(robot, _plant.RobotSpec) else load_robot(robot, reflected_inertia)
        opt = _plant.Options()
        for k, v in options.items():
            setattr(opt, k, v)
        self.spec = spec
        self.terrain = terrain_spec(terrain)
        self.core = _plant.HybridPlant(spec, self.terrain, opt)
        self.contact_names = [c.name for c in spec.contacts]
        self.body_names = [b.name for b in spec.bodies]
        self.actuated_joints = [a.joint for a in spec.actuators]

    # ------------------------------------------------------------------ sizes and names
    @property
    def nq(self) -> int:
        return self.core.nq

    @property
    def nu(self) -> int:
        return self.core.nu

    @property
    def coordinate_names(self) -> list[str]:
        return list(self.core.coordinate_names)

    @property
    def total_mass(self) -> float:
        return self.core.total_mass

    def _contact(self, c) -> int:
        return c if isinstance(c, int) else self.core.contact_index(c)

    def _body(self, b) -> int:
        return b if isinstance(b, int) else self.core.body_index(b)

    # ------------------------------------------------------------------ state and inputs
    @property
    def t(self) -> float:
        return self.core.t

    @property
    def q(self) -> np.ndarray:
        return np.array(self.core.q)

    @property
    def u(self) -> np.ndarray:
        return np.array(self.core.u)

    def set_state(self, q, u, t: float = 0.0, modes: dict | None = None) -> None:
        """Set time (s), coordinates q (nq) and speeds u (nu); optionally force modes {contact: 'stick'|...}."""
        self.core.set_state(float(t), np.asarray(q, float), np.asarray(u, float))
        if modes:  # all at once: the consistency pass then judges the whole set (a sole's four corners together)
            now = self.modes()
            for c, m in modes.items():
                now[self.contact_names[self._contact(c)]] = m
            self.core.set_modes([now[n] for n in self.contact_names])

    def save(self) -> np.ndarray:
        """The complete hybrid state (time, q, u, inputs, modes, anchors, arming, terrain friction) as a flat
        float array; :meth:`restore` continues from it exactly (FMU state get/set, rollback). The snapshot holds
        no integrator history, so this plant restarts CVODE at its next advance too (bit-identical continuations)."""
        self.core.restart_integrator()
        return np.array(self.core.serialize())

    def restore(self, snapshot) -> None:
        self.core.deserialize(np.asarray(snapshot, float).tolist())

    def set_mode(self, contact, mode: str) -> None:
        self.core.set_mode(self._contact(contact), mode)

    def modes(self) -> dict[str, str]:
        return dict(zip(self.contact_names, self.core.modes()))

    def set_contact_enabled(self, contact, enabled: bool) -> None:
        self.core.set_contact_enabled(self._contact(contact), bool(enabled))

    def set_armed(self, contact, armed: bool) -> None:
        """Disarm (False) a free point's touchdown guard until it has come out of the terrain, e.g. a trailing
        foot released by an impact while moving down (assumption (iv) below (A.3)); True re-arms it."""
        self.core.set_armed(self._contact(contact), bool(armed))

    def set_torques(self, tau) -> None:
        """Actuator torques (N m, actuator order), held until the next call. Non-finite -> ValueError."""
        self.core.set_torques(np.atleast_1d(np.asarray(tau, float)))

    def push(self, body, force, point=(0.0, 0.0, 0.0), rate=(0.0, 0.0, 0.0)) -> None:
        """External force (N, world frame) on ``body`` at ``point`` (m, body frame), ramping at ``rate`` (N/s)."""
        self.core.set_external_force(self._body(body), np.asarray(point, float), np.asarray(force, float),
                                     np.asarray(rate, float))

    def clear_pushes(self) -> None:
        self.core.clear_external_forces()

    def advance(self, t_end: float, stop_on: Sequence[str] = (), defer_settle: bool = False) -> list:
        """Integrate to ``t_end`` (s) with every event inside; returns this call's events.

        With ``stop_on`` (event kinds, e.g. ``["impact"]``) it returns right after the first such event, at its
        time and with the post-event state.

        With ``defer_settle`` and ``"impact"`` in ``stop_on``, a stop at an impact comes right after the impact
        map, before the post-impact contact modes are judged under the inputs: the caller sets the torques of the
        post-impact state (an event-triggered controller, u = k(x+) as a continuous feedback law would give) and
        the next ``advance`` settles the modes with them. Without it the torques held from before the impact
        decide which points keep pushing.
        """
        return self.core.advance(float(t_end), list(stop_on), bool(defer_settle))

    @property
    def event_log(self) -> list:
        return self.core.event_log

    @property
    def impact_count(self) -> int:
        return self.core.impact_count

    @property
    def frictionless_fallback_count(self) -> int:
        """Impacts whose impulse needed the impact map's frictionless fallback at a point (``impact_map()``'s
        ``frictionless``): reported, never counted as slipping impacts on the cone."""
        return self.core.frictionless_fallback_count

    # ------------------------------------------------------------------ white-box queries
    def _qu(self, q, u):
        q = self.q if q is None else np.asarray(q, float)
        u = self.u if u is None else np.asarray(u, float)
        return q, u

    def mass_matrix(self, q=None) -> np.ndarray:
        """D(q) (nu x nu, kg / kg m^2)."""
        q, _ = self._qu(q, None)
        return np.array(self.core.mass_matrix(q))

    def bias(self, q=None, u=None) -> np.ndarray:
        """h(q, u) = C(q, u) u + G(q) (nu), without springs and inputs."""
        q, u = self._qu(q, u)
        return np.array(self.core.bias(q, u))

    def contact_jacobian(self, contact, q=None) -> np.ndarray:
        """World-frame Jacobian of a contact point (3 x nu): v_point = J u."""
        q, _ = self._qu(q, None)
        c = self.spec.contacts[self._contact(contact)]
        return np.array(self.core.station_jacobian(q, self._body(c.body), np.asarray(c.pos, float)))

    def terrain_plane(self, point) -> dict:
        """The terrain patch below a world point (the plant's rule: the first patch containing (x, y), else the
        last): ``z0``, ``k_x``, ``k_y`` of z = z0 + k_x x + k_y y and ``mu`` (a planar robot sees k_y = 0)."""
        x, y = float(point[0]), float(point[1])
        patches = self.terrain.patches
        pt = next((pt for pt in patches if pt.x_min <= x < pt.x_max and pt.y_min <= y < pt.y_max), patches[-1])
        planar = self.spec.base_type == "planar"
        return {"z0": pt.z0, "k_x": pt.k_x, "k_y": 0.0 if planar else pt.k_y, "mu": pt.mu}

    def contact_position(self, contact, q=None) -> np.ndarray:
        q, _ = self._qu(q, None)
        c = self.spec.contacts[self._contact(contact)]
        return np.array(self.core.station_position(q, self._body(c.body), np.asarray(c.pos, float)))

    def impact_map(self, q, u, impacting: Iterable, modes: dict | None = None,
                   restitution: Sequence[float] | None = None) -> dict:
        """Generalised impact map (A.3) applied to (q, u^-) with the points ``impacting`` touching down.

        ``modes`` gives the pre-impact mode of the other points (default free). Returns a dict with
        ``u_plus`` (nu), ``impulse`` (per contact, world, N s), ``impact_mode``, ``post_mode``, ``released``,
        ``captured`` (held by the capture rule) and ``frictionless`` (contact indices whose pushing, sliding
        impulse is frictionless: the active set's fallback, off the Coulomb cone by mu, never a solution; their
        ``impact_mode`` is ``"frictionless"``).
        """
        pre = ["free"] * len(self.contact_names)
        for c, m in (modes or {}).items():
            pre[self._contact(c)] = m
        e = list(restitution) if restitution is not None else [c.restitution for c in self.spec.contacts]
        out = self.core.impact_map(np.asarray(q, float), np.asarray(u, float),
                                   [self._contact(c) for c in impacting], pre, e)
        out["u_plus"] = np.array(out["u_plus"])
        out["impulse"] = [np.array(p) for p in out["impulse"]]
        return out

    def contact_forces(self) -> dict[str, np.ndarray]:
        """World-frame force on the robot at each contact point (N) at the current state and modes."""
        d = self.core.dynamics()
        return {n: np.array(f) for n, f in zip(self.contact_names, d["force"])}

    def accelerations(self) -> np.ndarray:
        return np.array(self.core.dynamics()["udot"])

    def energy(self, q=None, u=None) -> float:
        """Kinetic + potential (gravity from z = 0, springs) energy (J)."""
        q, u = self._qu(q, u)
        k = self.core.kinematics(q, u)
        return k["kinetic_energy"] + k["potential_energy"]

    def kinetic_energy(self, q=None, u=None) -> float:
        q, u = self._qu(q, u)
        return self.core.kinematics(q, u)["kinetic_energy"]

    def com(self, q=None, u=None) -> np.ndarray:
        q, u = self._qu(q, u)
        return np.array(self.core.kinematics(q, u)["com"])

    def com_velocity(self, q=None, u=None) -> np.ndarray:
        q, u = self._qu(q, u)
        return np.array(self.core.kinematics(q, u)["com_velocity"])

    def angular_momentum(self, about, q=None, u=None) -> np.ndarray:
        """Angular momentum (kg m^2/s, world) about a world point."""
        q, u = self._qu(q, u)
        return np.array(self.core.angular_momentum(q, u, np.asarray(about, float)))

    @property
    def max_constraint_drift(self) -> float:
        return self.core.max_constraint_drift

    def reset_constraint_drift(self) -> None:
        self.core.reset_constraint_drift()

    def outputs(self) -> dict:
        """The plant's outputs: coordinates and speeds by name, CoM, stance contact and angular momentum about
        it, per-point mode and force, impact count."""
        q, u = self.q, self.u
        modes = self.modes()
        forces = self.contact_forces()
        stance = next((n for n in self.contact_names if modes[n] != "free"), None)
        p_st = self.contact_position(stance) if stance else np.full(3, math.nan)
        return {
            "t": self.t,
            "q": dict(zip(self.coordinate_names, q)),
            "u": dict(zip(self.core.speed_names, u)),
            "com": self.com(), "com_velocity": self.com_velocity(),
            "stance_contact": stance, "stance_position": p_st,
            "angular_momentum_about_stance": self.angular_momentum(p_st) if stance else np.full(3, math.nan),
            "modes": modes, "forces": forces, "impact_count": self.impact_count,
        }
