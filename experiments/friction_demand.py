"""Decompose a Cassie walk's stance friction demand: ``python -m experiments.friction_demand RESULTS [--cut S]``.

Reads a results folder of a bundled Cassie walk logged at every base step (``cosim run cassie_walk_flat --set
scenario.stop_time=10.0 --set logging.interval=0.001 --out RESULTS``) and prints the median and 95th percentile
of each term (docs/walking.md, "Friction demand"), over the stance samples ``--cut`` s (default 0.05) after each
touchdown on:

* the plant's ``friction_ratio`` (largest point ratio over both feet) and the walking checks' measure
  (``stance_friction``: single support at the law's stance foot, largest point ratio and resultant ratio);
* the 3D-ALIP demand ``|r_xy| / r_z`` (3.18) with ``r = p_CoM - p_st`` and with ``r`` from the foot's centre of
  pressure (``CoP``, from the point normal forces and the points' ground positions);
* the moment balance about the CoM in single support,
  ``F_xy / F_n = r_xy(CoP) / r_z + (-dL_G,y/dt, dL_G,x/dt) / (r_z F_n)``, ``L_G = L_st - m r x v_CoM`` (the
  centroidal momentum term; its closure residual is printed), and the torsion about the normal at the foot,
  ``sum_k ((p_k - CoP) x f_k) . n``, which raises each point's ratio above the foot's.

Flat ground only (the tangents are world x, y). The figures of docs/walking.md came from this on the 10 s flat walk.
"""
from __future__ import annotations

import argparse

import numpy as np

from cosim.verification.walking_checks import FOOT_POINTS, stance_friction
from experiments.run_folder import read_run_folder


def decompose(folder, cut: float = 0.05) -> dict[str, np.ndarray]:
    """Per-sample terms of the friction demand of the walk in ``folder`` and the sample selections."""
    import plant
    from fmus.walking_cassie.declaration import fmu_name

    r = read_run_folder(folder)
    p = plant.Plant("cassie")
    m = float(p.total_mass() if callable(p.total_mass) else p.total_mass)
    t = r.time
    q = np.array([r[f"plant.q_{fmu_name(c)}"] for c in p.core.coordinate_names]).T
    stance = r["walking.stance"]
    d = stance_friction(r)
    # the stance foot's points: ground positions, normal and tangential forces
    N = np.zeros(t.size)
    F = np.zeros((t.size, 2))
    cop = np.zeros((t.size, 3))
    pts = []
    for f, names in FOOT_POINTS.items():
        for c in names:
            i = p.contact_names.index(c.replace("_", "-"))
            on = (stance == f) & (r[f"plant.mode_{c}"] != 0)
            g = np.array([np.asarray(p.contact_position(i, qk)) for qk in q]) - [0.0, 0.0, p.spec.contacts[i].radius]
            n_k = np.where(on, r[f"plant.F_n_{c}"], 0.0)
            f_k = np.where(on[:, None], np.stack([r[f"plant.F_t1_{c}"], r[f"plant.F_t2_{c}"]], 1), 0.0)
            N += n_k
            F += f_k
            cop += n_k[:, None] * g
            pts.append((g, f_k))
    loaded = N > 0
    cop /= np.where(loaded, N, 1.0)[:, None]
    torsion = sum((g[:, 0] - cop[:, 0]) * f_k[:, 1] - (g[:, 1] - cop[:, 1]) * f_k[:, 0] for g, f_k in pts)
    com = np.stack([r["plant.com_x"], r["plant.com_y"], r["plant.com_z"]], 1)
    v = np.stack([r["plant.com_vx"], r["plant.com_vy"], r["plant.com_vz"]], 1)
    r_st = np.stack([r[f"plant.com_rel_{a}"] for a in "xyz"], 1)
    r_cop = com - cop
    L_G = np.stack([r[f"plant.L_{a}"] for a in "xyz"], 1) - m * np.cross(r_st, v)
    dL = np.gradient(L_G, t, axis=0)
    denom = np.where(loaded, r_cop[:, 2] * N, 1.0)[:, None]
    centroidal = np.stack([-dL[:, 1], dL[:, 0]], 1) / denom
    alip_cop = r_cop[:, :2] / r_cop[:, 2:3]
    foot_vec = F / np.where(loaded, N, 1.0)[:, None]
    stance_s = r["walking.t_in_step"] >= cut
    return {"stance": stance_s, "single": stance_s & d["single"], "plant": r["plant.friction_ratio"],
            "point": d["point"], "foot": d["foot"], "alip": d["alip"],
            "alip_cop": np.linalg.norm(alip_cop, axis=1), "centroidal": np.linalg.norm(centroidal, axis=1),
            "centroidal_x": np.abs(centroidal[:, 0]), "foot_x": np.abs(foot_vec[:, 0]),
            "alip_x": np.abs(r_st[:, 0] / r_st[:, 2]), "torsion": np.abs(torsion),
            "residual": np.linalg.norm(foot_vec - alip_cop - centroidal, axis=1),
            "cop_offset": np.linalg.norm((cop - (com - r_st))[:, :2], axis=1)}


ROWS = (("plant friction_ratio (largest point, both feet)", "plant", "stance"),
        ("largest point ratio, stance foot, single support", "point", "single"),
        ("stance foot's resultant ratio", "foot", "single"),
        ("ALIP |r_xy|/r_z about p_st", "alip", "single"),
        ("ALIP about the centre of pressure", "alip_cop", "single"),
        ("centroidal momentum term", "centroidal", "single"),
        ("  sagittal: resultant |F_x|/F_n", "foot_x", "single"),
        ("  sagittal: ALIP |x_c|/z", "alip_x", "single"),
        ("  sagittal: centroidal term", "centroidal_x", "single"),
        ("torsion at the stance foot (N m)", "torsion", "single"),
        ("CoP - p_st, horizontal (m)", "cop_offset", "single"),
        ("moment-balance residual", "residual", "single"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results folder of a Cassie walk logged every base step")
    ap.add_argument("--cut", type=float, default=0.05, help="s after each touchdown left out (default 0.05)")
    a = ap.parse_args(argv)
    d = decompose(a.results, a.cut)
    print(f"samples: stance {int(d['stance'].sum())}, single support {int(d['single'].sum())}")
    for label, key, sel in ROWS:
        x = d[key][d[sel]]
        print(f"{label:52s} median {np.median(x):8.3f}   p95 {np.percentile(x, 95):8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
