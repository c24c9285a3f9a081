"""The walking figures and the stick-figure animation (experiments/walking_plots.py, experiments/animation.py).

Input data are real co-simulations run here through the master: Cassie (``plant_cassie.fmu`` alone, zero
torques, ``tests/data/walking_plots/cassie_drop.toml``: it lands, changes stance, slips and falls at ~0.23 s)
and RABBIT (``rabbit_drop``, 0.2 s). The stick figure is checked against the plant's own (Simbody) body frames
and contact points, the GIFs are read back with Pillow, the figures' line data against the logged columns.
"""
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import cosim
import plant
from experiments.animation import StickFigure, animate, coordinates, plant_component, terrain_surface
from experiments.run_folder import ResultsFolderError, read_run_folder
from experiments.walking_plots import (foothold_figure, friction_figure, make_figures, momentum_figure,
                                       patch_change_time, slip_figure, touchdowns, velocity_figure)

DATA = Path(__file__).resolve().parent / "data" / "walking_plots"
POSITION_TOL = 1e-12  # m: kinematics vs Simbody, values ~1 m, round-off ~1e-15 (tests/test_kinematics.py)


@pytest.fixture(scope="module")
def cassie_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("cassie") / "run"
    cosim.run(str(DATA / "cassie_drop.toml"), out=out, plots=False)
    return out


@pytest.fixture(scope="module")
def rabbit_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rabbit") / "run"
    cosim.run("rabbit_drop", out=out, plots=False, stop_time=0.2)
    return out


def _random_q(names, rng):
    q = rng.uniform(-1.5, 1.5, len(names))
    for i, n in enumerate(names):
        if n == "qw" or n.endswith(":qw"):
            v = rng.normal(size=4)
            q[i:i + 4] = v / np.linalg.norm(v)
    return q


@pytest.mark.parametrize("robot", ["cassie", "digit", "rabbit"])
def test_stick_figure_segments_join_the_plants_body_origins_contacts_and_loop_points(robot):
    """Every segment's end points are Simbody's: parent origin -> body origin, body origin -> contact sphere
    centre, body origin -> loop point, base origin -> base CoM (5 random states, 1e-12 m)."""
    fig, p = StickFigure(robot), plant.Plant(robot)
    d = fig.kinematics.data
    index = {b.name: i for i, b in enumerate(d.bodies)}
    worst = 0.0
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = _random_q(fig.kinematics.coordinate_names, rng)
        origin = {b.name: o for b, (_, o, _, _) in zip(d.bodies, p.core.body_frames(q, np.zeros(p.nu)))}
        expected = {d.bodies[0].name: (origin[d.bodies[0].name],
                                       p.core.station_position(q, 0, d.bodies[0].com))}
        expected.update({b.name: (origin[b.parent], origin[b.name]) for b in d.bodies[1:]})
        expected.update({f"contact {c.name}": (origin[c.body], p.contact_position(c.name, q)) for c in d.contacts})
        for lp in d.loops:
            expected[f"loop {lp.name} {lp.body_a}"] = (origin[lp.body_a],
                                                       p.core.station_position(q, index[lp.body_a], lp.point_a))
            expected[f"loop {lp.name} {lp.body_b}"] = (origin[lp.body_b],
                                                       p.core.station_position(q, index[lp.body_b], lp.point_b))
        assert sorted(fig.labels) == sorted(expected)
        for label, seg in zip(fig.labels, fig.segments(q)):
            worst = max(worst, np.abs(seg - np.array(expected[label])).max())
        assert np.abs(fig.base_position(q) - origin[d.bodies[0].name]).max() <= POSITION_TOL
    assert worst <= POSITION_TOL


def test_stick_figure_of_the_logged_cassie_states_stands_on_the_logged_stance_point(cassie_folder):
    """At every logged sample the stick figure's stance-foot contact segments end on the ground points whose
    mean the plant outputs as p_st (sphere centres minus the radius, flat ground): within 1e-12 m (the log's
    %.17g round trip is exact; measured 3.9e-16)."""
    run = read_run_folder(cassie_folder)
    fig = StickFigure("cassie")
    q = coordinates(run, fig.kinematics, "plant")
    radius = {c.name: c.radius for c in fig.kinematics.data.contacts}
    worst, checked = 0.0, 0
    for k in range(len(run.time)):
        side = "left" if run["plant.stance"][k] > 0 else "right"
        modes = {c: run[f"plant.mode_{c.replace('-', '_')}"][k] for c in radius if c.startswith(side)}
        touching = [c for c, m in modes.items() if m > 0]
        if not touching:
            continue
        seg = dict(zip(fig.labels, fig.segments(q[k])))
        ground = np.mean([seg[f"contact {c}"][1] - [0, 0, radius[c]] for c in touching], axis=0)
        p_st = np.array([run[f"plant.p_st_{a}"][k] for a in "xyz"])
        worst = max(worst, np.abs(ground - p_st).max())
        checked += 1
    assert checked >= 10
    assert worst <= POSITION_TOL


def test_cassie_animation_has_one_frame_per_drawn_sample(cassie_folder, tmp_path):
    run = read_run_folder(cassie_folder)
    out = animate(cassie_folder, tmp_path / "cassie.gif", every=4, fps=10, dpi=30)
    with Image.open(out) as im:
        assert im.n_frames == math.ceil(len(run.time) / 4)
        assert im.info["duration"] == 100          # ms per frame at 10 frames/s


def test_rabbit_animation_plays_in_real_time_by_default(rabbit_folder, tmp_path):
    """Default decimation: logging 2 ms, 20 frames/s -> every 25th sample, 101 samples -> 5 frames."""
    run = read_run_folder(rabbit_folder)
    out = animate(rabbit_folder, tmp_path / "rabbit.gif", dpi=30)
    with Image.open(out) as im:
        assert im.n_frames == math.ceil(len(run.time) / 25) == 5


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_figures_plot_the_logged_columns_and_mark_the_fall(cassie_folder, tmp_path):
    import matplotlib.pyplot as plt

    run = read_run_folder(cassie_folder)
    assert run.fall_time is not None and run.fall_time < 0.4
    runs = [(cassie_folder, "rolled")]

    fig = velocity_figure(runs)
    for ax, a in zip(fig.axes, "xyz"):
        ln = _lines(ax)
        np.testing.assert_array_equal(ln["rolled"].get_xdata(), run.time)
        np.testing.assert_array_equal(ln["rolled"].get_ydata(), run[f"plant.com_v{a}"])
        fall = ln[f"rolled: fell at {run.fall_time:.2f} s"]
        assert list(fall.get_xdata()) == [run.fall_time] * 2
        if a != "z":                               # the MPC (role foot_placement) logged its command input
            np.testing.assert_array_equal(ln["rolled: command"].get_ydata(), run[f"mpc.v_{a}_des"])
    assert set(run["mpc.v_y_des"]) == {0.3}
    plt.close(fig)

    fig = friction_figure(runs)
    ln = _lines(fig.axes[0])
    np.testing.assert_array_equal(ln["|F_t|/F_n"].get_ydata(), run["plant.friction_ratio"])
    np.testing.assert_array_equal(ln["ground mu"].get_ydata(), run["terrain.mu"])
    np.testing.assert_array_equal(ln["MPC mu (slip bound)"].get_ydata(), run["mpc.mu"])
    np.testing.assert_allclose(run["mpc.mu"], 0.6 * run["terrain.mu"], rtol=1e-15)   # the scenario's gain
    plt.close(fig)

    fig = slip_figure(runs)
    slips = [e["time"] for e in run.events if e["kind"] == "slip"]
    assert slips
    slip_lines = [x for x in fig.axes[0].get_lines() if x.get_color() == "tab:red" and x.get_linestyle() == "-"]
    assert sorted(x.get_xdata()[0] for x in slip_lines) == sorted(slips)
    ln = _lines(fig.axes[1])
    np.testing.assert_array_equal(ln["CoM y - p_st y"].get_ydata(), run["plant.com_rel_y"])
    # (3.20) on flat ground (k_y = 0): |y_c| <= mu z_H with the told mu 0.6 and the MPC's z_H 0.8 m
    np.testing.assert_allclose(ln["slip bounds (3.20), MPC mu"].get_ydata(), -0.6 * 0.8, rtol=1e-15)
    plt.close(fig)

    fig = foothold_figure(runs)
    ln = _lines(fig.axes[0])
    np.testing.assert_array_equal(ln["rolled"].get_xdata(), run["plant.p_st_x"])
    np.testing.assert_array_equal(ln["rolled"].get_ydata(), run["plant.p_st_y"])
    td = touchdowns(run)
    steps = [e["time"] for e in run.events if e["kind"] == "step"]       # the master's log of stance changes
    assert len(td) == len(steps) >= 2
    np.testing.assert_allclose(run.time[td], steps, atol=0.01 + 1e-12)   # logged every 10 ms
    for side, name in ((1, "left"), (-1, "right")):
        k = td[run["plant.stance"][td] == side]
        np.testing.assert_array_equal(ln[f"rolled: touchdowns ({name})"].get_xdata(), run["plant.p_st_x"][k])
    plt.close(fig)

    paths = make_figures(runs, tmp_path / "all")
    assert [p.name for p in paths] == ["walking_velocity.png", "walking_friction.png", "walking_slip.png",
                                       "walking_footholds.png", "walking_momentum.png"]
    for p in paths:
        with Image.open(p) as im:
            assert im.format == "PNG" and im.size[0] > 400


def test_momentum_figure_plots_the_plants_momenta_and_marks_the_first_stance_on_another_patch(cassie_folder):
    import dataclasses
    import math

    import matplotlib.pyplot as plt

    run = read_run_folder(cassie_folder)
    assert patch_change_time(run) is None                  # one patch: no transition
    fig = momentum_figure([(run, "drop")])
    for ax, col in zip(fig.axes, ("plant.L_x", "plant.L_y", "plant.com_vz")):
        np.testing.assert_array_equal(_lines(ax)["drop"].get_xdata(), run.time)
        np.testing.assert_array_equal(_lines(ax)["drop"].get_ydata(), run[col])
    plt.close(fig)
    # two patches split between the first stance point and a later one: the transition is the first sample past it
    x = run["plant.p_st_x"]
    moved = np.flatnonzero(np.abs(x - x[0]) > 1e-3)
    assert moved.size
    cut = 0.5 * (x[0] + x[moved[0]])
    lo, hi = (-math.inf, cut), (cut, math.inf)
    first, other = (lo, hi) if x[0] < cut else (hi, lo)
    level = {"k_x": 0.0, "k_y": 0.0, "z_0": 0.0, "y": [-math.inf, math.inf]}
    terrain = {"patches": [{**level, "mu": 1.0, "x": list(first)}, {**level, "mu": 0.5, "x": list(other)}]}
    two = dataclasses.replace(run, scenario={**run.scenario, "terrain": terrain})
    assert patch_change_time(two) == run.time[moved[0]]
    fig = momentum_figure([(two, "drop")])
    assert f"drop: onto patch at {run.time[moved[0]]:.2f} s" in _lines(fig.axes[0])
    plt.close(fig)


def test_a_folder_without_plant_coordinates_gives_an_error_naming_it_and_what_is_missing(cassie_folder,
                                                                                          tmp_path):
    bare = tmp_path / "no_q"
    shutil.copytree(cassie_folder, bare)
    run = read_run_folder(bare)
    keep = [i for i, n in enumerate(run.names) if not n.startswith("plant.q_")]
    header = ",".join(["time"] + [run.names[i] for i in keep])
    np.savetxt(bare / "timeseries.csv", np.column_stack([run.time, run.values[:, keep]]), delimiter=",",
               fmt="%.17g", header=header, comments="")
    with pytest.raises(ResultsFolderError, match=rf"{bare}: the time series has no plant coordinates"):
        animate(bare, tmp_path / "x.gif")

    one_less = tmp_path / "no_knee"
    shutil.copytree(cassie_folder, one_less)
    keep = [i for i, n in enumerate(run.names) if n != "plant.q_left_knee"]
    np.savetxt(one_less / "timeseries.csv", np.column_stack([run.time, run.values[:, keep]]), delimiter=",",
               fmt="%.17g", header=",".join(["time"] + [run.names[i] for i in keep]), comments="")
    r = read_run_folder(one_less)
    assert plant_component(r) == "plant"
    with pytest.raises(ResultsFolderError, match=rf"{one_less}: the time series lacks 1 of the 35 coordinates of "
                                                 r"robot 'cassie' \(plant.q_left_knee\)"):
        animate(one_less, tmp_path / "x.gif")
    with pytest.raises(ResultsFolderError, match=r"nowhere: does not exist"):
        read_run_folder(tmp_path / "nowhere")


def test_a_figure_names_the_columns_a_run_lacks(rabbit_folder):
    """RABBIT is planar: its plant logs no com_vy; the velocity figure says so, naming the folder."""
    with pytest.raises(ResultsFolderError, match=rf"{rabbit_folder}: the velocity figure needs the column\(s\) "
                                                 r"plant.com_vy, not logged"):
        velocity_figure([rabbit_folder])


def test_a_killed_run_is_drawn_to_its_last_complete_row(cassie_folder, tmp_path):
    """A run killed without metrics.json and with its last CSV line cut: the figures end at the last complete
    row and mark it ("ended at ... (no metrics)")."""
    import matplotlib.pyplot as plt

    killed = tmp_path / "killed"
    shutil.copytree(cassie_folder, killed)
    (killed / "metrics.json").unlink()
    text = (killed / "timeseries.csv").read_text()
    (killed / "timeseries.csv").write_text(text[:text.rstrip("\n").rfind("\n") + 40])   # cut the last row
    full, run = read_run_folder(cassie_folder), read_run_folder(killed)
    assert run.metrics is None and len(run.time) == len(full.time) - 1
    fig = velocity_figure([(killed, "killed")])
    end = _lines(fig.axes[0])[f"killed: ended at {full.time[-2]:.2f} s (no metrics)"]
    assert list(end.get_xdata()) == [full.time[-2]] * 2
    plt.close(fig)


def test_the_terrain_surface_follows_the_resolved_patches(cassie_folder, tmp_path):
    """An incline-to-flat terrain written into the resolved scenario: z = 0.2 x for x <= 0, z = 0 beyond
    (exact), and the animation draws it."""
    import tomllib

    import tomli_w

    folder = tmp_path / "incline"
    shutil.copytree(cassie_folder, folder)
    doc = tomllib.loads((folder / "scenario.resolved.toml").read_text())
    doc["terrain"]["patches"] = [
        {"k_x": 0.2, "k_y": 0.0, "z_0": 0.0, "mu": 1.0, "x": [-math.inf, 0.0], "y": [-math.inf, math.inf]},
        {"k_x": 0.0, "k_y": 0.0, "z_0": 0.0, "mu": 0.5, "x": [0.0, math.inf], "y": [-math.inf, math.inf]}]
    (folder / "scenario.resolved.toml").write_text(tomli_w.dumps(doc))
    run = read_run_folder(folder)
    X, Y, Z = terrain_surface(run.patches, np.linspace(-1, 1, 9), np.linspace(-0.5, 0.5, 5))
    np.testing.assert_array_equal(Z, np.where(X <= 0.0, 0.2 * X, 0.0))
    with Image.open(animate(folder, tmp_path / "incline.gif", every=100, dpi=30)) as im:
        assert im.n_frames == 1
