"""Thesis-style figures of walking runs (Cassie, issue 19; Digit, issue 20) from co-simulation results folders.

``python -m experiments.walking_plots RUN [RUN ...] [--label NAME ...] [--plant plant] [--mpc COMPONENT]
[--out DIR]`` writes, for the runs overlaid (e.g. ALIP-MPC and ALIP-1step on the same terrain):

``walking_velocity.png``   CoM velocity v_x, v_y, v_z (the plant's ``com_v*``) against time with each run's
                           commanded velocity (cf. thesis Fig 3.4)
``walking_friction.png``   one panel per run: the friction ratio |F_t| / F_n at the stance foot (the plant's
                           ``friction_ratio``), the ground's mu and the mu the MPC was told, the bound its slip
                           constraints (3.17)-(3.20) keep the ratio under in the ALIP approximation (cf. Fig 3.5)
``walking_slip.png``       one panel per run: friction ratio with slip events (``events.csv`` kind ``slip``) and
                           the lateral CoM offset from the stance contact (``com_rel_y``) against the slip bounds
                           (3.20) for the mu the MPC was told (cf. Figs 3.14, 3.15)
``walking_footholds.png``  top view: the stance contact point ``p_st`` over the terrain patches, each touchdown
                           (a change of ``stance``) marked, left blue, right red
``walking_momentum.png``   angular momentum about the stance contact L^x, L^y (the plant's ``L_x``, ``L_y``) and
                           the CoM's vertical velocity against time, the first touchdown on another terrain
                           patch (a flat-to-incline transition) marked (cf. Figs 3.10-3.13)

Every figure marks the end of a run that did not reach its stop time: the fall time (``metrics.fell_time``) of a
fall, or the last logged time of an interrupted run. Each figure function returns the matplotlib figure (its
lines carry the runs' labels) and writes a PNG when given a path.

Signals read (``<plant>`` and ``<mpc>`` are component names; the MPC's are optional): ``<plant>.com_vx/vy/vz``,
``<plant>.friction_ratio``, ``<plant>.com_rel_y``, ``<plant>.p_st_x/y``, ``<plant>.stance``; commands
``<mpc>.v_x_des``, ``<mpc>.v_y_des`` (logged, or the start values in the resolved scenario); the told mu
``<mpc>.mu`` (logged, or its start value; else not drawn); ``<mpc>`` defaults to the component playing the role
``foot_placement``. Inputs are logged only when named (``logging.variables = ["*", "mpc.mu", "mpc.v_x_des",
"mpc.v_y_des"]``); the ground's mu ``terrain.mu`` (logged when the scenario uses the terrain;
else the patch under ``p_st``); the slope ``terrain.k_y`` (else the patch's) and ``z_H`` (the MPC's start value).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim.master import _Terrain
from experiments.run_folder import ResultsFolderError, RunFolder, read_run_folder
from models.alip import SlipBoundError, slip_bounds

__all__ = ["foothold_figure", "friction_figure", "make_figures", "momentum_figure", "patch_change_time",
           "slip_figure", "touchdowns", "velocity_figure"]

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def _runs(runs) -> list[tuple[RunFolder, str]]:
    """[(RunFolder, label)] from folders, RunFolders or (folder, label) pairs (label default: the folder name)."""
    out = []
    for r in runs:
        src, label = r if isinstance(r, tuple) else (r, None)
        run = src if isinstance(src, RunFolder) else read_run_folder(src)
        out.append((run, label or run.folder.name))
    return out


def _need(run: RunFolder, columns: list[str], figure: str) -> None:
    missing = [c for c in columns if not run.has(c)]
    if missing:
        raise ResultsFolderError(f"{run.folder}: {figure} needs the column(s) {', '.join(missing)}, not logged; "
                                 f"logged: {', '.join(run.names)}")


def _foot_placement(run: RunFolder, mpc: str | None) -> str | None:
    """``mpc`` if given, else the run's component playing the role ``foot_placement`` (None if there is none)."""
    if mpc is not None:
        return mpc
    roles = [c for c, v in run.scenario.get("components", {}).items() if v.get("role") == "foot_placement"]
    return roles[0] if roles else None


def _series(run: RunFolder, component: str | None, variable: str) -> np.ndarray | None:
    """``component.variable`` as logged, else its start value in the resolved scenario held constant, else None."""
    if component is None:
        return None
    col = f"{component}.{variable}"
    if run.has(col):
        return run[col]
    v = run.parameter(component, variable)
    return None if v is None else np.full(len(run.time), float(v))


def _ground_mu(run: RunFolder, plant: str) -> np.ndarray:
    """The ground's friction coefficient under the stance contact: ``terrain.mu`` if logged, else the patches'."""
    if run.has("terrain.mu"):
        return run["terrain.mu"]
    ter = _Terrain(run.patches, (None, None))
    if run.has(f"{plant}.p_st_x") and run.has(f"{plant}.p_st_y"):
        return np.array([ter.patch_at(x, y).mu for x, y in zip(run[f"{plant}.p_st_x"], run[f"{plant}.p_st_y"])])
    return np.full(len(run.time), ter.patch_at(0.0, 0.0).mu)


def _mark_end(ax, run: RunFolder, colour: str, label: str) -> None:
    """A vertical line at the fall time, or at the last logged time of a run that did not complete."""
    m = run.metrics
    if run.fall_time is not None:
        ax.axvline(run.fall_time, color=colour, ls="--", lw=1.2, label=f"{label}: fell at {run.fall_time:.2f} s")
    elif m is None or not m.get("complete", False):
        reason = (m or {}).get("stop_reason", "no metrics")
        reason = reason if len(reason) <= 40 else reason[:37] + "..."   # the whole reason is in metrics.json
        ax.axvline(run.time[-1], color=colour, ls=":", lw=1.2, label=f"{label}: ended at {run.time[-1]:.2f} s ({reason})")


def _save(fig, out) -> None:
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)


def _figure(*args, **kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kw)


def velocity_figure(runs, plant: str = "plant", mpc: str | None = None, out=None):
    """CoM velocities of several runs against time with their commands (cf. Fig 3.4); lines labelled
    ``<label>`` (measured) and ``<label>: command``. Returns the figure (axes: v_x, v_y, v_z)."""
    runs = _runs(runs)
    fig, axs = _figure(3, 1, figsize=(8, 7), sharex=True)
    for (run, label), c in zip(runs, COLOURS * 4):
        _need(run, [f"{plant}.com_v{a}" for a in "xyz"], "the velocity figure")
        for ax, a in zip(axs, "xyz"):
            ax.plot(run.time, run[f"{plant}.com_v{a}"], color=c, lw=0.9, label=label)
            cmd = _series(run, _foot_placement(run, mpc), f"v_{a}_des") if a != "z" else None
            if cmd is not None:
                ax.plot(run.time, cmd, color=c, ls="--", lw=1.0, label=f"{label}: command")
            _mark_end(ax, run, c, label)
    for ax, a in zip(axs, "xyz"):
        ax.set_ylabel(f"v_{a} (m/s)")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("CoM velocity (cf. thesis Fig 3.4)", fontsize=11)
    fig.tight_layout()
    _save(fig, out)
    return fig


def friction_figure(runs, plant: str = "plant", mpc: str | None = None, out=None):
    """Friction ratio at the stance foot of each run (one panel each) with the ground's mu and the MPC's told mu
    (cf. Fig 3.5); lines labelled ``|F_t|/F_n``, ``ground mu``, ``MPC mu (slip bound)``. Returns the figure."""
    runs = _runs(runs)
    fig, axs = _figure(len(runs), 1, figsize=(8, 2.8 * len(runs) + 0.6), sharex=True, squeeze=False)
    for ax, (run, label), c in zip(axs[:, 0], runs, COLOURS * 4):
        _need(run, [f"{plant}.friction_ratio"], "the friction figure")
        ax.plot(run.time, run[f"{plant}.friction_ratio"], color=c, lw=0.9, label="|F_t|/F_n")
        ax.plot(run.time, _ground_mu(run, plant), "k-", lw=1.2, label="ground mu")
        told = _series(run, _foot_placement(run, mpc), "mu")
        if told is not None:
            ax.plot(run.time, told, "k--", lw=1.2, label="MPC mu (slip bound)")
        for e in run.events_of("schedule"):
            ax.axvline(e["time"], color="tab:purple", ls=":", lw=1.0)
        _mark_end(ax, run, "tab:red", label)
        ax.set_ylabel("friction ratio")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axs[-1, 0].set_xlabel("time (s)")
    fig.suptitle("friction ratio at the stance foot (cf. thesis Fig 3.5)", fontsize=11)
    fig.tight_layout()
    _save(fig, out)
    return fig


def _slip_bound_y(run: RunFolder, plant: str, z_H: float | None, told: np.ndarray | None):
    """Lateral slip bounds (3.20) per sample for the told mu and the slope k_y under the stance contact, or None
    (no told mu or no z_H); samples where (3.20) has no bound (mu <= |k|) are NaN."""
    if told is None or not z_H:
        return None
    if run.has("terrain.k_y"):
        k_y = run["terrain.k_y"]
    else:
        ter = _Terrain(run.patches, (None, None))
        k_y = np.array([ter.patch_at(x, y).k_y for x, y in zip(run[f"{plant}.p_st_x"], run[f"{plant}.p_st_y"])])
    lo, hi = np.full(len(told), np.nan), np.full(len(told), np.nan)
    for i, (mu, k) in enumerate(zip(told, k_y)):
        try:
            lo[i], hi[i] = slip_bounds(float(mu), float(k), float(z_H))
        except SlipBoundError:
            pass
    return lo, hi


def slip_figure(runs, plant: str = "plant", mpc: str | None = None, z_H: float | None = None, out=None):
    """Per run (a column each): friction ratio with the slip events and the fall time, and the lateral CoM offset
    ``com_rel_y`` with the slip bounds (3.20) for the told mu (cf. Figs 3.14, 3.15). ``z_H`` (m) defaults to the
    MPC's start value ``z_H`` in the resolved scenario (no bounds drawn when it is missing or 0, the FMU's "the
    robot's"). Returns the figure (axes rows: friction ratio, CoM offset)."""
    runs = _runs(runs)
    fig, axs = _figure(2, len(runs), figsize=(5.5 * len(runs), 6), sharex="col", squeeze=False)
    for j, (run, label) in enumerate(runs):
        _need(run, [f"{plant}.friction_ratio", f"{plant}.com_rel_y"], "the slip figure")
        a0, a1 = axs[0, j], axs[1, j]
        a0.plot(run.time, run[f"{plant}.friction_ratio"], lw=0.9, label="|F_t|/F_n")
        a0.plot(run.time, _ground_mu(run, plant), "k-", lw=1.2, label="ground mu")
        fp = _foot_placement(run, mpc)
        told = _series(run, fp, "mu")
        if told is not None:
            a0.plot(run.time, told, "k--", lw=1.2, label="MPC mu")
        slips = [e["time"] for e in run.events_of("slip")]
        for k, ts in enumerate(slips):
            a0.axvline(ts, color="tab:red", lw=0.6, alpha=0.6, label=f"slip events ({len(slips)})" if k == 0 else None)
        a1.plot(run.time, run[f"{plant}.com_rel_y"], lw=0.9, label="CoM y - p_st y")
        bounds = _slip_bound_y(run, plant, z_H if z_H is not None else run.parameter(fp, "z_H") if fp else None,
                               told)
        if bounds is not None:
            a1.plot(run.time, bounds[0], "k--", lw=1.0, label="slip bounds (3.20), MPC mu")
            a1.plot(run.time, bounds[1], "k--", lw=1.0)
        for ax in (a0, a1):
            _mark_end(ax, run, "tab:red", label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
        a0.set_title(label, fontsize=9)
        a0.set_ylabel("friction ratio")
        a1.set_ylabel("lateral CoM offset (m)")
        a1.set_xlabel("time (s)")
    fig.suptitle("slip and fall (cf. thesis Figs 3.14, 3.15)", fontsize=11)
    fig.tight_layout()
    _save(fig, out)
    return fig


def touchdowns(run: RunFolder, plant: str = "plant") -> np.ndarray:
    """Sample indices where the plant's ``stance`` changes (the first sample of each new stance)."""
    st = run[f"{plant}.stance"]
    return np.flatnonzero(np.diff(st) != 0) + 1


def foothold_figure(runs, plant: str = "plant", out=None):
    """Top view: the stance contact path ``p_st`` of each run over the terrain patches (shaded by mu, slope
    written on them), each touchdown marked (left blue, right red; one marker shape per run). Lines labelled
    ``<label>`` (the path) and ``<label>: touchdowns (left)`` / ``(right)``. Returns the figure."""
    import matplotlib.patches as mpatches

    runs = _runs(runs)
    fig, ax = _figure(figsize=(8, 6))
    xs, ys = [], []
    for (run, label), c, mk in zip(runs, COLOURS * 4, "osD^v<>" * 4):
        _need(run, [f"{plant}.p_st_x", f"{plant}.p_st_y", f"{plant}.stance"], "the foothold figure")
        x, y, st = run[f"{plant}.p_st_x"], run[f"{plant}.p_st_y"], run[f"{plant}.stance"]
        xs += [x.min(), x.max()]
        ys += [y.min(), y.max()]
        ax.plot(x, y, "-", color=c, lw=0.8, alpha=0.6, label=label)
        td = touchdowns(run, plant)
        for side, colour, name in ((1, "tab:blue", "left"), (-1, "tab:red", "right")):
            k = td[st[td] == side]
            ax.plot(x[k], y[k], mk, ls="none", mfc=colour, mec="k", ms=6, label=f"{label}: touchdowns ({name})")
        if run.fall_time is not None:
            i = min(int(np.searchsorted(run.time, run.fall_time)), len(run.time) - 1)
            ax.plot(x[i], y[i], "kx", ms=10, mew=2, label=f"{label}: fell at {run.fall_time:.2f} s")
    pad = 0.5
    box = (min(xs) - pad, max(xs) + pad, min(ys) - pad, max(ys) + pad)
    for p in runs[0][0].patches:
        x0, x1 = max(p.x[0], box[0]), min(p.x[1], box[1])
        y0, y1 = max(p.y[0], box[2]), min(p.y[1], box[3])
        if x0 >= x1 or y0 >= y1:
            continue
        ax.add_patch(mpatches.Rectangle((x0, y0), x1 - x0, y1 - y0, color="tan", alpha=min(0.15 + 0.3 * p.mu, 0.6),
                                        lw=0, zorder=0))
        ax.text(x0 + 0.05, y1 - 0.05, f"k = ({p.k_x:.3g}, {p.k_y:.3g}), mu = {p.mu:g}", fontsize=7, va="top")
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("stance contact points and touchdowns over the terrain (top view)", fontsize=10)
    fig.tight_layout()
    _save(fig, out)
    return fig


def patch_change_time(run: RunFolder, plant: str = "plant") -> float | None:
    """The first logged time the stance contact ``p_st`` stands on another terrain patch than at the start (a
    transition, e.g. flat ground to an incline), or None."""
    ter = _Terrain(run.patches, (None, None))
    x, y = run[f"{plant}.p_st_x"], run[f"{plant}.p_st_y"]
    first = ter.patch_at(x[0], y[0])
    for t, xi, yi in zip(run.time, x, y):
        if ter.patch_at(xi, yi) is not first:
            return float(t)
    return None


def momentum_figure(runs, plant: str = "plant", out=None):
    """L^x, L^y about the stance contact and the CoM's vertical velocity of several runs against time (cf. Figs
    3.10-3.13, flat ground to an incline); lines labelled ``<label>``, each run's first touchdown on another
    terrain patch marked ``<label>: onto patch at t s``. Returns the figure (axes: L^x, L^y, v_z)."""
    runs = _runs(runs)
    fig, axs = _figure(3, 1, figsize=(8, 7), sharex=True)
    for (run, label), c in zip(runs, COLOURS * 4):
        cols = [f"{plant}.L_x", f"{plant}.L_y", f"{plant}.com_vz"]
        _need(run, cols + [f"{plant}.p_st_x", f"{plant}.p_st_y"], "the momentum figure")
        t_patch = patch_change_time(run, plant)
        for ax, col in zip(axs, cols):
            ax.plot(run.time, run[col], color=c, lw=0.9, label=label)
            if t_patch is not None:
                ax.axvline(t_patch, color=c, ls="-.", lw=1.0, label=f"{label}: onto patch at {t_patch:.2f} s")
            _mark_end(ax, run, c, label)
    for ax, name in zip(axs, ("L^x (kg m^2/s)", "L^y (kg m^2/s)", "v_z (m/s)")):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("angular momentum about the stance contact and CoM vertical velocity (cf. Figs 3.10-3.13)",
                 fontsize=10)
    fig.tight_layout()
    _save(fig, out)
    return fig


def make_figures(runs, out, plant: str = "plant", mpc: str | None = None) -> list[Path]:
    """Write the five figures of the module docstring for ``runs`` (folders or (folder, label)) into ``out``."""
    import matplotlib.pyplot as plt

    runs = _runs(runs)
    out = Path(out)
    paths = []
    for name, f, kw in (("walking_velocity.png", velocity_figure, {"mpc": mpc}),
                        ("walking_friction.png", friction_figure, {"mpc": mpc}),
                        ("walking_slip.png", slip_figure, {"mpc": mpc}),
                        ("walking_footholds.png", foothold_figure, {}),
                        ("walking_momentum.png", momentum_figure, {})):
        paths.append(out / name)
        plt.close(f(runs, plant=plant, out=paths[-1], **kw))
    return paths


def main(argv=None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m experiments.walking_plots", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="results folders written by `cosim run --out`")
    ap.add_argument("--label", action="append", default=[], help="a label per run, in order (default: folder)")
    ap.add_argument("--plant", default="plant", help="plant component name (default plant)")
    ap.add_argument("--mpc", default=None, help="foot-placement (MPC) component name, for commands and told mu")
    ap.add_argument("--out", default="results/walking_figures", help="output folder")
    args = ap.parse_args(argv)
    if args.label and len(args.label) != len(args.runs):
        ap.error(f"--label given {len(args.label)} times for {len(args.runs)} runs")
    labels = args.label or [None] * len(args.runs)
    try:
        for p in make_figures(list(zip(args.runs, labels)), args.out, args.plant, args.mpc):
            print(p)
    except ResultsFolderError as e:
        print(f"walking_plots: error: {e}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
