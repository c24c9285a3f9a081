"""Registration by import: the check and benchmark modules register themselves when imported (``@check``,
``@benchmark``); :func:`import_modules` imports the modules of a package whose names end with a suffix."""
from __future__ import annotations

import importlib
import pkgutil


def import_modules(package_name: str, suffix: str) -> None:
    """Import every module of the package ``package_name`` whose name ends with ``suffix`` (e.g. ``_checks``)."""
    package = importlib.import_module(package_name)
    for info in pkgutil.iter_modules(package.__path__):
        if info.name.endswith(suffix):
            importlib.import_module(f"{package_name}.{info.name}")
