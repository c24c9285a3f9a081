r"""Hybrid-zero-dynamics (HZD) gaits of RABBIT on stairs: Bezier virtual constraints, zero dynamics, NLopt.

Thesis Appendix A.3: the virtual constraints (A.5) make the four actuated joints follow Bezier polynomials
(A.6) of the phase variable (A.7),

.. math::

    y = h(x) - h^d(\alpha, s), \qquad h^d(\alpha, s) = \sum_{k=0}^{M} \alpha_k \binom{M}{k} s^k (1-s)^{M-k},
    \qquad s = \frac{\bar q_{st}(q) - \bar q_{st}^{begin}}{\bar q_{st}^{end} - \bar q_{st}^{begin}},

with :math:`\bar q_{st} = \psi + q_{1,st} + q_{2,st}/2`.  The gait is written in *stance-relative* joint order
``[stance_hip, stance_knee, swing_hip, swing_knee]`` so one set of coefficients serves both legs (the model is
symmetric and (A.4) relabels the legs at every impact).

Given ``s`` the whole configuration is fixed on the constraint surface: the joints are ``h^d(s)`` and the
torso pitch follows from (A.7), :math:`\psi(s) = \bar q(s) - h^d_1(s) - h^d_2(s)/2`, so
:math:`q_5 = \Phi(s)` and the zero dynamics are one degree of freedom, ``(s, sdot)``.  With
:math:`\xi = \dot s^2` the unactuated (first) row of the pinned dynamics
:math:`D_5\ddot q_5 + C_5\dot q_5 + G_5 = B_5 u` gives a *linear* ODE in ``s``:

.. math::

    \ddot s = -\big(a(s)\,\xi + b(s)\big), \quad
    a = \frac{D_{5,0}\Phi'' + [C_5(\Phi,\Phi')\Phi']_0}{D_{5,0}\Phi'}, \quad
    b = \frac{G_{5,0}}{D_{5,0}\Phi'}, \qquad \frac{d\xi}{ds} = -2\,(a\,\xi + b).

Impact (A.3) and reset (A.4) are linear in the velocity: :math:`\dot q_5^+ = \Delta_{\dot q}\,\dot q_5^-`.
Hybrid invariance (the surface maps into itself) holds iff
:math:`\Delta_{\dot q}\Phi'(1) = \delta\,\Phi'(0)`; its joint rows fix :math:`\alpha_1` given the other
coefficients (the pitch row holds by construction), and then :math:`\dot s^+ = \delta\,\dot s^-`.  Since
:math:`\xi(1) = A\,\xi(0) + K` the restricted Poincare map is affine, :math:`\xi^+_{k+1} = \delta^2(A\xi^+_k + K)`,
with the single eigenvalue :math:`\delta^2 A` (stable iff below 1) and fixed point
:math:`\xi^{+*} = \delta^2 K / (1 - \delta^2 A)`.

Stairs: the stance foot is at the origin in the middle of its tread; the step length ``L`` is the tread depth,
so the previous foot is at ``(-L, -h)`` and the next at ``(L, h)`` (``h > 0`` ascent, ``h < 0`` descent), with
stair edges at ``x = -L/2`` and ``x = L/2``.

The optimisation (NLopt SLSQP, gradients from CasADi) is over the Bezier coefficients ``alpha_2..alpha_M``, the
end pitch and the post-impact :math:`\xi^+` (``alpha_0 = R alpha_M`` by the relabelling, ``alpha_1`` from hybrid
invariance), with periodicity :math:`\delta^2\xi(1) = \xi^+`, touchdown on the next tread, the average speed,
friction, unilateral contact, torque limits, swing-foot clearance and a stable Poincare eigenvalue as
constraints, minimising :math:`\int_0^T \lVert u\rVert^2 dt`.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, asdict
from pathlib import Path

import casadi as ca
import numpy as np

from models.rabbit_symbolic import RabbitModel, PinnedRabbitModel, NQ_PINNED, NU

__all__ = [
    "GAIT_DIR",
    "RELABEL",
    "PHASE_ROW",
    "GaitSpec",
    "Gait",
    "GaitOptimizer",
    "bezier",
    "bezier_ds",
    "bezier_dds",
    "library_specs",
    "load_gait",
    "load_library",
    "ZeroDynamics",
    "constraint_surface",
    "zero_dynamics_terms",
    "GaitError",
]

GAIT_DIR = Path(__file__).resolve().parent / "gaits"
"""Folder of the stored gait library (one JSON file per gait)."""
RELABEL = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]], dtype=float)
"""Joint relabelling of (A.4) in stance-relative order: [st_hip, st_knee, sw_hip, sw_knee] -> swapped."""
PHASE_ROW = np.array([1.0, 1.0, 0.5, 0.0, 0.0])
r""":math:`\bar q_{st} = c\,q_5` of (A.7) on the pinned coordinates ``[pitch, st_hip, st_knee, sw_hip, sw_knee]``."""


class GaitError(ValueError):
    """A gait file is missing a key or holds an inconsistent value."""


# --------------------------------------------------------------------------------------------------------------
# Bezier polynomials (A.6); work on numpy arrays and CasADi symbols alike.  alpha: (4, M+1).
# --------------------------------------------------------------------------------------------------------------
def _bernstein(M, s):
    return [math.comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1)]


def bezier(alpha, s):
    r""":math:`h^d(\alpha, s) = \sum_k \alpha_k \binom{M}{k} s^k (1-s)^{M-k}` (A.6).

    Parameters
    ----------
    alpha : array_like or casadi.SX, shape (n, M+1)
        Coefficients, one row per output, rad.
    s : float or casadi.SX
        Phase, in [0, 1].

    Returns
    -------
    array_like, shape (n,)
        rad.
    """
    M = alpha.shape[1] - 1
    b = _bernstein(M, s)
    return sum(alpha[:, k] * b[k] for k in range(M + 1))


def bezier_ds(alpha, s):
    r""":math:`\partial h^d / \partial s = M \sum_{k<M} (\alpha_{k+1}-\alpha_k) b_{k,M-1}(s)`, rad.

    Parameters
    ----------
    alpha, s : as in :func:`bezier`.
    """
    M = alpha.shape[1] - 1
    b = _bernstein(M - 1, s)
    return sum(M * (alpha[:, k + 1] - alpha[:, k]) * b[k] for k in range(M))


def bezier_dds(alpha, s):
    r""":math:`\partial^2 h^d / \partial s^2 = M(M-1)\sum_{k<M-1} (\alpha_{k+2}-2\alpha_{k+1}+\alpha_k) b_{k,M-2}(s)`.

    Parameters
    ----------
    alpha, s : as in :func:`bezier`.
    """
    M = alpha.shape[1] - 1
    b = _bernstein(M - 2, s)
    return sum(M * (M - 1) * (alpha[:, k + 2] - 2 * alpha[:, k + 1] + alpha[:, k]) * b[k] for k in range(M - 1))


# --------------------------------------------------------------------------------------------------------------
# Specifications and stored gaits
# --------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GaitSpec:
    """What a gait must satisfy.

    Attributes
    ----------
    name : str
        File stem in ``models/gaits/``.
    stair_height : float
        Signed riser height, m: > 0 ascent, < 0 descent, 0 flat ground.
    speed : float
        Average forward speed ``L / T``, m/s.
    degree : int
        Bezier degree ``M`` (A.6).
    mu : float
        Friction coefficient the stance force must respect, ``|F_x| <= mu F_z`` (also at impact).
    u_max : float
        Torque limit, N m.
    fz_min : float
        Minimum vertical stance force, N.
    clearance : float
        Extra swing-foot clearance above the stair profile at mid-step, m.
    edge_margin : float
        Horizontal margin, m, by which a stair edge is treated as extending towards the swing foot.
    eig_max : float
        Upper bound on the restricted Poincare eigenvalue.
    """

    name: str
    stair_height: float
    speed: float
    degree: int = 5
    mu: float = 0.6
    u_max: float = 150.0
    fz_min: float = 30.0
    clearance: float = 0.04
    edge_margin: float = 0.05
    eig_max: float = 0.9


def library_specs() -> list[GaitSpec]:
    """The 14 gaits of the thesis (A.6): 0, 5, 7.5, 10 cm, ascent and descent, 0.5 and 0.75 m/s."""
    specs = []
    for v in (0.5, 0.75):
        vs = f"{int(round(v * 100)):03d}"
        specs.append(GaitSpec(f"flat_v{vs}", 0.0, v))
        for h in (0.05, 0.075, 0.10):
            hs = f"{h * 1000:05.1f}".replace(".", "p")
            specs.append(GaitSpec(f"ascent_h{hs}mm_v{vs}", h, v))
            specs.append(GaitSpec(f"descent_h{hs}mm_v{vs}", -h, v))
    return specs


@dataclass
class Gait:
    r"""A periodic HZD gait: the virtual constraints and the fixed point of its restricted Poincare map.

    Attributes
    ----------
    name : str
    stair_height : float
        Signed riser height, m.
    speed : float
        Specified average speed, m/s.
    alpha : numpy.ndarray, shape (4, M+1)
        Bezier coefficients (A.6), rows ``[st_hip, st_knee, sw_hip, sw_knee]``, rad.
    theta_begin, theta_end : float
        :math:`\bar q_{st}^{begin}`, :math:`\bar q_{st}^{end}` of (A.7), rad.
    sdot_plus : float
        Post-impact phase rate on the periodic orbit, 1/s.
    step_length, step_time : float
        m, s.
    eigenvalue : float
        Restricted Poincare eigenvalue :math:`\delta^2 A`.
    residuals : dict
        Residuals and margins recorded when the gait was made (see :meth:`GaitOptimizer.evaluate`).
    """

    name: str
    stair_height: float
    speed: float
    alpha: np.ndarray
    theta_begin: float
    theta_end: float
    sdot_plus: float
    step_length: float = float("nan")
    step_time: float = float("nan")
    eigenvalue: float = float("nan")
    residuals: dict = field(default_factory=dict)
    spec: dict = field(default_factory=dict)

    @property
    def degree(self) -> int:
        return self.alpha.shape[1] - 1

    def parameter_vector(self) -> np.ndarray:
        """The gait as the controllers' parameter vector ``[vec(alpha) (column-major), theta_begin, theta_end]``,
        length ``4 (degree + 1) + 2``."""
        return np.concatenate([self.alpha.ravel(order="F"), [self.theta_begin, self.theta_end]])

    def phase(self, q5) -> float:
        """Phase (A.7) of a pinned configuration.

        Parameters
        ----------
        q5 : array_like, shape (5,)
            ``[pitch, st_hip, st_knee, sw_hip, sw_knee]``, rad.
        """
        return float((PHASE_ROW @ np.asarray(q5) - self.theta_begin) / (self.theta_end - self.theta_begin))

    def configuration(self, s: float) -> np.ndarray:
        r"""Pinned configuration :math:`\Phi(s)` on the zero-dynamics surface.

        Parameters
        ----------
        s : float
            Phase.

        Returns
        -------
        numpy.ndarray, shape (5,)
            ``[pitch, st_hip, st_knee, sw_hip, sw_knee]``, rad.
        """
        hd = bezier(self.alpha, s)
        th = self.theta_begin + s * (self.theta_end - self.theta_begin)
        return np.concatenate([[th - hd[0] - 0.5 * hd[1]], hd])

    def configuration_ds(self, s: float) -> np.ndarray:
        r""":math:`\Phi'(s) = d\Phi/ds`.

        Parameters
        ----------
        s : float
            Phase.
        """
        d = bezier_ds(self.alpha, s)
        return np.concatenate([[(self.theta_end - self.theta_begin) - d[0] - 0.5 * d[1]], d])

    def post_impact_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Pinned ``(q5, dq5)`` at ``s = 0`` on the periodic orbit."""
        return self.configuration(0.0), self.configuration_ds(0.0) * self.sdot_plus

    def to_json(self) -> dict:
        """The stored form (JSON-compatible dict) of the gait."""
        return {
            "name": self.name, "stair_height": self.stair_height, "speed": self.speed,
            "joint_order": ["stance_hip", "stance_knee", "swing_hip", "swing_knee"],
            "alpha": self.alpha.tolist(), "theta_begin": self.theta_begin, "theta_end": self.theta_end,
            "sdot_plus": self.sdot_plus, "step_length": self.step_length, "step_time": self.step_time,
            "eigenvalue": self.eigenvalue, "residuals": self.residuals, "spec": self.spec,
        }

    @classmethod
    def from_json(cls, data: dict, where: str = "gait") -> "Gait":
        for key in ("name", "stair_height", "speed", "alpha", "theta_begin", "theta_end", "sdot_plus"):
            if key not in data:
                raise GaitError(f"{where}: missing key {key!r}")
        alpha = np.asarray(data["alpha"], dtype=float)
        if alpha.ndim != 2 or alpha.shape[0] != 4 or alpha.shape[1] < 4:
            raise GaitError(f"{where}: 'alpha' must have shape (4, M+1) with M >= 3, found {alpha.shape}")
        return cls(data["name"], float(data["stair_height"]), float(data["speed"]), alpha,
                   float(data["theta_begin"]), float(data["theta_end"]), float(data["sdot_plus"]),
                   float(data.get("step_length", "nan")), float(data.get("step_time", "nan")),
                   float(data.get("eigenvalue", "nan")), dict(data.get("residuals", {})),
                   dict(data.get("spec", {})))

    def save(self, folder: Path = GAIT_DIR) -> Path:
        """Write ``<folder>/<name>.json``.

        Parameters
        ----------
        folder : pathlib.Path
            Default ``models/gaits``.
        """
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{self.name}.json"
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        return path


def load_gait(name_or_path) -> Gait:
    """Load one gait.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A name of ``models/gaits/<name>.json`` or a path to a gait file.
    """
    p = Path(name_or_path)
    if not p.suffix:
        p = GAIT_DIR / f"{name_or_path}.json"
    if not p.exists():
        valid = sorted(f.stem for f in GAIT_DIR.glob("*.json"))
        raise GaitError(f"Invalid gait {str(name_or_path)!r}. Valid names: {valid}")
    return Gait.from_json(json.loads(p.read_text()), where=str(p))


def load_library() -> dict[str, Gait]:
    """Every stored gait, by name."""
    return {f.stem: load_gait(f) for f in sorted(GAIT_DIR.glob("*.json"))}


# --------------------------------------------------------------------------------------------------------------
# Zero dynamics of a given gait, for accurate (cvodes) verification
# --------------------------------------------------------------------------------------------------------------
def constraint_surface(alpha, th_b, th_e, s):
    """The pinned configuration on the virtual constraints at phase ``s``, and its first two phase derivatives.

    Parameters
    ----------
    alpha : casadi.DM or casadi.SX, shape (4, M+1)
        Bezier coefficients of the actuated joints (A.6), rad.
    th_b, th_e : float or casadi.SX
        Phase variable at the start and the end of the step (A.7), rad.
    s : float or casadi.SX
        Phase in [0, 1].

    Returns
    -------
    (Phi, Phi', Phi'') : tuple of casadi vectors, shape (5,)
        Stance-relative pinned order ``[pitch, st_hip, st_knee, sw_hip, sw_knee]``, rad (per unit phase).
    """
    dth = th_e - th_b
    hd, dhd, ddhd = bezier(alpha, s), bezier_ds(alpha, s), bezier_dds(alpha, s)
    phi = ca.vertcat(th_b + s * dth - hd[0] - 0.5 * hd[1], hd)
    dphi = ca.vertcat(dth - dhd[0] - 0.5 * dhd[1], dhd)
    ddphi = ca.vertcat(-ddhd[0] - 0.5 * ddhd[1], ddhd)
    return phi, dphi, ddphi


def zero_dynamics_terms(pinned: PinnedRabbitModel, phi, dphi, ddphi):
    """a(s), b(s) of the zero dynamics d(xi)/ds = -2 (a xi + b), and the pieces needed for u(s).

    Parameters
    ----------
    pinned : PinnedRabbitModel
        The stance-pinned model.
    phi, dphi, ddphi : casadi vectors, shape (5,)
        The surface and its phase derivatives (:func:`constraint_surface`).

    Returns
    -------
    (a, b, D, cv, G)
        The coefficients a and b, and the mass matrix, Coriolis vector and gravity vector on the surface.
    """
    D = pinned.D_fun(phi)
    cv = pinned.Cdq_fun(phi, dphi)          # C5(Phi, Phi') Phi' ; C5 dq is quadratic in dq
    G = pinned.G_fun(phi)
    den = ca.mtimes(D[0, :], dphi)
    a = (ca.mtimes(D[0, :], ddphi) + cv[0]) / den
    b = G[0] / den
    return a, b, D, cv, G


class ZeroDynamics:
    r"""Numerical zero dynamics of a stored :class:`Gait` (cvodes in the phase ``s``).

    Parameters
    ----------
    gait : Gait
    rabbit : RabbitModel, optional
    tol : float
        cvodes relative and absolute tolerance.
    """

    def __init__(self, gait: Gait, rabbit: RabbitModel | None = None, tol: float = 1e-13):
        self.gait = gait
        self.rabbit = rabbit or RabbitModel.from_toml()
        self.pinned = self.rabbit.pinned("right")
        s = ca.SX.sym("s")
        xi = ca.SX.sym("xi")
        phi, dphi, ddphi = constraint_surface(ca.DM(gait.alpha), gait.theta_begin, gait.theta_end, s)
        a, b, *_ = zero_dynamics_terms(self.pinned, phi, dphi, ddphi)
        self._int = ca.integrator("zd", "cvodes", {"x": xi, "t": s, "ode": -2 * (a * xi + b)}, 0.0, 1.0,
                                  {"abstol": tol, "reltol": tol})
        self._dphi_fun = ca.Function("dphi", [s], [dphi])
        self._phi_fun = ca.Function("phi", [s], [phi])

    def delta(self) -> float:
        r"""Impact ratio :math:`\delta = \dot s^+ / \dot s^-` and the invariance residual of the joint rows."""
        phi1 = np.asarray(self._phi_fun(1.0)).ravel()
        w = np.asarray(self.pinned.impact_reset_fun(phi1, self._dphi_fun(1.0))[1]).ravel()
        dth = self.gait.theta_end - self.gait.theta_begin
        return float(PHASE_ROW @ w / dth)

    def invariance_residual(self) -> float:
        """max |y(x+)|, |ydot(x+)| (rad, rad/s per unit sdot) of the impact of a surface state, (A.5)."""
        g = self.gait
        phi1 = np.asarray(self._phi_fun(1.0)).ravel()
        q5p, w, _ = self.pinned.impact_reset_fun(phi1, self._dphi_fun(1.0))
        q5p, w = np.asarray(q5p).ravel(), np.asarray(w).ravel()
        sdot_p = float(PHASE_ROW @ w / (g.theta_end - g.theta_begin))
        s_p = g.phase(q5p)
        y = q5p[1:] - bezier(g.alpha, s_p)
        ydot = w[1:] - bezier_ds(g.alpha, s_p) * sdot_p
        return float(max(np.max(np.abs(y)), np.max(np.abs(ydot))))

    def flow(self, xi0: float) -> float:
        """xi(1) from xi(0) (the linear ODE in s).

        Parameters
        ----------
        xi0 : float
            ``sdot^2`` at ``s = 0``, 1/s^2.
        """
        return float(self._int(x0=xi0)["xf"])

    def poincare(self, xi_plus: float) -> float:
        r"""Restricted Poincare map on :math:`\xi^+ = (\dot s^+)^2`: :math:`\delta^2\,\xi(1)`.

        Parameters
        ----------
        xi_plus : float
            Post-impact ``sdot^2``, 1/s^2.
        """
        return self.delta() ** 2 * self.flow(xi_plus)

    def fixed_point(self) -> tuple[float, float]:
        r"""Exact fixed point :math:`\xi^{+*}` and eigenvalue :math:`\delta^2 A` of the affine map."""
        d2 = self.delta() ** 2
        K = self.flow(0.0)
        A = self.flow(1.0) - K
        lam = d2 * A
        return d2 * K / (1.0 - lam), lam


# --------------------------------------------------------------------------------------------------------------
# Gait optimisation
# --------------------------------------------------------------------------------------------------------------
class GaitOptimizer:
    r"""Builds the HZD gait NLP of a :class:`GaitSpec` in CasADi and solves it with NLopt SLSQP.

    Decision vector ``p = [alpha_2..alpha_M (4(M-1), column-major by k), pitch_end, xi_plus]``.

    Parameters
    ----------
    spec : GaitSpec
    rabbit : RabbitModel, optional
    intervals : int
        Even number ``K`` of RK4 intervals in ``s`` for the zero dynamics and Simpson quadrature.
    """

    def __init__(self, spec: GaitSpec, rabbit: RabbitModel | None = None, intervals: int = 30):
        if intervals % 2:
            raise ValueError(f"intervals must be even, got {intervals}")
        self.spec = spec
        self.rabbit = rabbit or RabbitModel.from_toml()
        self.pinned = self.rabbit.pinned("right")
        self.K = intervals
        M = spec.degree
        self.M = M
        self.n_p = 4 * (M - 1) + 2
        p = ca.SX.sym("p", self.n_p)
        self._build(p)

    # ---- decision vector <-> coefficients ------------------------------------------------------------------
    def _alpha_of(self, p):
        """Full alpha (4, M+1) from p, with alpha_0 = R alpha_M (A.4) and alpha_1 from hybrid invariance."""
        M = self.M
        free = ca.reshape(p[:4 * (M - 1)], 4, M - 1)          # alpha_2 .. alpha_M
        pitch_e = p[4 * (M - 1)]
        aM = free[:, M - 2]
        aM1 = free[:, M - 3] if M > 2 else None
        a0 = ca.mtimes(ca.DM(RELABEL), aM)
        th_e = pitch_e + aM[0] + 0.5 * aM[1]
        th_b = pitch_e + aM[2] + 0.5 * aM[3]
        dth = th_e - th_b
        # Phi(1) and Phi'(1) need only alpha_{M-1}, alpha_M (M >= 3).
        dhd1 = M * (aM - aM1)
        phi1 = ca.vertcat(pitch_e, aM)
        dphi1 = ca.vertcat(dth - dhd1[0] - 0.5 * dhd1[1], dhd1)
        q5p, w, F1 = self.pinned.impact_reset_fun(phi1, dphi1)      # per unit sdot^-
        delta = ca.dot(ca.DM(PHASE_ROW), w) / dth
        # Hybrid invariance: joint rows of Delta Phi'(1) = delta Phi'(0) = delta M (alpha_1 - alpha_0).
        a1 = a0 + w[1:] / (delta * M)
        alpha = ca.horzcat(a0, a1, free)
        return alpha, th_b, th_e, delta, phi1, dphi1, F1, q5p, w

    def _build(self, p):
        sp, K, M = self.spec, self.K, self.M
        alpha, th_b, th_e, delta, phi1, dphi1, F1, q5p, w = self._alpha_of(p)
        xi_plus = p[-1]
        dth = th_e - th_b
        n_pts = 2 * K + 1
        a_s, b_s, u_nodes, lam_nodes, sw_nodes, phi_nodes = [], [], [], [], [], []
        terms = []
        for j in range(n_pts):
            s = j / (2 * K)
            phi, dphi, ddphi = constraint_surface(alpha, th_b, th_e, s)
            a, b, D, cv, G = zero_dynamics_terms(self.pinned, phi, dphi, ddphi)
            a_s.append(a)
            b_s.append(b)
            terms.append((phi, dphi, ddphi, D, cv, G, a, b))
        # RK4 in s on d(xi)/ds = -2(a xi + b), nodes at even j.
        h = 1.0 / K

        def f(j, x):
            return -2 * (a_s[j] * x + b_s[j])

        xi = [xi_plus]
        for i in range(K):
            x = xi[-1]
            k1 = f(2 * i, x)
            k2 = f(2 * i + 1, x + 0.5 * h * k1)
            k3 = f(2 * i + 1, x + 0.5 * h * k2)
            k4 = f(2 * i + 2, x + h * k3)
            xi.append(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        # Simpson weights on the K+1 nodes
        wS = np.ones(K + 1)
        wS[1:-1:2], wS[2:-1:2] = 4, 2
        wS *= h / 3
        xi_safe = [ca.fmax(x, 1e-6) for x in xi]
        T = sum(wS[i] / ca.sqrt(xi_safe[i]) for i in range(K + 1))
        cost = 0
        for i in range(K + 1):
            phi, dphi, ddphi, D, cv, G, a, b = terms[2 * i]
            x = xi[i]
            dds = -(a * x + b)
            ddq = dphi * dds + ddphi * x
            u = (ca.mtimes(D, ddq) + cv * x + G)[1:]
            _, lam = self.pinned.dynamics_fun(phi, dphi * ca.sqrt(xi_safe[i]), u)
            psw = self.pinned.swing_foot_position_fun(phi)
            u_nodes.append(u)
            lam_nodes.append(lam)
            sw_nodes.append(psw)
            phi_nodes.append(phi)
            cost += wS[i] * ca.sumsqr(u) / ca.sqrt(xi_safe[i])
        L = sw_nodes[-1][0]
        sd_minus = ca.sqrt(xi_safe[-1])
        v_sw_minus = self.pinned.swing_foot_velocity_fun(phi1, dphi1 * sd_minus)
        F = F1 * sd_minus
        v_old_stance = self.pinned.swing_foot_velocity_fun(q5p, w * sd_minus)   # after relabel: new swing foot
        eig = delta ** 2 * self._A_of(a_s, h)

        eq = [xi_plus - delta ** 2 * xi[-1],              # periodicity of the restricted Poincare map
              sw_nodes[-1][1] - sp.stair_height,           # touchdown on the next tread
              L / T - sp.speed]                             # average speed
        ineq = []
        names = []

        def add(vals, name):
            vals = ca.vertcat(*vals) if isinstance(vals, list) else vals
            ineq.append(vals)
            names.extend([name] * vals.numel())

        add([0.2 - dth], "theta_range")
        add([0.3 - x for x in xi], "sdot_min")           # sdot >= 0.55 1/s everywhere
        add([eig - sp.eig_max, -eig], "eigenvalue")
        U = ca.horzcat(*u_nodes)
        add(ca.vec(U) - sp.u_max, "torque")
        add(-ca.vec(U) - sp.u_max, "torque")
        for lam in lam_nodes:
            add([sp.fz_min - lam[1], lam[0] - sp.mu * lam[1], -lam[0] - sp.mu * lam[1]], "friction")
        hgt = sp.stair_height
        edge_shift = sp.edge_margin * float(np.sign(hgt))
        wd = 0.01
        for i in range(1, K):
            s = i / K
            xs, zs = sw_nodes[i][0], sw_nodes[i][1]
            ground = (0.5 * hgt * (1 + ca.tanh((xs - (0.5 * L - edge_shift)) / wd))
                      - 0.5 * hgt * (1 - ca.tanh((xs - (-0.5 * L - edge_shift)) / wd)))
            add([ground + sp.clearance * 4 * s * (1 - s) + 0.005 - zs], "clearance")
        for i in range(K + 1):
            ph = phi_nodes[i]
            add([0.05 - ph[2], 0.05 - ph[4], ph[2] - 1.6, ph[4] - 1.8], "knee")
            add([ph[0] - 0.35, -0.35 - ph[0]], "pitch")
        add([v_sw_minus[1] + 0.05], "touchdown_velocity")
        add([-F[1], F[0] - sp.mu * F[1], -F[0] - sp.mu * F[1]], "impact_impulse")
        add([-v_old_stance[1] + 0.0], "liftoff")
        add([0.2 - L, L - 0.7], "step_length")
        g_eq = ca.vertcat(*eq)
        g_in = ca.vertcat(*ineq)
        self.ineq_names = names
        self.cost_scale = 1e-3
        self.f_fun = ca.Function("f", [p], [cost * self.cost_scale, ca.gradient(cost * self.cost_scale, p)])
        self.eq_fun = ca.Function("geq", [p], [g_eq, ca.jacobian(g_eq, p)])
        self.in_fun = ca.Function("gin", [p], [g_in, ca.jacobian(g_in, p)])
        self.info_fun = ca.Function("info", [p], [alpha, th_b, th_e, delta, T, L, eig, cost, U,
                                                  ca.horzcat(*lam_nodes), ca.vertcat(*xi), F,
                                                  ca.horzcat(*sw_nodes)])

    @staticmethod
    def _A_of(a_s, h):
        """Homogeneous part A of xi(1) = A xi(0) + K with the same RK4 steps as the flow."""
        x = 1.0
        for i in range((len(a_s) - 1) // 2):
            def f(j, y):
                return -2 * a_s[j] * y
            k1 = f(2 * i, x)
            k2 = f(2 * i + 1, x + 0.5 * h * k1)
            k3 = f(2 * i + 1, x + 0.5 * h * k2)
            k4 = f(2 * i + 2, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    # ---- initial guess from inverse kinematics ----------------------------------------------------------------
    def initial_guess(self, step_length: float | None = None, pitch: float = 0.05) -> np.ndarray:
        """Least-squares Bezier fit of a hand-made walking motion (leg inverse kinematics), as a decision vector.

        Parameters
        ----------
        step_length : float, optional
            m (default 0.38 at 0.5 m/s, 0.42 at 0.75 m/s).
        pitch : float
            Torso pitch of the guess, rad.
        """
        sp, M = self.spec, self.M
        h = sp.stair_height
        L = step_length or (0.38 if sp.speed < 0.6 else 0.42)
        z0 = 0.74 - max(h, 0.0)
        z1 = z0 + h
        ss = np.linspace(0, 1, 21)
        rows = []
        for s in ss:
            xh, zh = -0.5 * L + L * s, z0 + (z1 - z0) * s
            xsw = -L + 2 * L * (3 * s ** 2 - 2 * s ** 3)
            zsw = -h + 2 * h * (3 * s ** 2 - 2 * s ** 3) + (0.08 + abs(h)) * math.sin(math.pi * s) ** 2
            joints = []
            for fx, fz in ((0.0, 0.0), (xsw, zsw)):
                rx, rz = fx - xh, fz - zh
                d = min(math.hypot(rx, rz), 0.795)
                knee = 2 * math.acos(d / 0.8)
                qbar = math.atan2(rx, rz) % (2 * math.pi)
                joints += [qbar - pitch - 0.5 * knee, knee]
            rows.append(joints)
        Y = np.array(rows)
        Bm = np.array([[math.comb(M, k) * s ** k * (1 - s) ** (M - k) for k in range(M + 1)] for s in ss])
        alpha = np.linalg.lstsq(Bm, Y, rcond=None)[0].T      # (4, M+1)
        p0 = np.concatenate([alpha[:, 2:].ravel(order="F"), [pitch], [((1 / (L / sp.speed))) ** 2]])
        return p0

    def bounds(self):
        """Box bounds ``(lb, ub)`` of the decision vector (hip and knee coefficients, end pitch, xi+)."""
        M = self.M
        lb, ub = [], []
        for _ in range(M - 1):
            lb += [math.pi - 1.3, 0.0, math.pi - 1.3, 0.0]
            ub += [math.pi + 1.3, 1.8, math.pi + 1.3, 1.8]
        lb += [-0.35, 0.3]
        ub += [0.35, 40.0]
        return np.array(lb), np.array(ub)

    # ---- solve ---------------------------------------------------------------------------------------------
    def solve(self, p0=None, maxeval: int = 3000, tol: float = 1e-10, verbose: bool = False):
        """SLSQP (NLopt) from ``p0``.

        Parameters
        ----------
        p0 : array_like, optional
            Initial decision vector (default :meth:`initial_guess`).
        maxeval : int
            Evaluation limit.
        tol : float
            Relative x and f tolerances.
        verbose : bool
            Print progress every 50 evaluations.

        Returns
        -------
        (p, result_code, seconds, evaluations)
        """
        import nlopt

        p0 = self.initial_guess() if p0 is None else np.asarray(p0, dtype=float)
        lb, ub = self.bounds()
        p0 = np.clip(p0, lb, ub)
        opt = nlopt.opt(nlopt.LD_SLSQP, self.n_p)
        opt.set_lower_bounds(lb)
        opt.set_upper_bounds(ub)
        count = [0]

        def obj(x, grad):
            count[0] += 1
            val, g = self.f_fun(x)
            if grad.size:
                grad[:] = np.asarray(g).ravel()
            v = float(val)
            if verbose and count[0] % 50 == 0:
                ge = np.asarray(self.eq_fun(x)[0]).ravel()
                gi = np.asarray(self.in_fun(x)[0]).ravel()
                print(count[0], v, np.max(np.abs(ge)), gi.max())
            return v if math.isfinite(v) else 1e10

        def ceq(result, x, grad):
            g, J = self.eq_fun(x)
            result[:] = np.asarray(g).ravel()
            if grad.size:
                grad[:] = np.asarray(J)

        def cin(result, x, grad):
            g, J = self.in_fun(x)
            result[:] = np.asarray(g).ravel()
            if grad.size:
                grad[:] = np.asarray(J)

        opt.set_min_objective(obj)
        n_eq = self.eq_fun.size1_out(0)
        n_in = self.in_fun.size1_out(0)
        opt.add_equality_mconstraint(ceq, np.full(n_eq, 1e-10))
        opt.add_inequality_mconstraint(cin, np.full(n_in, 1e-9))
        opt.set_xtol_rel(tol)
        opt.set_ftol_rel(tol)
        opt.set_maxeval(maxeval)
        t0 = time.perf_counter()
        try:
            p = opt.optimize(p0)
            code = opt.last_optimize_result()
        except nlopt.RoundoffLimited:
            p, code = opt.last_optimum_x() if hasattr(opt, "last_optimum_x") else p0, nlopt.ROUNDOFF_LIMITED
        return np.asarray(p), int(code), time.perf_counter() - t0, count[0]

    def violation(self, p) -> tuple[float, float]:
        """``(max |equality|, max inequality)`` of the NLP.

        Parameters
        ----------
        p : array_like
            Decision vector.
        """
        ge = np.asarray(self.eq_fun(p)[0]).ravel()
        gi = np.asarray(self.in_fun(p)[0]).ravel()
        return float(np.max(np.abs(ge))), float(gi.max())

    def to_gait(self, p, code: int = 0, seconds: float = 0.0, evaluations: int = 0) -> Gait:
        """Gait from the decision vector; the fixed point is then recomputed accurately (cvodes).

        Parameters
        ----------
        p : array_like
            Decision vector.
        code : int
            NLopt result code (recorded).
        seconds : float
            Optimisation time (recorded).
        evaluations : int
            Objective evaluations (recorded).
        """
        sp = self.spec
        alpha, th_b, th_e, delta, T, L, eig, cost, U, lam, xi, F, sw = self.info_fun(p)
        gait = Gait(sp.name, sp.stair_height, sp.speed, np.asarray(alpha), float(th_b), float(th_e),
                    float(math.sqrt(float(p[-1]))), float(L), float(T), float(eig))
        zd = ZeroDynamics(gait, self.rabbit)
        xi_star, lam_exact = zd.fixed_point()
        gait.sdot_plus = math.sqrt(xi_star)
        gait.eigenvalue = lam_exact
        ge, gi = self.violation(p)
        U, lam = np.asarray(U), np.asarray(lam)
        gait.residuals = {
            "nlp_max_equality": ge, "nlp_max_inequality": gi, "nlopt_result": code,
            "nlopt_seconds": round(seconds, 1), "nlopt_evaluations": evaluations,
            "cost_torque_squared": float(cost),
            "xi_plus_rk4": float(p[-1]), "xi_plus_exact": xi_star,
            "poincare_fixed_point_residual": abs(zd.poincare(xi_star) - xi_star),
            "hybrid_invariance": zd.invariance_residual(),
            "max_abs_torque": float(np.max(np.abs(U))),
            "max_friction_ratio": float(np.max(np.abs(lam[0] / lam[1]))),
            "min_normal_force": float(np.min(lam[1])),
            "impact_impulse": np.asarray(F).ravel().tolist(),
            "min_sdot": float(math.sqrt(max(float(np.min(np.asarray(xi))), 0.0))),
        }
        gait.spec = asdict(sp)
        return gait


def optimize_gait(spec: GaitSpec, rabbit: RabbitModel | None = None, step_lengths=(0.3, 0.4, 0.5),
                  verbose: bool = False) -> Gait:
    """Solve the gait NLP of ``spec`` from several initial step lengths; keep the feasible one of least cost.

    Parameters
    ----------
    spec : GaitSpec
    rabbit : RabbitModel, optional
    step_lengths : sequence of float
        Initial-guess step lengths, m (multi-start against local minima).
    verbose : bool

    Returns
    -------
    Gait
        With residuals; raises :class:`GaitError` if no start converged to a feasible point.
    """
    opt = GaitOptimizer(spec, rabbit)
    best = None
    for L0 in step_lengths:
        p, code, sec, n = opt.solve(opt.initial_guess(step_length=L0))
        ge, gi = opt.violation(p)
        cost = float(opt.f_fun(p)[0])
        if verbose:
            print(f"  {spec.name} L0={L0}: code {code}, {sec:.1f} s, eq {ge:.1e}, ineq {gi:.1e}, cost {cost:.4g}")
        if code > 0 and ge < 1e-8 and gi < 1e-7 and (best is None or cost < best[0]):
            best = (cost, p, code, sec, n)
    if best is None:
        raise GaitError(f"gait {spec.name!r}: no feasible solution from step lengths {list(step_lengths)}")
    return opt.to_gait(*best[1:])


def main(argv=None) -> int:
    """Regenerate the gait library: ``python -m models.hzd [name ...]`` (all 14 gaits when no name is given).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    """
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("names", nargs="*")
    args = ap.parse_args(argv)
    rabbit = RabbitModel.from_toml()
    for spec in library_specs():
        if args.names and spec.name not in args.names:
            continue
        g = optimize_gait(spec, rabbit, verbose=True)
        path = g.save()
        r = g.residuals
        print(f"{g.name}: L={g.step_length:.3f} m T={g.step_time:.3f} s eig={g.eigenvalue:.4f} "
              f"cost={r['cost_torque_squared']:.1f} -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
