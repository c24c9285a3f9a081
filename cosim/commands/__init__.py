"""Sub-commands of ``cosim``: one module each, with ``register(subparsers)``; the helpers they share."""
from __future__ import annotations


def table_lines(rows) -> list[str]:
    """``rows`` (the header first, every cell a string) as left-aligned columns, a dashed line under the header."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def add_json_and_filter(p, what: str, json_keys: str) -> None:
    """The ``--json FILE`` and ``-k/--filter TEXT`` options of a sub-command that runs named ``what``."""
    p.add_argument("--json", metavar="FILE", help=f"also write the results as a JSON list of objects with keys "
                                                  f"{json_keys}")
    p.add_argument("-k", "--filter", metavar="TEXT", help=f"run only {what} whose name contains TEXT")
