"""3D stick-figure animation (GIF) of a robot from a co-simulation results folder.

``python -m experiments.animation RESULTS_DIR [--robot cassie] [--component plant] [--out walk.gif]
[--fps 20] [--every K] [--width 0.8]`` writes a GIF (matplotlib's PillowWriter; no ffmpeg needed).

What is drawn, at every ``every``-th logged sample (default: the decimation that plays the run in real time at
``fps``):

* every body of the robot file as a segment from its parent's frame origin (the joint's parent side) to its
  own frame origin, every contact point as a segment from its body's origin to the contact sphere centre, and
  every closed-chain ``[[loop]]`` point as a segment from its body's origin; left bodies blue, right red, the
  base (origin to its centre of mass) and the rest black. Positions come from the robot file's kinematics
  (:class:`models.kinematics.Kinematics`) at the plant's logged coordinates ``<component>.q_*``;
* the terrain of the scenario's resolved ``[terrain]`` patches (flat if the folder has none) as a surface
  under the robot, over the camera's window;
* the camera follows the base body (pelvis, torso); the title gives the scenario, the time and, after a fall
  detected by a stop rule, the fall time.

A planar robot (RABBIT, base ``planar``) moves in the x-z plane at y = 0, as its kinematics place it.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import casadi as ca
import numpy as np

from cosim.master import _Terrain
from experiments.run_folder import ResultsFolderError, RunFolder, read_run_folder
from fmus.plant_common.plant_fmu import sanitise
from models.kinematics import Kinematics

__all__ = ["StickFigure", "animate", "coordinates", "frame_indices", "plant_component", "terrain_surface"]

TERRAIN_GRID = 21  #: terrain surface samples per side of the camera window


class StickFigure:
    """The segments of a robot's stick figure as a function of its coordinates ``q`` (plant order).

    Parameters
    ----------
    robot : str or Path
        A robot name in ``models/robots/`` or a robot file path.

    Attributes
    ----------
    labels : list of str
        One per segment: the body name, ``contact <name>`` or ``loop <name> <body>``; the base body's segment
        (origin to centre of mass) is labelled with its name.
    kinematics : Kinematics
    """

    def __init__(self, robot):
        k = self.kinematics = Kinematics(robot)
        d = k.data
        base = d.bodies[0]
        pairs = [(base.name, k.position(base.name), k.position(base.name, base.com))]
        pairs += [(b.name, k.position(b.parent), k.position(b.name)) for b in d.bodies[1:]]
        pairs += [(f"contact {c.name}", k.position(c.body), k.contact_position(c.name)) for c in d.contacts]
        for lp in d.loops:
            pairs += [(f"loop {lp.name} {lp.body_a}", k.position(lp.body_a), k.position(lp.body_a, lp.point_a)),
                      (f"loop {lp.name} {lp.body_b}", k.position(lp.body_b), k.position(lp.body_b, lp.point_b))]
        self.labels = [p[0] for p in pairs]
        self.base = base.name
        starts = ca.horzcat(*[p[1] for p in pairs])
        ends = ca.horzcat(*[p[2] for p in pairs])
        self._f = k.function("stick_figure", {"starts": starts, "ends": ends, "base": k.position(base.name)})

    def segments(self, q) -> np.ndarray:
        """Segment end points (n_segments x 2 x 3, m, world) at the coordinates ``q`` (nq)."""
        out = self._f(q=np.asarray(q, float))
        return np.stack([np.array(out["starts"]).T, np.array(out["ends"]).T], axis=1)

    def base_position(self, q) -> np.ndarray:
        """World position (3, m) of the base body's origin (the camera target)."""
        return np.array(self._f(q=np.asarray(q, float))["base"]).ravel()

    def colour(self, label: str) -> str:
        name = label.split()[-1] if label.startswith("loop") else label
        return "tab:blue" if "left" in name else "tab:red" if "right" in name else "k"


def plant_component(run: RunFolder, coordinate: str = "") -> str:
    """The component whose ``q_*`` columns the run logged: the only one, or the one playing role ``plant``.

    Raises
    ------
    ResultsFolderError
        No component has ``q_*`` columns, or several do and none plays the role ``plant``.
    """
    prefixes = sorted({n.split(".", 1)[0] for n in run.names if "." in n and n.split(".", 1)[1].startswith("q_")})
    if len(prefixes) == 1:
        return prefixes[0]
    if not prefixes:
        raise ResultsFolderError(f"{run.folder}: the time series has no plant coordinates (no '<component>.q_*' "
                                 f"column); log the plant's outputs (logging.variables = [\"plant.*\"] or \"*\")")
    roles = {c: v.get("role", c) for c, v in run.scenario.get("components", {}).items()}
    plants = [p for p in prefixes if roles.get(p) == "plant"]
    if len(plants) == 1:
        return plants[0]
    raise ResultsFolderError(f"{run.folder}: several components have q_* columns ({', '.join(prefixes)}); "
                             f"name one (--component)")


def coordinates(run: RunFolder, kinematics: Kinematics, component: str) -> np.ndarray:
    """The logged coordinates (n x nq) of ``component``, in the order of ``kinematics.coordinate_names``.

    Raises
    ------
    ResultsFolderError
        Naming the folder, the missing columns and the robot, when a coordinate was not logged.
    """
    cols = [f"{component}.q_{sanitise(c)}" for c in kinematics.coordinate_names]
    missing = [c for c in cols if not run.has(c)]
    if missing:
        have = [n for n in run.names if n.startswith(f"{component}.q_")]
        raise ResultsFolderError(
            f"{run.folder}: the time series lacks {len(missing)} of the {len(cols)} coordinates of robot "
            f"'{kinematics.data.name}' ({', '.join(missing[:6])}{', ...' if len(missing) > 6 else ''}); "
            f"logged {component}.q_* columns: {', '.join(have) if have else 'none'}")
    return np.column_stack([run[c] for c in cols])


def frame_indices(n_samples: int, every: int) -> np.ndarray:
    """The logged samples drawn: 0, every, 2 every, ... (< n_samples)."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    return np.arange(0, n_samples, every)


def terrain_surface(patches, xs: np.ndarray, ys: np.ndarray):
    """Grid (X, Y, Z) of the terrain height over ``xs`` x ``ys``: at each point the height of the patch the
    master's terrain source gives there (the first patch containing it, else the nearest)."""
    terrain = _Terrain(patches, (None, None))
    X, Y = np.meshgrid(xs, ys)
    Z = np.array([[terrain.patch_at(x, y).height(x, y) for x, y in zip(rx, ry)] for rx, ry in zip(X, Y)])
    return X, Y, Z


def animate(folder, out=None, robot: str | None = None, component: str | None = None, fps: float = 20.0,
            every: int | None = None, width: float = 0.8, dpi: int = 80) -> Path:
    """Write the stick-figure GIF of the run in ``folder``; returns its path.

    Parameters
    ----------
    folder : path
        Results folder (``cosim run --out``); a run that ended early (fall, interruption) is drawn to its end.
    out : path, optional
        GIF to write (default ``<folder>/animation.gif``).
    robot : str, optional
        Robot file name or path (default: the scenario's ``robot``).
    component : str, optional
        Component whose ``q_*`` were logged (default: see :func:`plant_component`).
    fps : float
        GIF frame rate (frames/s).
    every : int, optional
        Draw every ``every``-th logged sample (default: real time at ``fps``, ``round(1 / (fps dt_log))``).
    width : float
        Half-width of the camera's window (m) about the base body.
    dpi : int
        Resolution (a 6 x 6 in figure: 480 x 480 pixels at 80 dpi).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter
    from matplotlib.ticker import MaxNLocator

    run = read_run_folder(folder)
    robot = robot or run.robot
    if not robot:
        raise ResultsFolderError(f"{run.folder}: the scenario names no robot ([scenario] robot); pass robot=...")
    comp = component or plant_component(run)
    fig_robot = StickFigure(robot)
    q = coordinates(run, fig_robot.kinematics, comp)
    if every is None:
        dt = float(np.median(np.diff(run.time))) if len(run.time) > 1 else 1.0
        every = max(1, int(round(1.0 / (fps * dt))))
    idx = frame_indices(len(run.time), every)
    terrain = _Terrain(run.patches, (None, None))
    fall = run.fall_time

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    lines = [ax.plot([], [], [], "-", color=fig_robot.colour(lab), lw=1.5 if lab.startswith(("contact", "loop"))
                     else 2.5)[0] for lab in fig_robot.labels]
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=15, azim=-60)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))       # tick labels are most of a frame's drawing time
    surface = []

    def frame(i):
        k = idx[i]
        segs = fig_robot.segments(q[k])
        for line, s in zip(lines, segs):
            line.set_data_3d(s[:, 0], s[:, 1], s[:, 2])
        c = fig_robot.base_position(q[k])
        for s in surface:
            s.remove()
        surface.clear()
        X, Y, Z = terrain_surface(run.patches, np.linspace(c[0] - width, c[0] + width, TERRAIN_GRID),
                          np.linspace(c[1] - width, c[1] + width, TERRAIN_GRID))
        surface.append(ax.plot_surface(X, Y, Z, color="tan", alpha=0.5, linewidth=0, shade=False))
        g = terrain.patch_at(c[0], c[1]).height(c[0], c[1])
        ax.set_xlim(c[0] - width, c[0] + width)
        ax.set_ylim(c[1] - width, c[1] + width)
        ax.set_zlim(g - 0.1, g - 0.1 + 2 * width)
        t = run.time[k]
        fell = f", fell at {fall:.2f} s" if fall is not None and t >= fall - 1e-9 else ""
        ax.set_title(f"{run.name} ({robot}): t = {t:.2f} s{fell}", fontsize=10)

    out = Path(out) if out is not None else run.folder / "animation.gif"
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi):          # one draw per frame (FuncAnimation.save draws twice)
        for i in range(len(idx)):
            frame(i)
            writer.grab_frame()
    plt.close(fig)
    return out


def main(argv=None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m experiments.animation", description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results folder written by `cosim run --out`")
    ap.add_argument("--robot", default=None, help="robot file name or path (default: the scenario's robot)")
    ap.add_argument("--component", default=None, help="component whose q_* were logged (default: the plant)")
    ap.add_argument("--out", default=None, help="GIF to write (default RESULTS/animation.gif)")
    ap.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    ap.add_argument("--every", type=int, default=None, help="draw every k-th logged sample (default: real time)")
    ap.add_argument("--width", type=float, default=0.8, help="camera half-width in m (default 0.8)")
    ap.add_argument("--dpi", type=int, default=80, help="resolution (default 80: 480 x 480 pixels)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        p = animate(args.results, args.out, args.robot, args.component, args.fps, args.every, args.width, args.dpi)
    except ResultsFolderError as e:
        print(f"animation: error: {e}")
        return 2
    print(f"{p} ({p.stat().st_size / 1024:.0f} kB, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
