"""Co-simulation master, verification and benchmark front ends for terrain-aware bipedal locomotion.

The Python API mirrors ``cosim run``::

    import cosim
    r = cosim.run("alip_closed_loop_slope", stop_time=4.0, controller={"foot_placement": "alip_1step.fmu"})
    r.metrics["fell"], r["alip.x_c"]
"""
from __future__ import annotations

import time
from pathlib import Path

__all__ = ["run", "load_scenario", "default_results_dir"]


def default_results_dir(name: str, root: Path | str = "results") -> Path:
    """``results/<name>-<UTC time stamp>`` (a counter is appended if it exists)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    base = Path(root) / f"{name}-{stamp}"
    p, i = base, 1
    while p.exists():
        p, i = Path(f"{base}-{i}"), i + 1
    return p


def load_scenario(scenario, sets=(), controllers=()):
    """See :func:`cosim.scenario.load_scenario`."""
    from .scenario import load_scenario as _load
    return _load(scenario, sets, controllers)


def run(scenario, *, out=None, set=None, controller=None, progress: bool = False, plots: bool = True,
        **overrides):
    """Run a scenario, as ``cosim run`` does, and return its :class:`cosim.master.RunResult`.

    Parameters
    ----------
    scenario : str, os.PathLike, dict or Scenario
        A scenario file, the name of a bundled scenario (``cosim list``), a raw document or a loaded scenario.
    out : path, None or False
        Results folder; ``None`` (default) is ``results/<name>-<time stamp>`` in the working folder, ``False``
        keeps everything in memory (nothing is written, no plots).
    set : dict or list of "key=value", optional
        Overrides with dotted keys, as ``--set`` (``{"terrain.patches.0.mu": 0.3}``).
    controller : dict, optional
        ``{role: fmu_path}``, as ``--controller ROLE=FMU``.
    progress : bool
        Show the progress bar.
    plots : bool
        Write the PNG plots into the results folder at the end.
    **overrides
        Shorthand overrides: ``stop_time=2.0`` (a ``[scenario]`` key), ``alip__m=30.0`` (``__`` stands for
        ``.``, here the start value ``m`` of component ``alip``).

    Returns
    -------
    RunResult
        Logged time series (``result["comp.var"]``), events, metrics and FMU records.
    """
    from .master import Master
    from .scenario import load_scenario as _load

    sets: list = []
    if isinstance(set, dict):
        sets += [(k, v) for k, v in set.items()]
    elif set:
        sets += list(set)
    sets += [(k.replace("__", "."), v) for k, v in overrides.items()]
    controllers = [(k, str(v)) for k, v in (controller or {}).items()]
    sc = _load(scenario, sets, controllers)
    folder = None if out is False else Path(out) if out is not None else default_results_dir(sc.name)
    result = Master(sc, folder, progress=progress).run()
    if folder is not None and plots:
        from .plots import write_plots
        write_plots(result, folder / "plots")
    return result
