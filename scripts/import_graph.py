"""Print the package-level import graph of the project and exit with status 1 if it has a cycle.

Usage: ``python scripts/import_graph.py [ROOT]`` (default: the repository this script is in).

Every ``import`` and ``from ... import`` statement of every module of the top-level packages counts, also the
ones inside functions (a deferred import is still a dependency); relative imports are resolved against the
module's package. An edge ``a -> b`` means that some module of package ``a`` imports from package ``b``. The
output lists each package with the packages it imports, the modules responsible, and then either ``no cycle``
or each cycle found.
"""
from __future__ import annotations

import ast
import sys
import textwrap
from pathlib import Path

PACKAGES = ("models", "controllers", "plant", "fmus", "cosim", "experiments")


def imported_modules(path: Path, root: Path) -> set[str]:
    """The absolute names of the modules one source file imports."""
    module = ".".join(path.relative_to(root).with_suffix("").parts)
    parts = module.split(".")
    if path.name != "__init__.py":
        parts = parts[:-1]  # the package the module is in
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level + 1]
                names.add(".".join(base + ([node.module] if node.module else [])))
            else:
                names.add(node.module)
    return names


def package_graph(root: Path) -> dict[str, dict[str, list[str]]]:
    """``{package: {imported package: [importing modules]}}`` over :data:`PACKAGES` found under ``root``."""
    graph: dict[str, dict[str, list[str]]] = {}
    for package in PACKAGES:
        folder = root / package
        if not (folder / "__init__.py").is_file():
            continue
        edges: dict[str, list[str]] = {}
        for path in sorted(folder.rglob("*.py")):
            for name in imported_modules(path, root):
                target = name.split(".")[0]
                if target in PACKAGES and target != package:
                    edges.setdefault(target, []).append(str(path.relative_to(root)))
        graph[package] = {t: sorted(set(m)) for t, m in sorted(edges.items())}
    return graph


def cycles(graph: dict[str, dict]) -> list[list[str]]:
    """Each elementary cycle once, as the list of its packages starting at the smallest name."""
    found = set()

    def walk(start: str, node: str, path: list[str]) -> None:
        for nxt in graph.get(node, {}):
            if nxt == start:
                found.add(tuple(path))
            elif nxt not in path and nxt > start:
                walk(start, nxt, path + [nxt])

    for start in sorted(graph):
        walk(start, start, [start])
    return [list(c) for c in sorted(found)]


def main(argv: list[str]) -> int:
    root = Path(argv[1]).resolve() if len(argv) > 1 else Path(__file__).resolve().parents[1]
    graph = package_graph(root)
    for package, edges in graph.items():
        print(f"{package} -> {', '.join(edges) or '(nothing)'}")
        for target, modules in edges.items():
            print(textwrap.fill(", ".join(modules), width=110, initial_indent=f"    {target}: ",
                                subsequent_indent=" " * 8, break_on_hyphens=False))
    found = cycles(graph)
    if not found:
        print("no cycle")
        return 0
    for c in found:
        print("cycle: " + " -> ".join(c + [c[0]]))
    return 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
