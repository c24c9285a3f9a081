"""Figures of thesis Appendix A from closed-loop runs on the symbolic RABBIT plant.

``python -m controllers.rabbit_plots [--out DIR]`` writes

* ``fig_a5_states_controls.png``: joint angles and torques of IO-NMPC on the 5 cm / 0.5 m/s ascent, 10 steps;
* ``fig_a6_friction.png``: |lam_x / lam_z| of IO-L and IO-NMPC on the 10 cm / 0.75 m/s ascent, mu = 0.9,
  150 N m limit, from a perturbed start;
* ``fig_a7_swing_height.png``: swing-foot height of IO-L and IO-NMPC with the (A.18) bound on flat ground;
* ``fig_a4_climb.gif``: stick-figure animation of the 5 cm ascent (stance leg red, swing leg blue).

The runs use the controller FMUs (``fmus/io_l_rabbit.fmu``, ``fmus/io_nmpc_rabbit.fmu``) through
:func:`cosim.verification.rabbit_checks._walk`; the co-simulation scenarios with ``plant_rabbit.fmu`` replace
the symbolic plant once that FMU exists.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _runs():
    from cosim.verification.rabbit_checks import _walk
    from fmus.io_nmpc_rabbit import declaration as d
    from models.hzd import load_gait
    from models.rabbit_symbolic import RabbitModel

    rabbit = RabbitModel.from_toml()
    runs = {}
    g5 = load_gait("ascent_h050p0mm_v050")
    runs["a5"] = (g5, _walk("io_nmpc_rabbit", d.gait_parameters(g5) | {"N": 10, "max_iter": 1}, g5, 10, 5e-3))
    g10 = load_gait("ascent_h100p0mm_v075")
    q5, dq5 = g10.post_impact_state()
    x0 = rabbit.pinned("right").to_floating(q5 + np.r_[0, 0, 0, 0.05, 0], 1.15 * dq5)
    p10 = d.gait_parameters(g10)
    runs["a6_iol"] = (g10, _walk("io_l_rabbit", p10 | {"tau_max": 150.0}, g10, 3, 1e-3, x0))
    runs["a6_nmpc"] = (g10, _walk("io_nmpc_rabbit", p10 | {"N": 10, "mu": 0.9, "u_max": 150.0, "max_iter": 1},
                                  g10, 3, 5e-3, x0))
    gf = load_gait("flat_v050")
    pf = d.gait_parameters(gf)
    runs["a7_iol"] = (gf, _walk("io_l_rabbit", pf, gf, 2, 5e-3))
    runs["a7_nmpc"] = (gf, _walk("io_nmpc_rabbit", pf | {"N": 20, "swing_constraint": 1, "z_min": 0.22,
                                                          "max_iter": 1}, gf, 2, 5e-3))
    return rabbit, runs


def _stance_relative(o):
    """Joint angles in stance-relative order per sample."""
    out = []
    for x, leg in zip(o["x"], o["stance"]):
        q = x[:7]
        out.append(q[[3, 4, 5, 6]] if leg == "right" else q[[5, 6, 3, 4]])
    return np.array(out)


def make_figures(out: Path) -> list[Path]:
    """Run the closed loops and write the figures into ``out``; returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    out.mkdir(parents=True, exist_ok=True)
    rabbit, runs = _runs()
    paths = []

    g, o = runs["a5"]
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    qj = _stance_relative(o)
    for i, lab in enumerate(("stance hip", "stance knee", "swing hip", "swing knee")):
        ax[0].plot(o["t"], qj[:, i], label=lab)
    ax[0].set_ylabel("joint angle (rad)")
    ax[0].legend(ncol=4, fontsize=8)
    ax[1].plot(o["t"], o["x"][:, 2], label="pitch")
    ax[1].plot(o["t"], o["x"][:, 1], label="hip height z (m)")
    ax[1].legend(fontsize=8)
    for i, lab in enumerate(("right hip", "right knee", "left hip", "left knee")):
        ax[2].plot(o["t"], o["tau"][:, i], label=lab)
    ax[2].set_ylabel("torque (N m)")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(ncol=4, fontsize=8)
    fig.suptitle("IO-NMPC, 5 cm ascent, 0.5 m/s, 10 steps (cf. Fig A.5)")
    paths.append(out / "fig_a5_states_controls.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for key, lab in (("a6_iol", "IO-L (1 kHz)"), ("a6_nmpc", "IO-NMPC (N = 10, 5 ms)")):
        _, o = runs[key]
        ax.plot(o["t"], o["friction_ratio"], label=f"{lab}: max {o['friction_ratio'].max():.2f}")
    ax.axhline(0.9, color="k", ls="--", label="mu = 0.9")
    ax.set_ylim(0, 2.2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|lam_x / lam_z|")
    ax.legend()
    ax.set_title("10 cm ascent, 0.75 m/s, 150 N m limit, perturbed start (cf. Fig A.6)")
    paths.append(out / "fig_a6_friction.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for key, lab in (("a7_iol", "IO-L"), ("a7_nmpc", "IO-NMPC (A.18)")):
        _, o = runs[key]
        first = np.array([lg == "right" for lg in o["stance"]])
        ax.plot(o["s"][first], o["swing_height"][first], label=lab)
    ax.add_patch(plt.Rectangle((0.45, 0.0), 0.15, 0.22, color="r", alpha=0.25, label="obstacle (z < 0.22 m)"))
    ax.set_xlabel("phase s")
    ax.set_ylabel("swing-foot height above stance foot (m)")
    ax.legend()
    ax.set_title("Flat ground, 0.5 m/s (cf. Fig A.7)")
    paths.append(out / "fig_a7_swing_height.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    g, o = runs["a5"]
    idx = np.arange(0, len(o["t"]), 4)
    fig, ax = plt.subplots(figsize=(9, 4))

    def frame(k):
        ax.clear()
        x = o["x"][idx[k]]
        leg = o["stance"][idx[k]]
        q = x[:7]
        L, h = g.step_length, g.stair_height
        for n in range(-1, 12):                        # treads: the k-th stance foot is mid-tread
            ax.plot([n * L - L / 2, n * L + L / 2], [n * h, n * h], "k-", lw=1)
            ax.plot([n * L + L / 2, n * L + L / 2], [n * h, (n + 1) * h], "k-", lw=1)
        hip = q[:2]
        head = hip + 0.63 * np.array([np.sin(q[2]), np.cos(q[2])])
        ax.plot([hip[0], head[0]], [hip[1], head[1]], "k-", lw=3)
        for side, col in ((leg, "r"), ("left" if leg == "right" else "right", "b")):
            i = 3 if side == "right" else 5
            a1 = q[2] + q[i]
            knee = hip + 0.4 * np.array([np.sin(a1), np.cos(a1)])
            foot = rabbit.foot_position(q, side)
            ax.plot([hip[0], knee[0], foot[0]], [hip[1], knee[1], foot[1]], col + "-", lw=2)
        ax.set_xlim(hip[0] - 1.0, hip[0] + 1.0)
        ax.set_ylim(hip[1] - 1.0, hip[1] + 0.6)
        ax.set_aspect("equal")
        ax.set_title(f"IO-NMPC 5 cm ascent, t = {o['t'][idx[k]]:.2f} s (stance red, swing blue)")

    anim = FuncAnimation(fig, frame, frames=len(idx))
    paths.append(out / "fig_a4_climb.gif")
    anim.save(paths[-1], writer=PillowWriter(fps=12))
    plt.close(fig)
    return paths


def main(argv=None) -> int:
    """Command line: ``python -m controllers.rabbit_plots --out results/rabbit_appendix_a``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/rabbit_appendix_a", help="output folder")
    args = ap.parse_args(argv)
    for p in make_figures(Path(args.out)):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
