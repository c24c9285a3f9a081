"""The results folder of a run, written as the run goes so that an interrupted run leaves readable results.

Layout of ``results/<run>/``:

``scenario.resolved.toml``
    The scenario after overrides, defaults filled in, FMU paths absolute (written before the first step).
``fmus.json``
    Per component: role, FMU path, SHA-256, model name, GUID, version, generation tool.
``timeseries.csv``
    ``time`` then one column per logged signal (``component.variable``), flushed every
    ``logging.flush_interval`` wall-clock seconds and on close.
``events.csv``
    ``time,kind,source,value,message``, one line per event, flushed at once.
``metrics.json``
    Written at the end, also when the run is interrupted or fails: ``complete`` and ``stop_reason`` say why.
``plots/*.png``
    Written at the end by :mod:`cosim.plots`.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

TIMESERIES = "timeseries.csv"
EVENTS = "events.csv"
METRICS = "metrics.json"
RESOLVED = "scenario.resolved.toml"
FMUS = "fmus.json"


def _toml_safe(obj):
    """TOML has no null and no tuples: drop None, turn tuples into lists, infinities stay floats."""
    if isinstance(obj, dict):
        return {k: _toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_toml_safe(v) for v in obj]
    return obj


def _json_safe(obj):
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: Path, data) -> None:
    """Write JSON atomically (temporary file + rename), so a reader never sees half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(_json_safe(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
    os.replace(tmp, path)


class ResultsWriter:
    """Writes one run's folder (see the module docstring). All methods are cheap enough for the step loop.

    Parameters
    ----------
    folder : Path
        Created if missing; existing result files in it are replaced.
    columns : list of str
        Logged signal names (the CSV header after ``time``).
    flush_interval : float
        Wall-clock seconds between CSV flushes.
    """

    def __init__(self, folder: Path, columns: list[str], flush_interval: float = 1.0):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        for name in (METRICS, TIMESERIES, EVENTS):
            (self.folder / name).unlink(missing_ok=True)
        self.columns = list(columns)
        self.flush_interval = float(flush_interval)
        self._ts = open(self.folder / TIMESERIES, "w", newline="")
        self._ts.write(",".join(["time"] + self.columns) + "\n")
        self._ts.flush()
        self._fmt = ",".join(["%.17g"] * (len(self.columns) + 1)) + "\n"
        self._ev = open(self.folder / EVENTS, "w", newline="")
        self._ev_csv = csv.writer(self._ev)
        self._ev_csv.writerow(["time", "kind", "source", "value", "message"])
        self._ev.flush()
        self._last_flush = time.monotonic()

    def write_resolved(self, document: dict, overrides: list[str]) -> None:
        """Write the resolved scenario; it loads and runs again as it is (derived keys are left out)."""
        doc = _toml_safe(document)
        for c in doc.get("components", {}).values():
            c.pop("decimation", None)
        doc.get("logging", {}).pop("decimation", None)
        head = "# Resolved scenario written by cosim: defaults filled in, FMU paths absolute.\n"
        if overrides:
            head += "".join(f"# override: {o}\n" for o in overrides)
        with open(self.folder / RESOLVED, "w") as fh:
            fh.write(head)
            fh.write(tomli_w.dumps(doc))

    def write_fmus(self, records: dict) -> None:
        write_json(self.folder / FMUS, records)

    def row(self, t: float, values: np.ndarray) -> None:
        self._ts.write(self._fmt % (t, *values))
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval:
            self._ts.flush()
            self._last_flush = now

    def event(self, t: float, kind: str, source: str, value, message: str) -> None:
        self._ev_csv.writerow([repr(float(t)), kind, source, "" if value is None else value, message])
        self._ev.flush()

    def flush(self) -> None:
        for fh in (self._ts, self._ev):
            if not fh.closed:
                fh.flush()

    def write_metrics(self, metrics: dict) -> None:
        self.flush()
        write_json(self.folder / METRICS, metrics)

    def close(self) -> None:
        for fh in (self._ts, self._ev):
            if not fh.closed:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()


def read_timeseries(folder: Path) -> tuple[list[str], np.ndarray]:
    """Read ``timeseries.csv`` of a (possibly partial) run: ``(names, array (n_rows x n_columns))``.
    A last line cut by an interruption is dropped."""
    path = Path(folder) / TIMESERIES
    with open(path) as fh:
        header = fh.readline().strip().split(",")
        rows = []
        for line in fh:
            parts = line.strip().split(",")
            if len(parts) != len(header):
                break
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                break
    return header, np.array(rows, dtype=float).reshape(-1, len(header))


def read_events(folder: Path) -> list[dict]:
    with open(Path(folder) / EVENTS, newline="") as fh:
        return [dict(r, time=float(r["time"])) for r in csv.DictReader(fh)]


def read_metrics(folder: Path) -> dict | None:
    path = Path(folder) / METRICS
    if not path.is_file():
        return None
    with open(path) as fh:
        return json.load(fh)


class ResultsFolderError(ValueError):
    """A results folder lacks a file or a signal that a reader needs; the message names the folder and it."""


class ColumnNotLogged(ResultsFolderError, KeyError):
    """A signal asked of a run (:class:`LoggedColumns`) that the run did not log."""


class LoggedColumns:
    """The logged signals of a run by name: ``run["time"]`` the times, ``run["component.variable"]`` a column;
    for classes with ``names`` (list of str), ``time`` (ndarray (n,)), ``values`` (ndarray (n, len(names))) and
    ``folder`` (Path or None)."""

    def __getitem__(self, column: str) -> np.ndarray:
        if column == "time":
            return self.time
        try:
            return self.values[:, self.names.index(column)]
        except ValueError:
            where = f"{self.folder / TIMESERIES}: " if self.folder is not None else ""
            raise ColumnNotLogged(f"{where}no column '{column}'; logged: {', '.join(self.names)}") from None

    def has(self, column: str) -> bool:
        return column == "time" or column in self.names


@dataclass
class ResultsFolder(LoggedColumns):
    """The files of one results folder read back, also a partial run's (a fall, an interruption, an FMU error).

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
    """

    folder: Path
    names: list
    time: np.ndarray
    values: np.ndarray
    events: list
    metrics: dict | None

    def events_of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["kind"] == kind]


def read_results_folder(folder) -> ResultsFolder:
    """Read the time series, events and metrics of the results folder ``folder``.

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
    return ResultsFolder(folder, header[1:], data[:, 0], data[:, 1:], events, read_metrics(folder))
