"""A results folder read back for figures and animations, also when the run ended early (a fall, an interruption).

One job: read what ``cosim run`` wrote (``docs/scenarios.md`` "Results folder") into one object, with the
terrain of the resolved scenario and the end of the run, and say clearly what is missing. The files are read
with :mod:`cosim.results` (the one reader of them); the resolved scenario is read as plain TOML, so that a
folder copied to another machine (FMU paths that no longer exist) still reads.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.results import EVENTS, RESOLVED, TIMESERIES, read_events, read_metrics, read_timeseries
from cosim.scenario import Patch

__all__ = ["ResultsFolderError", "RunFolder", "read_run_folder"]

#: The terrain of a run whose folder holds no resolved scenario: one flat patch, mu = 1 (the scenario default).
FLAT = Patch(0.0, 0.0, 0.0, 1.0, (-math.inf, math.inf), (-math.inf, math.inf))


class ResultsFolderError(ValueError):
    """A results folder lacks a file or a signal that a figure needs; the message names the folder and it."""


@dataclass
class RunFolder:
    """One run's results folder.

    Attributes
    ----------
    folder : Path
    names : list of str
        Logged columns (``component.variable``), without ``time``.
    time : ndarray (n,)
        Logged times (s).
    values : ndarray (n, len(names))
    events : list of dict
        ``time, kind, source, value, message`` (``events.csv``; empty if the file is missing).
    metrics : dict or None
        ``metrics.json`` (None when the run was killed before writing it).
    scenario : dict
        The resolved scenario document (empty if ``scenario.resolved.toml`` is missing).
    """

    folder: Path
    names: list
    time: np.ndarray
    values: np.ndarray
    events: list
    metrics: dict | None
    scenario: dict = field(default_factory=dict)

    def __getitem__(self, column: str) -> np.ndarray:
        if column == "time":
            return self.time
        try:
            return self.values[:, self.names.index(column)]
        except ValueError:
            raise ResultsFolderError(f"{self.folder / TIMESERIES}: no column '{column}'; "
                                     f"logged: {', '.join(self.names)}") from None

    def has(self, column: str) -> bool:
        return column == "time" or column in self.names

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

    def events_of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["kind"] == kind]


def read_run_folder(folder) -> RunFolder:
    """Read the results folder ``folder`` (see the module docstring).

    Raises
    ------
    ResultsFolderError
        If the folder or its ``timeseries.csv`` does not exist, or the time series has no rows.
    """
    folder = Path(folder)
    if not (folder / TIMESERIES).is_file():
        what = "does not exist" if not folder.is_dir() else f"has no {TIMESERIES}"
        raise ResultsFolderError(f"{folder}: {what}; expected a results folder written by `cosim run --out`")
    header, data = read_timeseries(folder)
    if header[0] != "time" or data.shape[0] == 0:
        raise ResultsFolderError(f"{folder / TIMESERIES}: no logged rows (header {header[:4]}...)")
    events = read_events(folder) if (folder / EVENTS).is_file() else []
    scenario = {}
    if (folder / RESOLVED).is_file():
        with open(folder / RESOLVED, "rb") as fh:
            scenario = tomllib.load(fh)
    return RunFolder(folder, header[1:], data[:, 0], data[:, 1:], events, read_metrics(folder), scenario)
