"""Where the standing plant's step size comes from (docs/plant.md, "What limits the real-time factor"): the fastest
eigenvalues of the stance linearisation, the integrator counters per simulated second, and the trajectories of a
standing and a drop run for a before/after comparison of a model change.

    python -m experiments.plant_stiffness_profile --out /tmp/after.npz [--robots cassie digit] [--seconds 1]
    python -m experiments.plant_stiffness_profile --compare /tmp/before.npz /tmp/after.npz

Run it once per build (PYTHONPATH of the build to measure) and compare the two files. The eigenvalues are those of
``controllers.landing.StanceModel`` with every direction kept (no inertia floor): x = (delta, nu) on the manifold of
closed loops and sticking feet at the static equilibrium, so a rod's spin about its own axis is one of them.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def stance_eigenvalues(robot: str, n: int = 8) -> np.ndarray:
    """The ``n`` eigenvalues of largest modulus of the stance linearisation (1/s), every direction kept."""
    from controllers.landing import StanceModel
    from controllers.standing_pd import STANDING
    from cosim.verification.plant_3d_contact_checks import equilibrium
    p, eq = equilibrium(robot, 0.0, 1.0)
    stance = [c for foot in STANDING[robot]["feet"] for c in foot]
    s = StanceModel(p, eq.q, eq.tau, stance, inertia_floor=0.0)
    ev = np.linalg.eigvals(s.A)
    return ev[np.argsort(-np.abs(ev))][:n]


def run(robot: str, seconds: float, drop: float, **options) -> dict:
    """Standing (drop = 0) or a drop landing (drop > 0 m) of ``robot`` for ``seconds``, 1 ms control steps, as the
    plant checks run them (plant ``options``, e.g. rtol, on top); the q trajectory every 1 ms, the integrator
    counters and the wall time."""
    import plant
    from controllers.landing import landing_controller
    from controllers.standing import standing_guess, static_equilibrium
    from controllers.standing_pd import CONTROL_DT, STANDING, standing_controller
    p = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0}, **options)
    eq = static_equilibrium(p, standing_guess(p, robot, 0.0), STANDING[robot]["feet"])
    if drop > 0:
        q0 = standing_guess(p, robot, 0.0)
        q0[p.core.coordinate_names.index("z")] += drop
        ctl = landing_controller(p, robot, eq, q0)
        p.set_torques(ctl.flight.torques(q0, np.zeros(p.core.nu)))
        p.set_state(q0, np.zeros(p.core.nu))
    else:
        ctl = standing_controller(p, robot, eq)
        p.set_torques(ctl.torques(eq.q, np.zeros(p.core.nu)))
        p.set_state(eq.q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
    s0 = p.core.integrator_stats()
    qs, wall = [p.q.copy()], 0.0
    while p.t < seconds - 1e-9:
        t0 = time.perf_counter()
        ctl.step(CONTROL_DT)
        wall += time.perf_counter() - t0
        qs.append(p.q.copy())
    s1 = p.core.integrator_stats()
    per_s = {k: (s1[k] - s0[k]) / p.t for k in s1}
    return {"q": np.array(qs), "names": list(p.core.coordinate_names), "stats_per_s": per_s, "wall_s": wall,
            "simulated_s": p.t, "impacts": p.impact_count}


def measure(robots, seconds: float, runs=("stand", "drop"), **options) -> dict:
    out = {}
    for robot in robots:
        ev = stance_eigenvalues(robot)
        print(f"{robot}: fastest stance eigenvalues (1/s): " + ", ".join(f"{z.real:.4g}{z.imag:+.4g}i" for z in ev))
        out[f"{robot}/eig"] = ev
        for label in runs:
            r = run(robot, seconds, {"stand": 0.0, "drop": 0.05}[label], **options)
            st = r["stats_per_s"]
            print(f"{robot} {label} {r['simulated_s']:.3f} s: wall {r['wall_s']:.2f} s (real-time factor "
                  f"{r['simulated_s'] / r['wall_s']:.3f}), impacts {r['impacts']}; per simulated second: "
                  + ", ".join(f"{k} {v:.0f}" for k, v in st.items()))
            out[f"{robot}/{label}/q"] = r["q"]
            out[f"{robot}/{label}/names"] = np.array(r["names"])
            out[f"{robot}/{label}/stats"] = np.array([[k, v] for k, v in st.items()], dtype=object)
            out[f"{robot}/{label}/wall"] = r["wall_s"]
    return out


def compare(before: str, after: str) -> None:
    """Max |q_after - q_before| over the run: base position, base orientation (angle), each other coordinate group
    (1-DoF joints; the rods' ball joints by the angle between their relative rotations)."""
    a, b = np.load(before, allow_pickle=True), np.load(after, allow_pickle=True)
    for key in sorted(k for k in a.files if k.endswith("/q") and k in b.files):
        qa, qb = a[key], b[key]
        names = list(a[key[:-2] + "/names"])
        n = min(len(qa), len(qb))
        qa, qb = qa[:n], qb[:n]
        pos = [names.index(c) for c in ("x", "y", "z")]
        quats = [i for i, c in enumerate(names) if c == "qw" or c.endswith(":qw")]
        in_quat = {i + k for i in quats for k in range(4)}
        joints = [i for i in range(len(names)) if i not in in_quat and i not in pos]

        def angle(i):  # rotation angle between the unit quaternions, 4 asin(chord / 2) (no arccos rounding floor)
            a, b = qa[:, i:i + 4], qb[:, i:i + 4]
            sign = np.where(np.sum(a * b, axis=1) < 0, -1.0, 1.0)[:, None]
            chord = np.linalg.norm(a - sign * b, axis=1).clip(0, 2)
            return float(np.max(4 * np.arcsin(chord / 2)))
        dj = np.abs(qa[:, joints] - qb[:, joints]).max(axis=0)
        worst = int(np.argmax(dj))
        print(f"{key} ({n} samples): base position {np.abs(qa[:, pos] - qb[:, pos]).max():.3g} m, base orientation "
              f"{angle(quats[0]):.3g} rad, 1-DoF joints {dj.max():.3g} rad ({names[joints[worst]]}); ball joints: "
              + ", ".join(f"{names[i][:-3]} {angle(i):.3g} rad" for i in quats[1:]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the measurements to this .npz file")
    ap.add_argument("--robots", nargs="+", default=["cassie", "digit"])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--runs", nargs="+", default=["stand", "drop"], choices=["stand", "drop"])
    ap.add_argument("--rtol", type=float, help="the plant's rtol (default: the plant's)")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    args = ap.parse_args(argv)
    if args.compare:
        compare(*args.compare)
        return
    out = measure(args.robots, args.seconds, args.runs, **({} if args.rtol is None else {"rtol": args.rtol}))
    if args.out:
        np.savez(args.out, **out)


if __name__ == "__main__":
    main()
