"""ALIP-MPC foot-placement controller (Gibson 2023, Sect. 3.3 and 4.3): configuration and problem semantics.

This module fixes *what* is solved; :mod:`controllers.alip_mpc_reference` solves it in Python with a trusted QP
solver (DAQP) on the literal sampled form (3.14), and ``controllers/qp/alip_mpc_core.c`` solves it in C (the
FMU ``alip_mpc.fmu``) on the exact two-samples-per-step reduction. Both must agree (``mpc.fmu_matches_reference``).

Problem (one call, current stance ``sigma``, horizon of ``N_s`` steps)
----------------------------------------------------------------------
* Initial condition (3.13): ``x_0 = exp(A max(T_s - t_in_step, 0)) x(t)``, the pre-impact state of the current
  step.
* Horizon step ``j = 0 .. N_s-1`` starts with impact ``j`` (foot placement ``u_j``); its stance sign is
  ``sigma (-1)^(j+1)``, its ground is terrain ``j`` (inputs ``k_x_j, k_y_j, mu_j``) -- the surface ``u_j``
  lands on. The current step's own terrain (``k_x, k_y, mu``) enters only the impact map (4.12) of impact 0.
* Dynamics (3.11)/(3.14): ``x_j^+ = x_j + B_j u_j``, ``x_{j+1} = exp(A T_s) x_j^+``; ``B_j`` is (3.12) or the
  dimensionally consistent (4.12) evaluated at the CoM velocity estimate at impact ``j`` (the exact predicted
  ``x_0`` for ``j = 0``, the desired state (3.21) for later impacts, so that the QP stays linear).
* Cost, form ``"cassie"`` (3.16): ``sum_{j=1}^{N_s-1} e_j^T Q e_j + e_N^T Q_f e_N``, ``e_j = x_j - x_j^des``
  with (3.21) for the stance that ends at impact ``j``; ``Q_f`` the DARE of the ``terminal_period``-step
  periodic error system (4.9)-(4.11). Form ``"digit"`` (4.6) adds ``sum_j (u_j - u_j^per)^T R (u_j - u_j^per)``
  (the deviation from the periodic footstep, docs/models.md) and uses the ``N_s``-periodic DARE by default.
  The state cost sits at step transitions in both forms (the green circles of Fig. 4.4).
* Constraints of horizon step ``j`` on the whole closed step ``tau in [0, T_s]`` after impact ``j``:
  mechanical ``x_com_min <= x_c <= x_com_max``; slip bounds (3.20), exact two-sided form of
  ``models.alip.slip_bounds``, on ``x_c`` (``k_x_j, mu_j``) and ``y_c`` (``k_y_j, mu_j``); sagittal foot
  placement ``u_x_min <= u_x,j <= u_x_max``; alternating lateral placement (4.14)
  ``u_y_min <= s_j u_y,j <= u_y_max`` with ``s_j = -sigma (-1)^j`` (the side of the swing foot).
* Slacks (4.13), one per kind and step, shared by both sides and all samples of that step, with Table 4.2's
  quadratic penalties ``S_x_com, S_slip (x and y), S_fp_x, S_fp_y`` and upper limits ``slack_*_max``.

Slack policy and status
-----------------------
A quadratic slack penalty is not exact: whenever a soft constraint binds, its slack is positive (the
multiplier ``y`` of the softened row equals ``2 S lambda``). So the default policy (``slack_policy = 0``) first
solves the *hard* problem (no slacks); only if it is infeasible is the slack problem (4.13) solved. Status
``0``: hard problem solved, every constraint holds. ``1``: hard problem infeasible, slack problem solved (the
slacks are reported). ``2``: even the slack problem with bounded slacks is infeasible (or the solver failed);
the output is the fallback, the unconstrained minimiser clipped to the outer foot-placement box
``[u_min - slack_fp_max, u_max + slack_fp_max]``. ``slack_policy = 1`` always solves the slack problem
(thesis-literal; status 1 whenever a slack exceeds ``slack_tol``).

Why two samples per step are exact
----------------------------------
Between impacts each CoM coordinate is ``a e^(l tau) + b e^(-l tau)``. Its second derivative is ``l^2`` times
itself, so an interior maximum has a negative value and an interior minimum a positive one. Every upper bound
here is ``>= 0`` and every lower bound ``<= 0`` (slip bounds contain 0 because ``mu > |k|``), hence the bound
holds on the whole step iff it holds at ``tau = 0`` (just after impact) and ``tau = T_s`` (just before the next).
The literal ``dt``-sampled form (3.14) plus the post-impact sample has exactly the same feasible set.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from models import alip, dare
from models.alip import AlipParams, load_alip_params, load_robot_table
from models.errors import ParameterError, SlipBoundError

N_MAX = 8                     # longest horizon the FMU supports (sizes of its fixed workspace)
FORMS = ("cassie", "digit")
IMPACT_MAPS = ("3.12", "4.12")
SLACK_KINDS = ("x_com", "slip_x", "slip_y", "fp_x", "fp_y")
STATUS_SOLVED, STATUS_SLACK, STATUS_FALLBACK = 0, 1, 2


@dataclass(frozen=True)
class AlipMpcConfig:
    """Every constant of one ALIP-MPC instance.

    Parameters
    ----------
    p : AlipParams
        Robot constants ``m, z_H, T_s, W, g``.
    N_s : int
        Robot-step horizon (1 .. 8).
    dt : float
        Intra-step sample period of (3.14) (s); must divide ``T_s``.
    form : {"cassie", "digit"}
        Cost (3.16) or (4.6).
    impact_map : {"3.12", "4.12"}
    terminal_period : int
        Period of the lifted system whose DARE gives the terminal cost; 0 means ``N_s``.
    Q, R : (4, 4), (2, 2) arrays
        State weight at step transitions, foot-placement weight (form "digit"; in form "cassie" only the DARE).
    x_com_min, x_com_max, u_x_min, u_x_max, u_y_min, u_y_max : float
        Bounds (m); ``u_y_*`` are magnitudes of the lateral step (4.14).
    S : (5,) array
        Slack penalties for ``SLACK_KINDS``.
    slack_max : (5,) array
        Upper limits of the slacks (m).
    slack_policy : int
        0: hard problem first, slacks only if infeasible; 1: always the slack problem.
    slack_tol : float
        Slack size (m) above which status 1 is reported under ``slack_policy = 1``.
    """

    p: AlipParams
    N_s: int = 4
    dt: float = 0.01
    form: str = "cassie"
    impact_map: str = "3.12"
    terminal_period: int = 2
    Q: np.ndarray = field(default_factory=lambda: np.eye(4))
    R: np.ndarray = field(default_factory=lambda: np.eye(2))
    x_com_min: float = -0.15
    x_com_max: float = 0.15
    u_x_min: float = -0.25
    u_x_max: float = 0.25
    u_y_min: float = 0.1
    u_y_max: float = 0.6
    S: np.ndarray = field(default_factory=lambda: np.array([1e8, 1e6, 1e6, 1e8, 1e6]))
    slack_max: np.ndarray = field(default_factory=lambda: np.full(5, 0.1))
    slack_policy: int = 0
    slack_tol: float = 1e-9

    def __post_init__(self):
        if int(self.N_s) != self.N_s or not 1 <= self.N_s <= N_MAX:
            raise ParameterError(f"N_s must be an integer in [1, {N_MAX}], got {self.N_s!r}")
        if self.form not in FORMS:
            raise ParameterError(f"form must be one of {FORMS}, got {self.form!r}")
        if self.impact_map not in IMPACT_MAPS:
            raise ParameterError(f"impact_map must be one of {IMPACT_MAPS}, got {self.impact_map!r}")
        if int(self.terminal_period) != self.terminal_period or not 0 <= self.terminal_period <= N_MAX:
            raise ParameterError(f"terminal_period must be an integer in [0, {N_MAX}], got {self.terminal_period!r}")
        if self.slack_policy not in (0, 1):
            raise ParameterError(f"slack_policy must be 0 or 1, got {self.slack_policy!r}")
        alip.sampled_step_matrices(self.p, self.dt)  # dt must divide T_s
        for lo, hi in (("x_com_min", "x_com_max"), ("u_x_min", "u_x_max"), ("u_y_min", "u_y_max")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ParameterError(f"{lo} = {getattr(self, lo)} must be < {hi} = {getattr(self, hi)}")
        if not (self.x_com_min <= 0.0 <= self.x_com_max):
            raise ParameterError("x_com_min <= 0 <= x_com_max is required (the whole-step exactness argument)")
        if self.u_y_min < 0.0:
            raise ParameterError(f"u_y_min is a magnitude and must be >= 0, got {self.u_y_min}")
        object.__setattr__(self, "Q", np.asarray(self.Q, dtype=float).reshape(4, 4))
        object.__setattr__(self, "R", np.asarray(self.R, dtype=float).reshape(2, 2))
        object.__setattr__(self, "S", np.asarray(self.S, dtype=float).reshape(5))
        object.__setattr__(self, "slack_max", np.asarray(self.slack_max, dtype=float).reshape(5))
        if np.any(self.S <= 0) or np.any(self.slack_max <= 0):
            raise ParameterError("slack penalties S and limits slack_max must be positive")

    @property
    def period(self) -> int:
        """Resolved terminal period (``terminal_period`` or ``N_s`` when 0)."""
        return int(self.terminal_period) or int(self.N_s)

    def with_(self, **kw) -> "AlipMpcConfig":
        """A copy with some fields replaced."""
        return replace(self, **kw)


def load_config(robot: str, **overrides) -> AlipMpcConfig:
    """Configuration of ``robot`` from ``models/data/alip_<robot>.toml`` ([alip] and [mpc]), with overrides."""
    p = load_alip_params(robot)
    t = load_robot_table(robot, "mpc")
    kw = dict(p=p, N_s=int(t["N_s"]), dt=float(t.get("dt", 0.01)), form=t["form"], impact_map=t["impact_map"],
              terminal_period=int(t["terminal_period"]), Q=np.array(t["Q"]), R=np.array(t["R"]),
              x_com_min=t["x_com_min"], x_com_max=t["x_com_max"], u_x_min=t["u_x_min"], u_x_max=t["u_x_max"],
              u_y_min=t["u_y_min"], u_y_max=t["u_y_max"],
              S=np.array([t["S_x_com"], t["S_slip"], t["S_slip"], t["S_fp_x"], t["S_fp_y"]]),
              slack_max=np.array([t["slack_x_com_max"], t["slack_slip_max"], t["slack_slip_max"],
                                  t["slack_fp_x_max"], t["slack_fp_y_max"]]))
    kw.update(overrides)
    return AlipMpcConfig(**kw)


@dataclass
class MpcInput:
    """Inputs of one solve (the FMU's input ports).

    Parameters
    ----------
    x : (4,) measured ALIP state ``[x_c, y_c, L_x, L_y]`` about the stance contact.
    t_in_step : float, time since the last impact (s), >= 0; the prediction (3.13) runs for
        ``max(T_s - t_in_step, 0)``.
    stance : +1 left, -1 right.
    k_x, k_y, mu : current step's ground slopes and friction (used by (4.12) at impact 0).
    terrain : (N, 3) per horizon step ``[k_x_j, k_y_j, mu_j]``; rows beyond ``N_s`` are ignored.
    v_x_des, v_y_des : velocity command (m/s).
    """

    x: np.ndarray
    t_in_step: float
    stance: int
    v_x_des: float = 0.0
    v_y_des: float = 0.0
    k_x: float = 0.0
    k_y: float = 0.0
    mu: float = 0.6
    terrain: np.ndarray | None = None

    def terrain_rows(self, N: int, default_mu: float = 0.6) -> np.ndarray:
        if self.terrain is None:
            return np.tile([0.0, 0.0, default_mu], (N, 1))
        t = np.atleast_2d(np.asarray(self.terrain, dtype=float))
        if t.shape[0] < N or t.shape[1] != 3:
            raise ParameterError(f"terrain must have shape (>= {N}, 3), got {t.shape}")
        return t[:N]


@dataclass
class MpcResult:
    """Outcome of one solve.

    Attributes
    ----------
    u : (2,) foot placement to apply (m).
    U : (N_s, 2) predicted foot placements of the horizon (m).
    slacks : (N_s, 5) slack of each kind per step (m), zero under status 0 and 2.
    status : 0, 1 or 2 (module docstring).
    objective : cost (3.16)/(4.6) including slack penalties and constant terms (0 under status 2).
    iterations : active-set iterations (reference: DAQP's).
    """

    u: np.ndarray
    U: np.ndarray
    slacks: np.ndarray
    status: int
    objective: float
    iterations: int = 0


# --------------------------------------------------------------------------------------------------------
# Pieces shared by both implementations' *semantics* (each implementation computes them itself)
# --------------------------------------------------------------------------------------------------------

def horizon_stances(sigma: int, N: int) -> np.ndarray:
    """Stance sign of horizon step ``j`` (after impact ``j``): ``sigma (-1)^(j+1)``."""
    return np.array([sigma * (-1) ** (j + 1) for j in range(N)])


def terminal_cost(cfg: AlipMpcConfig) -> np.ndarray:
    """``Q_f`` / ``Q_term``: DARE (4.11) of the ``period``-step lifted error system with (3.12), python-control."""
    return dare.periodic_terminal_cost(cfg.p, cfg.period, cfg.Q, cfg.R, method="control")


def impact_matrices(cfg: AlipMpcConfig, inp: MpcInput, x0: np.ndarray, terrain: np.ndarray,
                    xdes: np.ndarray) -> list[np.ndarray]:
    """``B_j``, j = 0..N_s-1: (3.12), or (4.12) at the velocity estimate at impact ``j``.

    The CoM velocity at impact ``j`` is ``v_x = L_y/(m z_H)``, ``v_y = -L_x/(m z_H)`` (3.10) and, moving parallel
    to the ground of the step that ends there, ``v_z = k_x v_x + k_y v_y``. It is evaluated at the predicted
    ``x_0`` for ``j = 0`` and at the desired pre-impact state ``x_j^des`` for ``j >= 1``; the slopes of ``B_j``
    are those of the landing ground (terrain ``j``).
    """
    N = cfg.N_s
    if cfg.impact_map == "3.12":
        return [alip.impact_B_312()] * N
    mz = cfg.p.m * cfg.p.z_H
    out = []
    for j in range(N):
        xs = x0 if j == 0 else xdes[j]
        kx_prev, ky_prev = (inp.k_x, inp.k_y) if j == 0 else terrain[j - 1, :2]
        vx, vy = xs[3] / mz, -xs[2] / mz
        vz = kx_prev * vx + ky_prev * vy
        out.append(alip.impact_B_412(cfg.p.m, terrain[j, 0], terrain[j, 1], (vx, vy, vz)))
    return out


def desired_sequence(cfg: AlipMpcConfig, sigma: int, v_x_des: float, v_y_des: float):
    """``(xdes, uper)``: desired pre-impact states (3.21) ``x_j^des`` for j = 0..N_s (stance ``sigma (-1)^j``)
    and periodic footsteps ``u_j^per`` for j = 0..N_s-1 (placed at the end of the step in stance ``sigma(-1)^j``)."""
    L_y, L_x_off = alip.desired_momenta(cfg.p, v_x_des, v_y_des)
    xdes = np.array([alip.desired_state(cfg.p, sigma * (-1) ** j, L_y, L_x_off) for j in range(cfg.N_s + 1)])
    uper = np.array([alip.periodic_foot_placement(cfg.p, sigma * (-1) ** j, L_y, L_x_off) for j in range(cfg.N_s)])
    return xdes, uper


def validate_input(cfg: AlipMpcConfig, inp: MpcInput) -> np.ndarray:
    """Check one input set; returns the (N_s, 3) terrain rows. Raises ParameterError / SlipBoundError."""
    x = np.asarray(inp.x, dtype=float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ParameterError(f"x must be 4 finite numbers, got {inp.x!r}")
    if not (np.isfinite(inp.t_in_step) and inp.t_in_step >= 0.0):
        raise ParameterError(f"t_in_step must be finite and >= 0, got {inp.t_in_step!r}")
    if inp.stance not in (1, -1):
        raise ParameterError(f"stance must be +1 (left) or -1 (right), got {inp.stance!r}")
    terrain = inp.terrain_rows(cfg.N_s)
    for j, (kx, ky, mu) in enumerate(terrain):
        for k in (kx, ky):
            try:
                alip.slip_bounds(mu, k, cfg.p.z_H)
            except SlipBoundError as exc:
                raise SlipBoundError(f"terrain of horizon step {j}: {exc}") from None
    return terrain


# --------------------------------------------------------------------------------------------------------
# Flat configuration vector (layout of ALIP_MPC_CFG_LEN in fmus/alip_mpc/alip_mpc_core.h)
# --------------------------------------------------------------------------------------------------------

CFG_LEN = 49


def config_vector(cfg: AlipMpcConfig, warm_start: bool = True, max_iter: int = 200) -> np.ndarray:
    """The configuration as the C core's flat vector (``alip_mpc_config_from_vector``)."""
    p = cfg.p
    v = [p.m, p.z_H, p.T_s, p.W, p.g, cfg.N_s, FORMS.index(cfg.form), IMPACT_MAPS.index(cfg.impact_map),
         cfg.terminal_period, *cfg.Q.ravel(), *cfg.R.ravel(), cfg.x_com_min, cfg.x_com_max, cfg.u_x_min,
         cfg.u_x_max, cfg.u_y_min, cfg.u_y_max, *cfg.S, *cfg.slack_max, cfg.slack_policy, cfg.slack_tol,
         int(warm_start), int(max_iter)]
    a = np.array(v, dtype=float)
    if a.size != CFG_LEN:
        raise AssertionError(f"config vector has {a.size} entries, expected {CFG_LEN}")
    return a


ROBOT_PRESETS = ("cassie", "digit")


def preset_function(name: str = "preset"):
    """CasADi function ``robot (0 Cassie, 1 Digit) -> configuration vector`` with the values of
    ``models/data/alip_<robot>.toml``; generated to C so that the FMU carries the data files' constants."""
    import casadi as ca

    robot = ca.SX.sym("robot")
    vecs = [ca.DM(config_vector(load_config(r))) for r in ROBOT_PRESETS]
    out = ca.if_else(robot > 0.5, vecs[1], vecs[0])
    return ca.Function(name, [robot], [out], ["robot"], ["config"])
