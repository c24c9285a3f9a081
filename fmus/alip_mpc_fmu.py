"""``alip_mpc.fmu`` driven from Python through fmpy, with the reference's input/output types.

Used by the MPC checks, the closed-loop simulations and the benchmarks. One :class:`MpcFmu` is one FMU
instance; every :meth:`MpcFmu.solve` sets all inputs, reads the outputs and (by default) takes one
communication step so that the warm start carries over to the next call, as in a co-simulation.
"""
from __future__ import annotations

import numpy as np

from controllers.alip_mpc import N_MAX, SLACK_KINDS, MpcInput, MpcResult

OUTPUTS = (["u_x", "u_y", "status", "iterations", "objective"]
           + [f"slack_{k}" for k in SLACK_KINDS]
           + [f"u_{a}_{j}" for j in range(N_MAX) for a in ("x", "y")])


def fmu_params(robot: str = "cassie", **kw) -> dict:
    """FMU parameters for ``robot`` (preset 0 Cassie, 1 Digit) plus overrides, per-step terrain on."""
    params = {"robot": ("cassie", "digit").index(robot), "per_step_terrain": 1}
    params.update(kw)
    return params


def input_values(inp: MpcInput) -> dict:
    """FMU input values of one :class:`MpcInput` (per-step terrain rows beyond the horizon repeat the last)."""
    t = np.atleast_2d(np.asarray(inp.terrain if inp.terrain is not None else [[inp.k_x, inp.k_y, inp.mu]],
                                 dtype=float))
    t = np.vstack([t, np.repeat(t[-1:], max(0, N_MAX - len(t)), axis=0)])[:N_MAX]
    x = np.asarray(inp.x, dtype=float)
    vals = {"x_c": x[0], "y_c": x[1], "L_x": x[2], "L_y": x[3], "t_in_step": inp.t_in_step,
            "stance": int(inp.stance), "k_x": inp.k_x, "k_y": inp.k_y, "mu": inp.mu,
            "v_x_des": inp.v_x_des, "v_y_des": inp.v_y_des}
    for j in range(N_MAX):
        vals[f"k_x_{j}"], vals[f"k_y_{j}"], vals[f"mu_{j}"] = t[j]
    return vals


class MpcFmu:
    """One instance of ``fmus/alip_mpc.fmu`` (built on first use).

    Parameters
    ----------
    params : dict
        FMU parameter values (see docs/fmus.md); e.g. from :func:`fmu_params`.
    N_s : int
        The horizon the parameters select (sizes the returned arrays).
    h : float
        Communication step (s) taken after each solve.
    """

    def __init__(self, params: dict, N_s: int, h: float = 0.004, instance_name: str = "alip_mpc"):
        from fmus import build
        from fmus.toolchain import harness

        decl = build.load_declaration("alip_mpc")
        path = build.ensure_built("alip_mpc")
        self.session = harness.FmpySession(path, decl, instance_name=instance_name)
        self.session.start(params)
        self.N, self.h, self.n = int(N_s), float(h), 0

    def solve(self, inp: MpcInput, step: bool = True) -> MpcResult:
        s = self.session
        s.set(input_values(inp))
        y = s.get(OUTPUTS)
        if step:
            s.call(s.fmu.doStep, self.n * self.h, self.h)
            self.n += 1
        U = np.array([[y[f"u_x_{j}"], y[f"u_y_{j}"]] for j in range(self.N)])
        slack_max = np.array([y[f"slack_{k}"] for k in SLACK_KINDS])
        return MpcResult(np.array([y["u_x"], y["u_y"]]), U, slack_max[None, :], int(y["status"]),
                         float(y["objective"]), int(y["iterations"]))

    def close(self) -> None:
        self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
