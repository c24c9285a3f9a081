"""Issue 18 diagnosis: drop Cassie (0.5 s) and Digit (0.3 s) 5 cm under the standing joint PD law and split every
lift-off by the centre of pressure of its foot (cosim/verification/plant_pd_drop.py).

Usage: python scripts/pd_drop_diagnosis.py [cassie|digit ...] [--duration S] [--law LAW] [--json FILE]
"""
from __future__ import annotations

import argparse
import json

from cosim.verification.plant_pd_drop import pd_drop

DURATIONS = {"cassie": 0.5, "digit": 0.3}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["cassie", "digit"])
    ap.add_argument("--duration", type=float, default=None, help="s (default: Cassie 0.5, Digit 0.3)")
    ap.add_argument("--law", default="load_scaled", help="a joint PD law of controllers.standing_pd.DROP_LAWS")
    ap.add_argument("--json", default=None, help="write every figure and the lift-off log here")
    args = ap.parse_args()
    out = {}
    for robot in args.robots:
        r = pd_drop(robot, args.duration or DURATIONS[robot], law=args.law)
        out[robot] = r
        s = r["liftoff_cop_split"]
        print(f"{robot} ({args.law}): {r['simulated_s']:.3f} s simulated in {r['wall_s']:.1f} s; impact resets {r['impact_resets']}, "
              f"Zeno {r['zeno_events']}, lift-offs {r['liftoffs']} (CoP strictly inside {s['inside']}, on an edge "
              f"{s['edge']}, at an impact {s['at_impact']} + {s['at_impact_tiny']} below 1e-4 m/s; released into the "
              f"terrain {s['released_into_terrain']}), slips {r['slips']}, deepest point "
              f"{r['deepest_penetration_m']:.3g} m, at rest from {r['time_to_rest_s']}, "
              f"KE {r['final_kinetic_energy_J']:.3g} J, worst energy change at an impact "
              f"{r['worst_energy_change_at_impact_J']:.2g} J ({r['worst_relative_energy_change_at_impact']:.2g} of T-)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=str)


if __name__ == "__main__":
    main()
