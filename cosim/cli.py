"""The ``cosim`` command line. Each sub-command lives in ``cosim/commands/<name>.py`` and exposes
``register(subparsers)``; this module only discovers and dispatches them."""
from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from . import commands


class UserError(Exception):
    """An error caused by the user's input; printed as one paragraph without a traceback (exit 2)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Terrain-aware bipedal locomotion: co-simulation master, verification and benchmarks.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except UserError as exc:
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # `python -m cosim.cli`: dispatch through the imported module, so that the UserError raised by
    # sub-commands (which import cosim.cli) is the class caught in main()
    from cosim.cli import main as _main

    sys.exit(_main())
