"""The 3D angular-momentum linear inverted pendulum (3D-ALIP) of Gibson (2023), Chapter 3 and Sect. 4.3.

State ``x = [x_c, y_c, L_x, L_y]``: CoM position relative to the stance contact point (m) and angular
momentum about that point (kg m^2/s), in the heading frame. Foot placement ``u = [u_x, u_y]`` (m) is the
vector from the current stance contact to the next one. Stance sign ``sigma`` = +1 left, -1 right.

Everything here is closed form; the verification checks compare it with numerical integration (CVODES),
explicit force-ratio derivations and fixed-point residuals.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ParameterError, SlipBoundError, require_positive

DATA_DIR = Path(__file__).resolve().parent / "data"
STATE_NAMES = ("x_c", "y_c", "L_x", "L_y")


@dataclass(frozen=True)
class AlipParams:
    """Constants of the 3D-ALIP.

    Parameters
    ----------
    m : float
        Total mass (kg).
    z_H : float
        Constant CoM height above the (inclined) ground plane (m), (3.7).
    T_s : float
        Step duration (s).
    W : float
        Step width of the periodic gait (m), (3.21).
    g : float
        Gravitational acceleration (m/s^2).
    """

    m: float
    z_H: float
    T_s: float
    W: float = 0.0
    g: float = 9.81

    def __post_init__(self):
        for name in ("m", "z_H", "T_s", "g"):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))
        w = float(self.W)
        if not np.isfinite(w) or w < 0.0:
            raise ParameterError(f"parameter W must be a finite non-negative step width, got {self.W!r}")
        object.__setattr__(self, "W", w)

    @property
    def ell(self) -> float:
        """Natural frequency ``l = sqrt(g / z_H)`` (1/s)."""
        return float(np.sqrt(self.g / self.z_H))


def load_alip_params(robot: str | Path) -> AlipParams:
    """Load :class:`AlipParams` from ``models/data/alip_<robot>.toml`` (or a given TOML path).

    Raises
    ------
    FileNotFoundError, ParameterError
        Naming the file and the missing or invalid key.
    """
    path = Path(robot)
    if path.suffix != ".toml":
        path = DATA_DIR / f"alip_{robot}.toml"
    if not path.is_file():
        known = sorted(p.stem.removeprefix("alip_") for p in DATA_DIR.glob("alip_*.toml"))
        raise FileNotFoundError(f"{path}: no ALIP parameter file; known robots: {known}")
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    table = data.get("alip")
    if not isinstance(table, dict):
        raise ParameterError(f"{path}: missing table [alip] with keys m, z_H, T_s, W, g")
    missing = [k for k in ("m", "z_H", "T_s") if k not in table]
    if missing:
        raise ParameterError(f"{path}: [alip] is missing key(s) {missing}")
    unknown = sorted(set(table) - {"m", "z_H", "T_s", "W", "g"})
    if unknown:
        raise ParameterError(f"{path}: [alip] has unknown key(s) {unknown}; expected m, z_H, T_s, W, g")
    try:
        return AlipParams(**table)
    except ParameterError as exc:
        raise ParameterError(f"{path}: [alip] {exc}") from None


def load_robot_table(robot: str, table: str) -> dict:
    """Return table ``[table]`` of ``models/data/alip_<robot>.toml`` (e.g. ``mpc``)."""
    path = DATA_DIR / f"alip_{robot}.toml"
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    if table not in data:
        raise ParameterError(f"{path}: missing table [{table}]")
    return data[table]


# --------------------------------------------------------------------------------------------------------
# Continuous dynamics and exact discretisation
# --------------------------------------------------------------------------------------------------------

def alip_A(p: AlipParams) -> np.ndarray:
    r"""System matrix of the 3D-ALIP (3.10).

    .. math::
        \dot x = A x,\quad A = \begin{bmatrix} 0&0&0&\tfrac{1}{m z_H}\\ 0&0&-\tfrac{1}{m z_H}&0\\
        0&-mg&0&0\\ mg&0&0&0 \end{bmatrix}
    """
    a = 1.0 / (p.m * p.z_H)
    b = p.m * p.g
    return np.array([[0.0, 0.0, 0.0, a],
                     [0.0, 0.0, -a, 0.0],
                     [0.0, -b, 0.0, 0.0],
                     [b, 0.0, 0.0, 0.0]])


def transition(p: AlipParams, t: float) -> np.ndarray:
    r"""Exact transition matrix ``exp(A t)`` of (3.10) in closed form.

    The sagittal pair obeys :math:`\ddot x_c = \ell^2 x_c` with :math:`L_y = m z_H \dot x_c`, the lateral pair
    :math:`\ddot y_c = \ell^2 y_c` with :math:`L_x = -m z_H \dot y_c`, :math:`\ell = \sqrt{g/z_H}`:

    .. math::
        x_c(t) = \cosh(\ell t) x_c + \frac{\sinh(\ell t)}{m z_H \ell} L_y,\qquad
        L_y(t) = m z_H \ell \sinh(\ell t) x_c + \cosh(\ell t) L_y,

        y_c(t) = \cosh(\ell t) y_c - \frac{\sinh(\ell t)}{m z_H \ell} L_x,\qquad
        L_x(t) = -m z_H \ell \sinh(\ell t) y_c + \cosh(\ell t) L_x.

    Parameters
    ----------
    p : AlipParams
    t : float
        Duration (s); negative values give the inverse map.
    """
    lt = p.ell * float(t)
    c, s = np.cosh(lt), np.sinh(lt)
    k = p.m * p.z_H * p.ell
    return np.array([[c, 0.0, 0.0, s / k],
                     [0.0, c, -s / k, 0.0],
                     [0.0, -k * s, c, 0.0],
                     [k * s, 0.0, 0.0, c]])


def flow(p: AlipParams, x, t: float) -> np.ndarray:
    """State after flowing (3.10) for ``t`` seconds from ``x`` (4,)."""
    return transition(p, t) @ np.asarray(x, dtype=float)


# --------------------------------------------------------------------------------------------------------
# Impact maps
# --------------------------------------------------------------------------------------------------------

def impact_B_312() -> np.ndarray:
    r"""Impact input matrix (3.12): the state is re-expressed about the new contact, momentum unchanged.

    .. math:: x^+ = x^- + B u,\quad B = \begin{bmatrix} -1&0&0&0\\ 0&-1&0&0\end{bmatrix}^T
    """
    return np.array([[-1.0, 0.0], [0.0, -1.0], [0.0, 0.0], [0.0, 0.0]])


def impact_B_412(m: float, k_x: float, k_y: float, v_eos) -> np.ndarray:
    r"""Slope- and velocity-aware impact input matrix, the dimensionally consistent form of (4.12).

    Transferring the angular momentum from the old contact ``p_old`` to the new contact
    ``p_new = p_old + [u_x, u_y, k_x u_x + k_y u_y]`` (the new contact lies on the slope) gives
    :math:`L^+ = L^- + (p_{old} - p_{new}) \times m v`, with ``v`` the CoM velocity at the end of the step:

    .. math::
        \Delta L_x = m\,[k_x v_y\,u_x + (k_y v_y - v_z)\,u_y],\qquad
        \Delta L_y = m\,[(v_z - k_x v_x)\,u_x - k_y v_x\,u_y].

    (4.12) as printed lacks the factor ``m``: its entries are velocities while the state holds angular momenta.

    Parameters
    ----------
    m : float
        Mass (kg).
    k_x, k_y : float
        Slopes ``tan(alpha)`` of the ground plane.
    v_eos : array_like, shape (3,)
        CoM velocity ``(v_x, v_y, v_z)`` at the end of the step (m/s).
    """
    m = require_positive("m", m)
    vx, vy, vz = (float(v) for v in v_eos)
    return np.array([[-1.0, 0.0],
                     [0.0, -1.0],
                     [m * k_x * vy, m * (k_y * vy - vz)],
                     [m * (vz - k_x * vx), -m * k_y * vx]])


def apply_impact(x, u, B) -> np.ndarray:
    """Reset (3.11): ``x+ = x- + B u``."""
    return np.asarray(x, dtype=float) + np.asarray(B, dtype=float) @ np.asarray(u, dtype=float)


# --------------------------------------------------------------------------------------------------------
# Step-to-step maps
# --------------------------------------------------------------------------------------------------------

def predict_end_of_step(p: AlipParams, x, t_remaining: float) -> np.ndarray:
    r"""Prediction (3.13) of the pre-impact state: :math:`\hat x = \exp(A (k T_s - t)) x(t)`."""
    if not np.isfinite(t_remaining) or t_remaining < 0.0:
        raise ParameterError(f"t_remaining must be finite and >= 0, got {t_remaining!r}")
    return flow(p, x, t_remaining)


def sampled_step_matrices(p: AlipParams, dt: float) -> tuple[np.ndarray, int]:
    """``(A_dt, N_dt)`` of the sampled dynamics (3.14): ``A_dt = exp(A dt)`` and ``N_dt = T_s / dt`` (integer)."""
    dt = require_positive("dt", dt)
    n = int(round(p.T_s / dt))
    if n < 1 or abs(n * dt - p.T_s) > 1e-12 * max(1.0, p.T_s):
        raise ParameterError(f"dt must divide T_s = {p.T_s} into an integer number of samples, got dt = {dt}")
    return transition(p, dt), n


def sampled_trajectory(p: AlipParams, x0, U, dt: float, B=None) -> np.ndarray:
    r"""Intra-step samples of (3.14) over ``len(U)`` steps.

    .. math::
        x_{i+1} = A_{\delta t}(x_i + B u_{fp,j}) \text{ if } i = j N_{\delta t},\ \text{else } A_{\delta t} x_i

    Parameters
    ----------
    x0 : (4,) pre-impact state at the end of the current step (from (3.13)).
    U : (N_s, 2) foot placements, the first applied at ``x0``.
    B : (4, 2) or sequence of (4, 2), optional; impact matrix per step (default (3.12)).

    Returns
    -------
    X : (N_s * N_dt + 1, 4) samples, ``X[0] = x0`` (pre-impact), ``X[j N_dt]`` the pre-impact state of step j.
    """
    A_dt, n = sampled_step_matrices(p, dt)
    U = np.atleast_2d(np.asarray(U, dtype=float))
    Bs = _impact_list(B, len(U))
    X = [np.asarray(x0, dtype=float)]
    for i in range(len(U) * n):
        j, r = divmod(i, n)
        xi = X[-1] + Bs[j] @ U[j] if r == 0 else X[-1]
        X.append(A_dt @ xi)
    return np.array(X)


def _impact_list(B, n_steps: int) -> list[np.ndarray]:
    if B is None:
        return [impact_B_312()] * n_steps
    B = np.asarray(B, dtype=float)
    if B.ndim == 2:
        return [B] * n_steps
    if B.shape[0] != n_steps:
        raise ParameterError(f"B must be one (4, 2) matrix or {n_steps} of them, got shape {B.shape}")
    return list(B)


def periodic_step_system(p: AlipParams, n_steps: int, B=None) -> tuple[np.ndarray, np.ndarray]:
    r"""Lifted ``n_steps``-step map between pre-impact states, (4.9) and (4.10).

    .. math::
        x_{Np,k+1} = A_{Np} x_{Np,k} + B_{Np} [u_1; \dots; u_N],\quad
        A_{Np} = \bar A^N,\quad B_{Np} = [\bar A^N B_1, \bar A^{N-1} B_2, \dots, \bar A B_N]

    with :math:`\bar A = \exp(A T_s)`; (4.9) is ``n_steps = 1`` (``A_1p = Ā``, ``B_1p = Ā B``).
    """
    if int(n_steps) != n_steps or n_steps < 1:
        raise ParameterError(f"n_steps must be a positive integer, got {n_steps!r}")
    n_steps = int(n_steps)
    Abar = transition(p, p.T_s)
    Bs = _impact_list(B, n_steps)
    A_np = np.linalg.matrix_power(Abar, n_steps)
    cols = [np.linalg.matrix_power(Abar, n_steps - j) @ Bs[j] for j in range(n_steps)]
    return A_np, np.hstack(cols)


# --------------------------------------------------------------------------------------------------------
# Periodic orbit (3.21) and velocity commands
# --------------------------------------------------------------------------------------------------------

def _check_sigma(sigma) -> int:
    if sigma not in (1, -1, 1.0, -1.0):
        raise ParameterError(f"stance sigma must be +1 (left) or -1 (right), got {sigma!r}")
    return int(sigma)


def desired_momenta(p: AlipParams, v_x_des: float, v_y_des: float) -> tuple[float, float]:
    r"""Momentum targets of the periodic orbit whose average velocity is ``(v_x_des, v_y_des)``.

    Over one periodic step the CoM advances :math:`u_x = 2 x_c^{des}` in :math:`T_s`, and over two steps it
    moves sideways by :math:`-4 \tanh(\ell T_s/2) L^{x,offset} / (m z_H \ell)`, so

    .. math::
        L^{y,des} = \frac{m z_H \ell T_s}{2\tanh(\ell T_s/2)} v_x^{des},\qquad
        L^{x,offset} = -\frac{m z_H \ell T_s}{2\tanh(\ell T_s/2)} v_y^{des}.
    """
    gain = p.m * p.z_H * p.ell * p.T_s / (2.0 * np.tanh(p.ell * p.T_s / 2.0))
    return gain * float(v_x_des), -gain * float(v_y_des)


def desired_state(p: AlipParams, sigma: int, L_y_des: float, L_x_offset: float = 0.0,
                  printed: bool = False) -> np.ndarray:
    r"""Desired pre-impact state at the end of a step in stance ``sigma``, (3.21).

    .. math::
        x^{des} = \Big[\tfrac{\tanh(\ell T_s/2)}{m z_H \ell} L^{y,des},\;
        -\tfrac{1}{2}\sigma W - \tfrac{\tanh(\ell T_s/2)}{m z_H \ell} L^{x,offset},\;
        \tfrac{1}{2}\sigma m z_H \ell W \tanh(\ell T_s/2) + L^{x,offset},\; L^{y,des}\Big]

    The ``y_c`` entry carries the lateral analogue of the sagittal term: only with it is the state a fixed
    point of the 2-step periodic map when :math:`L^{x,offset} \ne 0`. ``printed=True`` returns (3.21) exactly
    as printed in the thesis (``y_c = -sigma W / 2``), which is periodic only for a zero offset.
    """
    sigma = _check_sigma(sigma)
    th = np.tanh(p.ell * p.T_s / 2.0)
    k = p.m * p.z_H * p.ell
    y_shift = 0.0 if printed else -th / k * float(L_x_offset)
    return np.array([th / k * float(L_y_des),
                     -0.5 * sigma * p.W + y_shift,
                     0.5 * sigma * k * p.W * th + float(L_x_offset),
                     float(L_y_des)])


def periodic_foot_placement(p: AlipParams, sigma: int, L_y_des: float, L_x_offset: float = 0.0) -> np.ndarray:
    """Foot placement at the end of a step in stance ``sigma`` that keeps the orbit of :func:`desired_state`.

    Pre-impact state ``x_a`` (stance sigma) must flow, after the reset ``x_a + B u``, to ``x_b`` (stance -sigma):
    ``u = -(B^T)(exp(-A T_s) x_b - x_a)`` restricted to positions (the momenta match by construction).
    """
    xa = desired_state(p, sigma, L_y_des, L_x_offset)
    xb = desired_state(p, -sigma, L_y_des, L_x_offset)
    post = transition(p, -p.T_s) @ xb
    return xa[:2] - post[:2]


# --------------------------------------------------------------------------------------------------------
# Friction slip bounds (3.17)-(3.20)
# --------------------------------------------------------------------------------------------------------

def slip_bounds(mu: float, k: float, z_H: float, under_approximate: bool = False) -> tuple[float, float]:
    r"""Exact two-sided slip bounds on the CoM offset along one axis, from (3.17)-(3.19).

    With the leg force along the CoM vector, :math:`F_x/F_z = x_c/(k x_c + z_H)` (3.18), and the Coulomb
    condition :math:`|F_T| \le \mu F_N` in the slope frame (3.17) gives

    .. math::
        -\frac{(\mu + k) z_H}{1 + k^2} \;\le\; x_c \;\le\; \frac{(\mu - k) z_H}{1 + k^2}.

    (3.20) prints the symmetric form :math:`|x_c| \le (\mu - k) z_H/(1+k^2)`, which is not conservative on
    the lower side when ``k < 0`` (downhill). ``under_approximate=True`` replaces ``mu`` by ``mu/sqrt(2)``, the
    linearised under-approximation of the Coulomb cone mentioned after (3.20).

    Parameters
    ----------
    mu : float
        Friction coefficient (> 0).
    k : float
        Slope ``tan(alpha)`` along the axis.
    z_H : float
        CoM height above the ground plane (m).

    Returns
    -------
    (lower, upper) : tuple of float, m

    Raises
    ------
    SlipBoundError
        If ``mu <= |k|`` (the robot slips even with the CoM above the contact) or ``mu |k| >= 1``.
    """
    mu = require_positive("mu", mu)
    z_H = require_positive("z_H", z_H)
    k = float(k)
    if not np.isfinite(k):
        raise ParameterError(f"slope k must be finite, got {k!r}")
    if under_approximate:
        mu = mu / np.sqrt(2.0)
    if mu <= abs(k):
        raise SlipBoundError(f"slip bound vanishes: friction coefficient mu = {mu:g} must exceed the slope "
                             f"|k| = {abs(k):g} (|tan(angle)|)")
    if mu * abs(k) >= 1.0:
        raise SlipBoundError(f"slip bound undefined: mu * |k| = {mu * abs(k):g} must be < 1 (mu = {mu:g}, k = {k:g})")
    d = 1.0 + k * k
    return -(mu + k) * z_H / d, (mu - k) * z_H / d


def friction_ratio(x_c: float, k: float, z_H: float) -> float:
    r"""Tangential over normal ground force in the slope frame for CoM offset ``x_c``, (3.17)-(3.18).

    The force points along the leg, :math:`(F_x, F_z) \propto (x_c, k x_c + z_H)`; rotating by the slope angle
    :math:`\alpha = \arctan k` gives :math:`F_T = \cos\alpha F_x + \sin\alpha F_z`,
    :math:`F_N = -\sin\alpha F_x + \cos\alpha F_z`.
    """
    a = np.arctan(k)
    fx, fz = x_c, k * x_c + z_H
    ft = np.cos(a) * fx + np.sin(a) * fz
    fn = -np.sin(a) * fx + np.cos(a) * fz
    return float(ft / fn)


# --------------------------------------------------------------------------------------------------------
# ALIP-1step: one-step-ahead deadbeat foot placement [8]
# --------------------------------------------------------------------------------------------------------

def one_step_foot_placement(p: AlipParams, x, t_remaining: float, sigma: int, v_x_des: float,
                            v_y_des: float = 0.0) -> np.ndarray:
    r"""Foot placement of the one-step-ahead controller [8] (Gong and Grizzle), the thesis's ALIP-1step.

    Predict the pre-impact state :math:`\hat x^-` with (3.13). After the impact, the momentum at the end of
    the next step (stance :math:`-\sigma`) is
    :math:`L_y^{next} = m z_H \ell \sinh(\ell T_s)(\hat x_c^- - u_x) + \cosh(\ell T_s)\hat L_y^-` and
    :math:`L_x^{next} = -m z_H \ell \sinh(\ell T_s)(\hat y_c^- - u_y) + \cosh(\ell T_s)\hat L_x^-`.
    Setting them to the periodic targets of :func:`desired_state` for stance :math:`-\sigma` gives

    .. math::
        u_x = \hat x_c^- - \frac{L_y^{des} - \cosh(\ell T_s)\hat L_y^-}{m z_H \ell \sinh(\ell T_s)},\qquad
        u_y = \hat y_c^- - \frac{\cosh(\ell T_s)\hat L_x^- - L_x^{des}(-\sigma)}{m z_H \ell \sinh(\ell T_s)}.

    Position states are not regulated and no constraints are imposed (flat-ground model, as in [8]).
    """
    sigma = _check_sigma(sigma)
    xm = predict_end_of_step(p, x, t_remaining)
    L_y_des, L_x_off = desired_momenta(p, v_x_des, v_y_des)
    target = desired_state(p, -sigma, L_y_des, L_x_off)
    lt = p.ell * p.T_s
    k = p.m * p.z_H * p.ell
    c, s = np.cosh(lt), np.sinh(lt)
    u_x = xm[0] - (target[3] - c * xm[3]) / (k * s)
    u_y = xm[1] - (c * xm[2] - target[2]) / (k * s)
    return np.array([u_x, u_y])
