"""Digit's first steps on the full-order plant: ``python -m experiments.digit_walking [--duration S] [--v-x V]``
(``--v-y``, ``--turn``: lateral and turning commands).

From the flat standing start (``models/data/walking_digit_standing.toml``) the shared walking law of
``controllers/walking.py`` in its Digit instance (``models/data/walking_digit.toml``: Algorithm B.1, the toe map,
Table 4.3's gains) drives ``plant.Plant("digit")`` at 1 kHz, with foot placements from ``alip_mpc.fmu`` in its
Digit variant (``models/data/alip_digit.toml``, Table 4.2) at 250 Hz (the Python loop of
``cosim/verification/walking_cassie_sim.py``). Prints the measured figures as JSON (steps, fall and its time,
RMS tracking errors of the outputs (3.22), IK residuals, worst friction ratio of the stance contacts, wall time)
and, with ``--plots DIR``, writes the figures of docs/walking.md ("Digit's first steps").
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def friction_ratios(record, min_load: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Per control step (flat ground, world z the normal): the friction demand of the feet, the largest
    ``|sum F_t| / sum F_n`` over the feet carrying more than ``min_load`` N, and of the points, the largest
    ``|F_t| / F_n`` over the contact points carrying more than 1 N (impacts and edges included)."""
    F = np.asarray(record["contact_forces"], float)  # steps x points x 3
    if F.size == 0:
        return np.zeros(0), np.zeros(0)
    fn, ft = F[..., 2], np.linalg.norm(F[..., :2], axis=-1)
    point = np.where(fn > 1.0, ft / np.maximum(fn, 1e-9), 0.0).max(axis=1)
    feet = []
    for side in ("left", "right"):
        idx = [k for k, n in enumerate(record["contact_names"]) if n.startswith(side + "-")]
        s = F[:, idx].sum(axis=1)
        feet.append(np.where(s[:, 2] > min_load, np.linalg.norm(s[:, :2], axis=1) / np.maximum(s[:, 2], 1e-9), 0.0))
    return np.max(feet, axis=0), point


def run(duration: float, v_x: float, ramp_s: float, mu: float, N_s: int, v_y: float = 0.0,
        turn_rate: float = 0.0) -> dict:
    from cosim.verification.walking_cassie_sim import walk

    r = walk(duration=duration, v_x_des=v_x, v_y_des=v_y, turn_rate=turn_rate, ramp_s=ramp_s, mu=mu, N_s=N_s,
             record=True, robot="digit",
             settle_s=min(0.5, duration))
    feet, points = friction_ratios(r["record"])
    if len(feet):
        r["friction_ratio_feet_max"], r["friction_ratio_feet_p99"] = float(feet.max()), float(np.percentile(feet, 99))
        r["friction_ratio_feet_max_over_mu"] = r["friction_ratio_feet_max"] / mu
        r["friction_ratio_points_max"] = float(points.max())
    r["realtime_factor"] = r["simulated_s"] / r["wall_s"]
    return r


def plots(r: dict, out: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.walking import OUTPUT_NAMES

    rec = r["record"]
    t = rec["t"]
    names = OUTPUT_NAMES[:8] + ("swing_foot_pitch", "swing_foot_roll")
    fig, ax = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    E = rec["errors"]
    for i in (0, 1, 4):
        ax[0].plot(t, E[:, i], label=names[i])
    ax[0].set_ylabel("error (rad, m)")
    ax[0].legend(fontsize=7)
    for i in (5, 6, 7, 8, 9):
        ax[1].plot(t, E[:, i], label=names[i])
    ax[1].set_ylabel("swing error (m, rad)")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, rec["z"], label="pelvis above stance foot (m)")
    ax[2].plot(t, rec["com"][:, 2], label="CoM z (m)")
    ax[2].plot(t, rec["stance"] * 0.1 + 0.5, label="stance (+0.1 left)")
    ax[2].legend(fontsize=7)
    feet, _ = friction_ratios(rec)
    ax[3].plot(t, feet, label="feet: worst |sum F_t| / sum F_n")
    ax[3].axhline(r.get("mu", 0.6), color="k", lw=0.8, label="mu")
    ax[3].semilogy(t, np.maximum(rec["ik_residual"], 1e-12), label="IK residual")
    ax[3].legend(fontsize=7)
    ax[3].set_xlabel("t (s)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "digit_walking.png", dpi=90)
    fig2, bx = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    tau = rec["tau"]
    for k, n in enumerate(("hip-roll", "hip-yaw", "hip-pitch", "knee", "toe-a", "toe-b")):
        bx[0].plot(t, tau[:, k], label=f"left-{n}")
        bx[1].plot(t, tau[:, 10 + k], label=f"right-{n}")
    for b in bx:
        b.set_ylabel("tau (N m)")
        b.legend(fontsize=6, ncol=3)
    bx[1].set_xlabel("t (s)")
    fig2.tight_layout()
    fig2.savefig(out / "digit_walking_torques.png", dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated s (the plant runs at ~0.03x real time)")
    ap.add_argument("--v-x", type=float, default=0.0, help="commanded forward velocity (m/s)")
    ap.add_argument("--v-y", type=float, default=0.0, help="commanded lateral velocity (m/s)")
    ap.add_argument("--turn", type=float, default=0.0, help="commanded turn rate (rad/s)")
    ap.add_argument("--ramp", type=float, default=0.5, help="s over which the command rises from 0")
    ap.add_argument("--mu", type=float, default=0.6, help="ground friction (Table 4.1: 0.6)")
    ap.add_argument("--N-s", type=int, default=4, help="MPC horizon in steps (Table 4.2: 4)")
    ap.add_argument("--plots", type=Path, default=None, help="folder for the figures")
    ap.add_argument("--json", type=Path, default=None, help="write the figures (and the record as .npz) here")
    a = ap.parse_args(argv)
    r = run(a.duration, a.v_x, a.ramp, a.mu, a.N_s, a.v_y, a.turn)
    r["mu"] = a.mu
    rec = r.pop("record")
    r.pop("event_log", None)
    print(json.dumps(r, indent=1, default=str))
    if a.json:
        a.json.write_text(json.dumps(r, indent=1, default=str))
        np.savez_compressed(a.json.with_suffix(".npz"), **{k: v for k, v in rec.items() if k != "contact_names"})
    if a.plots:
        r["record"] = rec
        plots(r, a.plots, f"Digit, v_x {a.v_x} m/s, v_y {a.v_y} m/s, turn {a.turn} rad/s, "
                          f"{r['simulated_s']:.3f} s simulated, steps {r['steps']}, "
                          f"fell at {r['fell_at_s']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
