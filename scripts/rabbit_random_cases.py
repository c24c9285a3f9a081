"""Issue 18, one-off (not in CI): run N random RABBIT cases of the kind ``fmu.plant_rabbit.matches_reference``
draws (``fmus/plant_rabbit/declaration.py``: random_cases) on the Python plant, driven as the FMU is
(``reference``), and count the CVODE failures (``plant.IntegratorError``) and any other exception.

Usage: python scripts/rabbit_random_cases.py [N] [--seed S]
"""
from __future__ import annotations

import argparse
import collections
import time

import numpy as np


def main() -> None:
    import plant
    from fmus.plant_rabbit import declaration as rabbit
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=18)
    args = ap.parse_args()
    cases = rabbit.random_cases(np.random.default_rng(args.seed), args.n)
    failures, other, impacts = [], collections.Counter(), 0
    t0 = time.perf_counter()
    for k, case in enumerate(cases):
        try:
            out = rabbit.reference(case)
            impacts += int(out[-1]["impact_count"])
        except plant.IntegratorError as e:
            failures.append((k, str(e)[:160]))
        except Exception as e:  # reported, never hidden
            other[type(e).__name__] += 1
            failures.append((k, f"{type(e).__name__}: {str(e)[:160]}"))
    print(f"{args.n} cases (seed {args.seed}), {impacts} impacts in all: {len(failures)} failures "
          f"({len(failures) - sum(other.values())} CVODE, other {dict(other)}), {time.perf_counter() - t0:.0f} s wall")
    for k, msg in failures[:20]:
        print(f"  case {k}: {msg}")


if __name__ == "__main__":
    main()
