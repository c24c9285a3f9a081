"""``cosim list``: the bundled scenarios, one line each."""
from __future__ import annotations

import tomllib


def register(sub) -> None:
    p = sub.add_parser("list", help="list the bundled scenarios",
                       description="List the bundled scenarios (cosim/scenarios/*.toml) with their "
                                   "description; run one with `cosim run NAME`.")
    p.set_defaults(handler=run)


def run(args) -> int:
    from cosim.scenario import bundled_scenarios

    rows = []
    for path in bundled_scenarios():
        try:
            with open(path, "rb") as fh:
                desc = tomllib.load(fh).get("scenario", {}).get("description", "")
        except tomllib.TOMLDecodeError as exc:
            desc = f"(unreadable: {exc})"
        rows.append((path.stem, desc))
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        print(f"{name.ljust(width)}  {desc}")
    return 0
