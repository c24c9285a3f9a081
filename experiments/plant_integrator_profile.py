"""The plant's integrators side by side (docs/plant.md, "A one-step method: ARKODE's explicit Runge-Kutta pairs"):
per simulated second the right-hand sides, guard evaluations, steps, error-test failures, restarts, and the wall
and CPU time, with the accuracy against an rtol 1e-11 run (max |q - q_ref| over the 1 ms samples), for Cassie
and Digit standing under the benchmarks' PD law, RABBIT's benchmark run, and the Cassie walk replayed from its
logged 1 ms plant inputs.

    python -m experiments.plant_integrator_profile --record-walk /tmp/walk.npz --seconds 2
    python -m experiments.plant_integrator_profile --cases cassie_stand digit_stand rabbit walk \\
        --walk /tmp/walk.npz --configs adams erk:erk_table=dp5 erk:erk_table=bs3 adams:rtol=1e-6,atol=1e-7

A configuration is ``method[:option=value,...]`` (plant options); every case runs every configuration in the
same process, one after the other, and the reference (adams, rtol 1e-11, atol 1e-12, restarted at every input)
once. The walk is replayed open loop: the logged torques of the three-FMU walk (``cassie_walk_flat``) drive
``plant.Plant`` (the same core as the plant FMU), so every configuration sees the same inputs.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

REFERENCE = {"method": "adams", "rtol": 1e-11, "atol": 1e-12, "continue_tol": 0.0}
WALK_SCENARIO = "cassie_walk_flat"


def parse_config(text: str) -> dict:
    """``erk:erk_table=dp5,rtol=1e-8`` -> {"method": "erk", "erk_table": "dp5", "rtol": 1e-8}."""
    method, _, rest = text.partition(":")
    opt = {"method": method}
    for item in filter(None, rest.split(",")):
        k, _, v = item.partition("=")
        try:
            opt[k] = float(v)
        except ValueError:
            opt[k] = v
    return opt


def record_walk(path: str, seconds: float) -> None:
    """Runs ``cassie_walk_flat`` (three FMUs) for ``seconds`` with 1 ms logging and stores the plant's inputs
    (the walking law's torques), its initial state and its logged coordinates."""
    import cosim
    r = cosim.run(WALK_SCENARIO, out=False, stop_time=seconds,
                  set={"logging.interval": 0.001, "logging.variables": ["walking.tau_*", "plant.q_*", "plant.qd_*"]})
    tau_names = [n for n in r.names if n.startswith("walking.tau_")]
    q_names = [n for n in r.names if n.startswith("plant.q_")]
    np.savez(path, time=r.time, tau=np.array([r[n] for n in tau_names]).T, tau_names=np.array(tau_names),
             q=np.array([r[n] for n in q_names]).T, q_names=np.array(q_names))
    print(f"recorded {r.time[-1]:.3f} s of {WALK_SCENARIO}: {len(tau_names)} torques, {len(q_names)} coordinates")


def walk_case(path: str):
    """The replay: the logged torques drive a fresh plant.Plant from the walk's initial state."""
    import plant
    from fmus.plant_common.plant_fmu import sanitise
    log = np.load(path)

    def drive(on_step, **options):
        p = plant.Plant("cassie", terrain={"kind": "flat", "mu": 1.0}, **options)
        col = [list(log["q_names"]).index(f"plant.q_{sanitise(c)}") for c in p.coordinate_names]
        tau_col = [list(log["tau_names"]).index(f"walking.tau_{sanitise(j)}") for j in p.actuated_joints]
        p.set_state(log["q"][0, col], np.zeros(p.nu))
        on_step(p)
        for k in range(1, len(log["time"])):  # the torques logged at an interval's end are those it held
            p.set_torques(log["tau"][k, tau_col])
            p.push(0, [0.0, 0.0, 0.0])
            p.advance(log["time"][k])
            on_step(p)
        return p, log["q"][:, col]
    return drive


def controlled_case(robot: str, seconds: float):
    """Cassie or Digit standing under controllers.standing_pd (as the real-time-factor benchmarks)."""
    def drive(on_step, **options):
        import plant
        from controllers.standing import standing_guess, static_equilibrium
        from controllers.standing_pd import CONTROL_DT, STANDING, standing_controller
        p = plant.Plant(robot, terrain={"kind": "flat", "mu": 1.0}, **options)
        eq = static_equilibrium(p, standing_guess(p, robot, 0.0), STANDING[robot]["feet"])
        ctl = standing_controller(p, robot, eq)
        p.set_torques(ctl.torques(eq.q, np.zeros(p.core.nu)))
        p.set_state(eq.q, np.zeros(p.core.nu), modes={c: "stick" for c in p.contact_names})
        on_step(p)
        for _ in range(int(round(seconds / CONTROL_DT))):
            ctl.step(CONTROL_DT)
            on_step(p)
        return p, None
    return drive


def rabbit_case(seconds: float):
    """RABBIT's real-time-factor benchmark run (cosim.benchmarks.plant_bench.rabbit_walk), 1 ms inputs."""
    def drive(on_step, **options):
        from cosim.benchmarks.plant_bench import rabbit_walk
        return rabbit_walk(seconds, on_step=on_step, **options), None
    return drive


def run(drive, **options) -> dict:
    """One run of a case; the counters and times per simulated second from the first sample (after the set-up)."""
    qs, first = [], []

    def sample(p):
        if not first:
            first.append(p.core.integrator_stats())
            first.append((time.perf_counter(), time.process_time()))
        qs.append(p.q.copy())
    p, logged = drive(sample, **options)
    wall, cpu = time.perf_counter() - first[1][0], time.process_time() - first[1][1]
    s0, s1 = first[0], p.core.integrator_stats()
    per_s = {k: (s1[k] - s0[k]) / p.t for k in s1}
    return {"q": np.array(qs), "names": list(p.coordinate_names), "per_s": per_s, "wall": wall, "cpu": cpu,
            "t": p.t, "impacts": p.impact_count, "logged": logged}


def q_error(names, q, q_ref) -> str:
    """max |q - q_ref| over the 1 ms samples (every coordinate but the rods' ball-joint quaternions, and those),
    over the first 0.1 s and 0.5 s and the whole run, and when the difference first exceeds 1e-6 and 1e-3: an
    open-loop replay of a walk departs from any other run of it at a grazing contact, so the time of departure
    is the figure to compare there."""
    rod = np.array([":q" in c and "rod" in c for c in names])  # the rods' ball joints (their spin is undamped)
    n = min(len(q), len(q_ref))
    d = np.abs(q[:n] - q_ref[:n])
    dq = d[:, ~rod].max(axis=1)
    first = lambda tol: "%.3f s" % (np.argmax(dq > tol) * 1e-3) if (dq > tol).any() else "never"
    out = "max |q - q_ref| 0.1 s %.3g, 0.5 s %.3g, all %.3g (rods' quaternions %.3g); above 1e-6 at %s, 1e-3 at %s" % (
        dq[:101].max(), dq[:501].max(), dq.max(), d[:, rod].max() if rod.any() else 0.0, first(1e-6), first(1e-3))
    return out + "; "


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record-walk", metavar="NPZ", help="record the walk's plant inputs to this file and stop")
    ap.add_argument("--walk", metavar="NPZ", help="the recorded walk (case 'walk')")
    ap.add_argument("--seconds", type=float, default=0.5, help="simulated seconds per case (walk: the recording)")
    ap.add_argument("--cases", nargs="+", default=["cassie_stand", "digit_stand", "rabbit", "walk"])
    ap.add_argument("--configs", nargs="+", default=["adams", "erk"])
    ap.add_argument("--no-reference", action="store_true", help="skip the rtol 1e-11 reference runs")
    args = ap.parse_args(argv)
    if args.record_walk:
        record_walk(args.record_walk, args.seconds)
        return
    makers = {"cassie_stand": lambda: controlled_case("cassie", args.seconds),
              "digit_stand": lambda: controlled_case("digit", args.seconds),
              "rabbit": lambda: rabbit_case(max(args.seconds, 1.5)),
              "walk": lambda: walk_case(args.walk)}
    keys = ("rhs_evals", "root_evals", "steps", "err_test_fails", "reinits", "continuations", "solves")
    for case in args.cases:
        make = makers[case]()
        ref = None if args.no_reference else run(make, **REFERENCE)
        if ref is not None and ref["logged"] is not None:
            n = min(len(ref["q"]), len(ref["logged"]))
            print(f"{case}: reference replay vs the logged FMU run, max |q - q_fmu| "
                  f"{np.abs(ref['q'][:n] - ref['logged'][:n]).max():.3g} (rtol 1e-11 against the FMU's rtol)")
        for text in args.configs:
            r = run(make, **parse_config(text))
            err = "" if ref is None else q_error(r["names"], r["q"], ref["q"])
            if r["logged"] is not None and text == "adams":
                err += f"vs the logged FMU run {np.abs(r['q'] - r['logged'][:len(r['q'])]).max():.3g}; "
            print(f"{case} {text}: {r['t']:.3f} s simulated, wall {r['wall']:.2f} s, CPU {r['cpu']:.2f} s "
                  f"(real-time factor {r['t'] / r['wall']:.3f}), impacts {r['impacts']}; {err}per simulated s: "
                  + ", ".join(f"{k} {r['per_s'][k]:.0f}" for k in keys), flush=True)


if __name__ == "__main__":
    main()
