"""A results folder read back for figures and animations, also when the run ended early (a fall, an interruption).

One job: read what ``cosim run`` wrote (``docs/scenarios.md`` "Results folder") into one object, with the
terrain of the resolved scenario and the end of the run, and say clearly what is missing. The files are read
with :func:`cosim.results.read_results_folder` (the one reader of them); the resolved scenario is read as plain TOML, so that a
folder copied to another machine (FMU paths that no longer exist) still reads.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

from cosim.results import RESOLVED, ResultsFolder, ResultsFolderError, read_results_folder
from cosim.scenario import Patch

__all__ = ["ResultsFolderError", "RunFolder", "read_run_folder"]

#: The terrain of a run whose folder holds no resolved scenario: one flat patch, mu = 1 (the scenario default).
FLAT = Patch(0.0, 0.0, 0.0, 1.0, (-math.inf, math.inf), (-math.inf, math.inf))


@dataclass
class RunFolder(ResultsFolder):
    """One run's results folder (:class:`cosim.results.ResultsFolder`: time series, events, metrics) with its
    resolved scenario.

    Attributes
    ----------
    scenario : dict
        The resolved scenario document (empty if ``scenario.resolved.toml`` is missing).
    """

    scenario: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.scenario.get("scenario", {}).get("name", self.folder.name)

    @property
    def robot(self) -> str:
        """The scenario's ``robot`` ("" when not given)."""
        return self.scenario.get("scenario", {}).get("robot", "")

    @property
    def patches(self) -> list[Patch]:
        """The resolved ``[terrain]`` patches (one flat patch, mu = 1, when the folder has no resolved scenario)."""
        pats = self.scenario.get("terrain", {}).get("patches")
        return [Patch(**{**p, "x": tuple(p["x"]), "y": tuple(p["y"])}) for p in pats] if pats else [FLAT]

    def parameter(self, component: str, variable: str):
        """Start value of ``component.variable`` in the resolved scenario's ``parameters`` (None if not set)."""
        return self.scenario.get("components", {}).get(component, {}).get("parameters", {}).get(variable)

    @property
    def fall_time(self) -> float | None:
        """``metrics.fell_time`` when a stop rule detected a fall, else None."""
        m = self.metrics or {}
        return float(m["fell_time"]) if m.get("fell") and m.get("fell_time") is not None else None


def read_run_folder(folder) -> RunFolder:
    """Read the results folder ``folder`` with its resolved scenario (see the module docstring); raises
    ResultsFolderError as :func:`cosim.results.read_results_folder` does."""
    run = read_results_folder(folder)
    scenario = {}
    if (run.folder / RESOLVED).is_file():
        with open(run.folder / RESOLVED, "rb") as fh:
            scenario = tomllib.load(fh)
    return RunFolder(**vars(run), scenario=scenario)
