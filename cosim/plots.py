"""PNG plots of a run (matplotlib, Agg backend): the signals a controls engineer looks at first.

Which plots are drawn depends on the ``[signals]`` aliases the scenario defines (see ``docs/scenarios.md``):

``alip_states.png``       x_c, y_c (m) and L_x, L_y (kg m^2/s), with impacts marked
``foot_placement.png``    u_x, u_y at each step (the value held at the impact) and the stance contact path
``velocity.png``          v_x, v_y against the commands v_x_des, v_y_des
``friction.png``          friction_ratio against mu (terrain.mu when no alias)
``com_height.png``        com_z minus the terrain height under the CoM
``torques.png``           every alias starting with ``tau_`` or ``torque`` (N m)
``joints.png``            every alias starting with ``q_`` (rad)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


MAX_POINTS = 20000  #: longer series are plotted every k-th sample


def _alias(result, name, stride=1):
    """The logged column of alias ``name`` (``signals.<name>`` for derived ones), or None."""
    sc = result.scenario
    if sc is None or name not in sc.data["signals"]:
        return None
    t = sc.data["signals"][name]
    col = t["signal"] if (t["gain"] == 1.0 and t["offset"] == 0.0) else f"signals.{name}"
    return result[col][::stride] if col in result.names else None


def _impact_times(result):
    return [e["time"] for e in result.events if e["kind"] == "impact"]


def write_plots(result, folder: Path) -> list[Path]:
    """Write the plots that the run's signals allow into ``folder``; return their paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stride = max(1, -(-len(result.time) // MAX_POINTS))
    t = result.time[::stride]
    written: list[Path] = []
    title = result.scenario.name if result.scenario is not None else "run"
    impacts = _impact_times(result)

    def save(fig, name):
        fig.suptitle(f"{title}: {name.removesuffix('.png').replace('_', ' ')}", fontsize=11)
        fig.tight_layout()
        p = folder / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    def mark_impacts(ax):
        for ti in impacts[:400]:
            ax.axvline(ti, color="0.85", lw=0.6, zorder=0)

    def mark_schedule(ax):
        for e in [e for e in result.events if e["kind"] == "schedule"][:50]:
            ax.axvline(e["time"], color="tab:purple", ls=":", lw=1.0)
            ax.annotate(f"{e['source']} = {e['value']}", (e["time"], 1.0), xycoords=("data", "axes fraction"),
                        fontsize=7, color="tab:purple", rotation=90, va="top", ha="right")

    def finish_time_plot(fig, ax, ylabel, name, mark, **legend):
        """Time axis, y label, event marks, legend, grid; then save."""
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        mark(ax)
        ax.legend(loc="upper right", **legend)
        ax.grid(alpha=0.3)
        save(fig, name)

    a = {n: _alias(result, n, stride) for n in ("x_c", "y_c", "L_x", "L_y", "u_x", "u_y", "v_x", "v_y", "v_x_des",
                                         "v_y_des", "friction_ratio", "mu", "com_z", "com_x", "com_y",
                                         "p_st_x", "p_st_y", "stance")}
    if any(a[n] is not None for n in ("x_c", "y_c", "L_x", "L_y")):
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for n in ("x_c", "y_c"):
            if a[n] is not None:
                axs[0].plot(t, a[n], label=n)
        for n in ("L_x", "L_y"):
            if a[n] is not None:
                axs[1].plot(t, a[n], label=n)
        axs[0].set_ylabel("CoM rel. stance (m)")
        axs[1].set_ylabel("ang. momentum (kg m²/s)")
        axs[1].set_xlabel("time (s)")
        for ax in axs:
            mark_impacts(ax)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="upper right")
            ax.grid(alpha=0.3)
        save(fig, "alip_states.png")

    if a["u_x"] is not None or a["u_y"] is not None:
        # the foot placement that took effect at each impact: the value held just before it
        idx = [max(int(np.searchsorted(t, ti, side="left")) - 1, 0) for ti in impacts]
        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        for n, mk in (("u_x", "o"), ("u_y", "s")):
            if a[n] is not None:
                axs[0].plot(t, a[n], lw=0.8, alpha=0.5)
                if idx:
                    axs[0].plot(t[idx], a[n][idx], mk, ms=4, label=f"{n} at impact")
                else:
                    axs[0].plot([], [], mk, label=n)
        axs[0].set_xlabel("time (s)")
        axs[0].set_ylabel("foot placement (m)")
        axs[0].legend()
        axs[0].grid(alpha=0.3)
        if a["p_st_x"] is not None and a["p_st_y"] is not None:
            axs[1].plot(a["p_st_x"], a["p_st_y"], "-", color="0.7", lw=0.8)
            st = a["stance"]
            colors = np.where(st > 0, "tab:blue", "tab:red") if st is not None else "tab:blue"
            axs[1].scatter(a["p_st_x"], a["p_st_y"], c=colors, s=12)
            axs[1].set_xlabel("stance contact x (m)")
            axs[1].set_ylabel("stance contact y (m)")
            axs[1].set_title("footholds (blue left, red right)", fontsize=9)
            axs[1].axis("equal")
            axs[1].grid(alpha=0.3)
        else:
            axs[1].axis("off")
        save(fig, "foot_placement.png")

    if a["v_x"] is not None or a["v_y"] is not None:
        fig, ax = plt.subplots(figsize=(8, 3.8))
        for n, c in (("v_x", "tab:blue"), ("v_y", "tab:orange")):
            if a[n] is not None:
                ax.plot(t, a[n], color=c, lw=0.9, label=n)
            if a[f"{n}_des"] is not None:
                ax.plot(t, a[f"{n}_des"], color=c, ls="--", label=f"{n}_des")
        finish_time_plot(fig, ax, "CoM velocity (m/s)", "velocity.png", mark_schedule)

    mu = a["mu"] if a["mu"] is not None else (result["terrain.mu"][::stride] if "terrain.mu" in result.names
                                               else None)
    if a["friction_ratio"] is not None:
        fig, ax = plt.subplots(figsize=(8, 3.8))
        ax.plot(t, a["friction_ratio"], lw=0.9, label="|f_t| / f_n")
        if mu is not None:
            ax.plot(t, mu, "k--", label="mu")
        finish_time_plot(fig, ax, "friction ratio", "friction.png", mark_schedule)

    if a["com_z"] is not None:
        fig, ax = plt.subplots(figsize=(8, 3.8))
        ground = np.zeros_like(t)
        if result.scenario is not None:
            pats = result.scenario.patches()
            from .master import _Terrain
            ter = _Terrain(pats, (None, None))
            xs = a["com_x"] if a["com_x"] is not None else np.zeros_like(t)
            ys = a["com_y"] if a["com_y"] is not None else np.zeros_like(t)
            ground = np.array([ter.patch_at(x, y).height(x, y) for x, y in zip(xs, ys)])
        ax.plot(t, a["com_z"] - ground, label="CoM height above terrain")
        finish_time_plot(fig, ax, "height (m)", "com_height.png", mark_impacts)

    sc = result.scenario
    for prefix, fname, ylabel in ((("tau_", "torque"), "torques.png", "torque (N m)"),
                                  (("q_",), "joints.png", "joint angle (rad)")):
        names = [n for n in (sc.data["signals"] if sc is not None else {}) if n.startswith(prefix)]
        cols = [(n, _alias(result, n, stride)) for n in names]
        cols = [(n, c) for n, c in cols if c is not None]
        if cols:
            fig, ax = plt.subplots(figsize=(8, 4))
            for n, c in cols:
                ax.plot(t, c, lw=0.9, label=n)
            finish_time_plot(fig, ax, ylabel, fname, mark_impacts, fontsize=8, ncol=2)
    return written
