"""Run metrics, accumulated online so that an interrupted run still reports what happened until then.

The metrics read signals by their ``[signals]`` alias (see ``docs/scenarios.md``):

``v_x``, ``v_y`` and ``v_x_des``, ``v_y_des``
    measured and commanded CoM velocity (m/s): velocity tracking error
    :math:`e_x = \\sqrt{\\tfrac{1}{N}\\sum_k (v_{x,k} - v^{des}_{x,k})^2}` over the base steps after
    ``metrics.settle_time``, and the error of the mean velocity :math:`|\\bar v_x - \\bar v^{des}_x|`.
``friction_ratio`` and ``mu``
    :math:`\\lVert f_t \\rVert / f_n` of the stance contact and the friction coefficient (``terrain.mu`` when
    no ``mu`` alias is given): worst ratio and worst ratio over :math:`\\mu` (> 1 means the friction cone was
    left, i.e. a slip).
Events of kinds ``impact``, ``slip``, ``step``, ``status`` and ``mode`` (``[[events]]``) are counted.
"""
from __future__ import annotations

import math


class MetricsAccumulator:
    """Online metrics of one run.

    Parameters
    ----------
    aliases : dict
        Alias name -> slot in the signal vector ``y``.
    mu_slot : int or None
        Slot of the friction coefficient when there is no ``mu`` alias (the terrain's ``mu``).
    settle_time : float
        Samples before this time (s) are left out of the velocity tracking error.
    """

    def __init__(self, aliases: dict, mu_slot: int | None, settle_time: float):
        self.settle_time = settle_time
        self.vel = [(aliases[v], aliases.get(f"{v}_des")) for v in ("v_x", "v_y") if v in aliases]
        self.vel_axes = [v for v in ("v_x", "v_y") if v in aliases]
        self.fr = aliases.get("friction_ratio")
        self.mu = aliases.get("mu", mu_slot)
        self.n = 0
        self.sq = [0.0] * len(self.vel)
        self.sum_v = [0.0] * len(self.vel)
        self.sum_des = [0.0] * len(self.vel)
        self.worst_fr = -math.inf
        self.worst_fr_mu = -math.inf
        self.worst_fr_time = None
        self.counts: dict[str, int] = {}

    def update(self, t: float, y) -> None:
        if self.fr is not None:
            r = float(y[self.fr])
            if r > self.worst_fr:
                self.worst_fr = r
            if self.mu is not None:
                mu = float(y[self.mu])
                q = r / mu if mu > 0 else math.inf
                if q > self.worst_fr_mu:
                    self.worst_fr_mu, self.worst_fr_time = q, t
        if self.vel and t >= self.settle_time:
            self.n += 1
            for i, (sv, sd) in enumerate(self.vel):
                v = float(y[sv])
                d = float(y[sd]) if sd is not None else 0.0
                self.sq[i] += (v - d) ** 2
                self.sum_v[i] += v
                self.sum_des[i] += d

    def count(self, kind: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def summary(self) -> dict:
        out: dict = {}
        if self.vel and self.n:
            rms = {a: math.sqrt(self.sq[i] / self.n) for i, a in enumerate(self.vel_axes)}
            out["velocity_tracking_error"] = {
                **{f"rms_{a[-1]}": v for a, v in rms.items()},
                "rms": math.sqrt(sum(v * v for v in rms.values())),
                **{f"mean_error_{a[-1]}": abs(self.sum_v[i] - self.sum_des[i]) / self.n
                   for i, a in enumerate(self.vel_axes)},
                "samples": self.n}
            out["mean_velocity"] = {a[-1]: self.sum_v[i] / self.n for i, a in enumerate(self.vel_axes)}
        else:
            out["velocity_tracking_error"] = None
        out["worst_friction_ratio"] = self.worst_fr if self.fr is not None and self.worst_fr > -math.inf else None
        out["worst_friction_ratio_over_mu"] = (self.worst_fr_mu if self.worst_fr_mu > -math.inf else None)
        out["worst_friction_ratio_time"] = self.worst_fr_time
        out["impacts"] = self.counts.get("impact", 0)
        out["slip_events"] = self.counts.get("slip", 0)
        out["footsteps"] = self.counts.get("step", 0)
        out["controller_status_events"] = self.counts.get("status", 0)
        out["mode_changes"] = self.counts.get("mode", 0) + self.counts.get("contact", 0)
        out["fmu_warnings"] = self.counts.get("fmu_warning", 0)
        out["fmu_errors"] = self.counts.get("fmu_error", 0)
        return out
