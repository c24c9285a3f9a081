"""Figures of thesis Appendix A from co-simulation runs on the Simbody plant ``plant_rabbit.fmu``.

``python -m experiments.rabbit_plots [--out DIR] [--results DIR]`` writes

* ``fig_a5_states_controls.png``: joint angles and torques of IO-NMPC on the 5 cm / 0.5 m/s ascent, 10 steps
  (scenario ``rabbit_stairs_ascent_h050p0mm_v050_ionmpc``);
* ``fig_a6_friction.png``: the friction ratio ``|F_t / F_n|`` the stance foot demands under IO-L and IO-NMPC on
  the 10 cm / 0.75 m/s ascent from a perturbed start, 150 N m limit (the R9 scenarios with the plant's friction
  raised to mu = 5 so that the demand is seen instead of a slip), and the samples at which the bundled runs on
  mu = 0.9 ground slip;
* ``fig_a7_swing_height.png``: swing-foot height of IO-L and IO-NMPC with the (A.18) bound on flat ground (the
  R10 scenarios);
* ``fig_a4_climb.gif``: stick-figure animation of the 5 cm ascent (stance leg red, swing leg blue).

Bundled runs already written by ``cosim run <scenario> --out <results>/<scenario>`` (the main job) are read from
``--results``; the others run here, each in a fresh process (``cosim.verification.rabbit_plant_runs``).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

R9 = ("rabbit_stairs_r9_friction_iol", "rabbit_stairs_r9_friction_ionmpc")
R10 = ("rabbit_flat_r10_swing_iol", "rabbit_flat_r10_swing_ionmpc")
A5 = "rabbit_stairs_ascent_h050p0mm_v050_ionmpc"
MU_DEMAND = 5.0      # plant friction of the friction-demand runs


def _runs(results: Path | None):
    from cosim.verification.rabbit_plant_runs import load_run, run_scenarios

    runs, jobs = {}, []
    for name in (A5, *R9, *R10):
        r = load_run(results / name) if results is not None and (results / name).is_dir() else None
        if r is not None:
            runs[name] = r
        else:
            jobs.append((name, name, {}))
    jobs += [(f"{name}_demand", name, {"plant.mu": MU_DEMAND}) for name in R9]
    for (key, _, _), r in zip(jobs, run_scenarios([(sc, sets, None) for _, sc, sets in jobs], workers=2)):
        runs[key] = r
    return runs


def _stance_relative(q, stance):
    """Joint angles (stance hip, stance knee, swing hip, swing knee) per sample; ``stance`` -1 right, +1 left."""
    right = (np.asarray(stance) < 0)[:, None]
    return np.where(right, q[:, [3, 4, 5, 6]], q[:, [5, 6, 3, 4]])


def make_figures(out: Path, results: Path | None = None) -> list[Path]:
    """Run (or read) the co-simulations and write the figures into ``out``; returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from cosim.verification.rabbit_plant_runs import coordinates, phase, slip_samples, swing_height
    from experiments.rabbit_scenarios import R10_WINDOW, R10_Z_MIN
    from models.hzd import load_gait
    from models.rabbit_symbolic import RabbitModel

    out.mkdir(parents=True, exist_ok=True)
    rabbit = RabbitModel.from_toml()
    runs = _runs(results)
    paths = []
    tau_names = ("right_hip", "right_knee", "left_hip", "left_knee")

    r = runs[A5]
    q = coordinates(r)
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    qj = _stance_relative(q, r["plant.stance"])
    for i, lab in enumerate(("stance hip", "stance knee", "swing hip", "swing knee")):
        ax[0].plot(r.time, qj[:, i], label=lab)
    ax[0].set_ylabel("joint angle (rad)")
    ax[0].legend(ncol=4, fontsize=8)
    ax[1].plot(r.time, q[:, 2], label="torso pitch (rad)")
    ax[1].plot(r.time, q[:, 1], label="hip height z (m)")
    ax[1].legend(fontsize=8)
    for j in tau_names:
        ax[2].plot(r.time, r[f"controller.tau_{j}"], label=j.replace("_", " "))
    ax[2].set_ylabel("torque (N m)")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(ncol=4, fontsize=8)
    fig.suptitle("IO-NMPC on plant_rabbit.fmu, 5 cm ascent, 0.5 m/s, 10 steps (cf. Fig A.5)")
    paths.append(out / "fig_a5_states_controls.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for name, lab in zip(R9, ("IO-L (1 kHz)", "IO-NMPC (N = 10, dt = 1 ms, 1 kHz)")):
        d, b = runs[f"{name}_demand"], runs[name]
        fr = d["plant.friction_ratio"]
        ax.plot(d.time, fr, label=f"{lab}: max {fr.max():.2f}; slipping samples at mu = 0.9: {slip_samples(b)}")
    ax.axhline(0.9, color="k", ls="--", label="mu = 0.9")
    ax.set_ylim(0, 2.2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|F_t / F_n| at the stance foot")
    ax.legend(fontsize=8)
    ax.set_title(f"10 cm ascent, 0.75 m/s, 150 N m, perturbed start; plant mu = {MU_DEMAND:g} (cf. Fig A.6)",
                 fontsize=9)
    paths.append(out / "fig_a6_friction.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    gf = load_gait("flat_v050")
    for name, lab in zip(R10, ("IO-L", "IO-NMPC (A.18)")):
        r = runs[name]
        s, h = phase(r, gf, rabbit), swing_height(r, rabbit)
        first = np.cumsum(np.r_[0, np.diff(r["plant.stance"]) != 0]) == 0      # samples of the first step
        ax.plot(s[first], h[first], label=lab)
    ax.add_patch(plt.Rectangle((R10_WINDOW[0], 0.0), R10_WINDOW[1] - R10_WINDOW[0], R10_Z_MIN, color="r",
                               alpha=0.25, label=f"obstacle (z < {R10_Z_MIN} m)"))
    ax.set_xlabel("phase s")
    ax.set_ylabel("swing-foot height above stance foot (m)")
    ax.legend()
    ax.set_title("plant_rabbit.fmu, flat ground, 0.5 m/s, first step (cf. Fig A.7)")
    paths.append(out / "fig_a7_swing_height.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    r = runs[A5]
    g = load_gait("ascent_h050p0mm_v050")
    q = coordinates(r)
    idx = np.arange(0, len(r.time), max(1, int(round(0.02 / (r.time[1] - r.time[0])))))
    fig, ax = plt.subplots(figsize=(9, 4))
    L, h = g.step_length, g.stair_height

    def frame(k):
        ax.clear()
        qk, st = q[idx[k]], r["plant.stance"][idx[k]]
        for n in range(-1, 12):                        # the plant's stairs: first riser L/2 ahead of the start
            ax.plot([n * L - L / 2, n * L + L / 2], [n * h, n * h], "k-", lw=1)
            ax.plot([n * L + L / 2, n * L + L / 2], [n * h, (n + 1) * h], "k-", lw=1)
        hip = qk[:2]
        head = hip + 0.63 * np.array([np.sin(qk[2]), np.cos(qk[2])])
        ax.plot([hip[0], head[0]], [hip[1], head[1]], "k-", lw=3)
        stance = "right" if st < 0 else "left"
        for side, col in ((stance, "r"), ("left" if stance == "right" else "right", "b")):
            i = 3 if side == "right" else 5
            a1 = qk[2] + qk[i]
            knee = hip + 0.4 * np.array([np.sin(a1), np.cos(a1)])
            foot = rabbit.foot_position(qk, side)
            ax.plot([hip[0], knee[0], foot[0]], [hip[1], knee[1], foot[1]], col + "-", lw=2)
        ax.set_xlim(hip[0] - 1.0, hip[0] + 1.0)
        ax.set_ylim(hip[1] - 1.0, hip[1] + 0.6)
        ax.set_aspect("equal")
        ax.set_title(f"IO-NMPC on plant_rabbit.fmu, 5 cm ascent, t = {r.time[idx[k]]:.2f} s "
                     "(stance red, swing blue)", fontsize=9)

    anim = FuncAnimation(fig, frame, frames=len(idx))
    paths.append(out / "fig_a4_climb.gif")
    anim.save(paths[-1], writer=PillowWriter(fps=12))
    plt.close(fig)
    return paths


def main(argv=None) -> int:
    """Command line: ``python -m experiments.rabbit_plots --out DIR [--results DIR]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/rabbit_appendix_a", help="output folder")
    ap.add_argument("--results", default=None,
                    help="folder with runs written by `cosim run <scenario> --out <folder>/<scenario>` to reuse")
    args = ap.parse_args(argv)
    for p in make_figures(Path(args.out), Path(args.results) if args.results else None):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
