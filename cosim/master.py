"""The co-simulation master: FMI initialisation, multi-rate Gauss-Seidel / Jacobi stepping, schedules,
stop rules, events and logging.

Time is never accumulated: base step ``n`` is at :math:`t_n = t_0 + n h` (STYLE.md rule 5). A component with
step :math:`k h` steps at the base steps with ``n % k == 0`` from :math:`t_n` by :math:`k h`.

Gauss-Seidel (the default), for each base step and each due component in ``scenario.order``:
set its inputs from the latest outputs, step it, read its outputs (so later components see them in the same
step). Jacobi: set the inputs of every due component from the outputs at :math:`t_n`, step them all, then read
them all -- the fixed-step algorithm of libcosim, which ``cosim.fmpy_equals_libcosim`` compares against.

Initialisation: instantiate and set up every FMU, set the scenario's start values, enter initialisation mode,
propagate outputs to inputs ``scenario.init_iterations`` times, exit initialisation mode.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cli import UserError
from .component import Component, FMUCallError, fmu_record
from .metrics import MetricsAccumulator
from .results import LoggedColumns, ResultsWriter
from .scenario import TIME_RTOL, Scenario
from .wiring import Plan, build_plan


class SimulationError(UserError, RuntimeError):
    """A run stopped on an FMU error; the partial results and metrics (with the reason) are on disk."""


@dataclass
class RunResult(LoggedColumns):
    """What a run produced (also on disk in ``folder`` when it was written); ``result["plant.q_x"]`` is a logged
    column (:class:`cosim.results.LoggedColumns`).

    Attributes
    ----------
    names : list of str
        Logged signals (``component.variable``), the columns of ``values``.
    time : ndarray (n,)
        Logged communication points (s).
    values : ndarray (n, len(names))
    events : list of dict
        ``time, kind, source, value, message``.
    metrics : dict
        As in ``metrics.json``.
    fmus : dict
        Per component: role, path, sha256, model name, GUID, version.
    """

    names: list
    time: np.ndarray
    values: np.ndarray
    events: list
    metrics: dict
    fmus: dict
    folder: Path | None = None
    scenario: Scenario | None = field(default=None, repr=False)


class _Rows:
    """Logged rows in preallocated float64 blocks (a list of small arrays costs ~5x the memory)."""

    def __init__(self, width: int, block: int = 8192):
        self.width, self.block = width, block
        self.blocks: list[np.ndarray] = []
        self.n = 0  # rows in the last block

    def append(self, t: float, values: np.ndarray) -> None:
        if not self.blocks or self.n == self.block:
            self.blocks.append(np.empty((self.block, self.width + 1)))
            self.n = 0
        row = self.blocks[-1][self.n]
        row[0] = t
        row[1:] = values
        self.n += 1

    def array(self) -> np.ndarray:
        if not self.blocks:
            return np.zeros((0, self.width + 1))
        return np.concatenate(self.blocks[:-1] + [self.blocks[-1][:self.n]])


class _Terrain:
    """The built-in terrain source: outputs (k_x, k_y, z_0, mu, z) of the patch under the probe point."""

    def __init__(self, patches, probe):
        self.patches = patches
        self.probe = probe
        self.static = probe == (None, None) or len(patches) == 1

    def patch_at(self, x: float, y: float):
        best, dist = None, math.inf
        for p in self.patches:
            if p.contains(x, y):
                return p
            dx = max(p.x[0] - x, 0.0, x - p.x[1])
            dy = max(p.y[0] - y, 0.0, y - p.y[1])
            d = math.hypot(dx, dy)
            if d < dist:
                best, dist = p, d
        return best

    def evaluate(self, yv: np.ndarray, off: int) -> None:
        px = float(yv[self.probe[0]]) if self.probe[0] is not None else 0.0
        py = float(yv[self.probe[1]]) if self.probe[1] is not None else 0.0
        p = self.patch_at(px, py)
        yv[off:off + 5] = (p.k_x, p.k_y, p.z_0, p.mu, p.height(px, py))


class Master:
    """Runs one scenario. Use :func:`cosim.run` or ``cosim run`` unless you need the pieces.

    Parameters
    ----------
    scenario : Scenario
        From :func:`cosim.scenario.load_scenario`.
    out : Path or None
        Results folder (``None``: keep results in memory only).
    progress : bool
        Show a progress bar (simulated time and real-time factor) on stderr.
    """

    def __init__(self, scenario: Scenario, out: Path | None = None, progress: bool = False):
        self.scenario = scenario
        self.plan: Plan = build_plan(scenario)
        self.out = Path(out) if out is not None else None
        self.progress = progress
        self.events: list[dict] = []
        self.t = scenario.settings["start_time"]
        self.writer: ResultsWriter | None = None

    # -- events -----------------------------------------------------------------------------------------
    def _event(self, kind: str, source: str, value, message: str) -> None:
        self.events.append({"time": self.t, "kind": kind, "source": source, "value": value, "message": message})
        self.acc.count(kind)
        if self.writer is not None:
            self.writer.event(self.t, kind, source, value, message)

    def _on_fmu_log(self, instance: str, status: int, category: str, message: str) -> None:
        kind = "fmu_error" if status >= 3 else "fmu_warning" if status >= 1 else "fmu_log"
        self._event(kind, instance, status, f"[{category}] {message}"[:500])

    # -- the run ----------------------------------------------------------------------------------------
    def run(self) -> RunResult:
        """Initialise the FMUs and step to ``stop_time`` or a stop rule.

        Returns
        -------
        RunResult
            Also written to ``out`` as the run goes.

        Raises
        ------
        SimulationError
            An FMU call failed; the partial results and ``metrics.json`` (with the reason) are written.
        KeyboardInterrupt
            Re-raised after the partial results and ``metrics.json`` are written; its ``partial_result``
            attribute holds the :class:`RunResult` so far.
        """
        sc, plan = self.scenario, self.plan
        st = sc.settings
        t0, h, t_stop = st["start_time"], st["step"], st["stop_time"]
        n_total = int(math.ceil((t_stop - t0) / h - TIME_RTOL * (t_stop - t0) / h))
        y = np.zeros(plan.n_signals)
        terrain_off = plan.terrain_offset
        mu_slot = terrain_off + 3 if plan.terrain_used else None
        self.acc = MetricsAccumulator(plan.aliases, mu_slot, sc.data["metrics"]["settle_time"])
        records = {}
        for name, cp in plan.components.items():
            records[name] = {"role": cp.role, **fmu_record(cp.info)}
        if self.out is not None:
            self.writer = ResultsWriter(self.out, plan.log_names, sc.data["logging"]["flush_interval"])
            self.writer.write_resolved(sc.data, sc.overrides)
            self.writer.write_fmus(records)
        rows = _Rows(len(plan.log_names))
        wall0 = time.perf_counter()
        comps: dict[str, Component] = {}
        state = {"reason": None, "complete": False, "fell": False, "fell_time": None, "n": 0}
        bar = None
        try:
            for name, cp in plan.components.items():
                comps[name] = Component(name, cp.info, on_log=self._on_fmu_log)
            order = [comps[n] for n in plan.order]
            cplans = {n: plan.components[n] for n in plan.order}
            for name, c in comps.items():
                cp = plan.components[name]
                c.bind(cp.outputs, cp.inputs, y[cp.y_offset:cp.y_offset + len(cp.outputs)])
                c.instantiate(t0, t_stop)
                for v, value in cp.parameters:
                    c.set_value(v, value)
            terrain = _Terrain(sc.patches(), plan.probe)
            for c in order:
                c.enter_initialization()

            def route(c: Component, cp) -> None:
                if cp.inputs:
                    np.take(y, cp.src_index, out=c.in_values)
                    if cp.identity is False:
                        c.in_values *= cp.gain
                        c.in_values += cp.offset
                    c.set_inputs()

            for _ in range(st["init_iterations"]):
                for c in order:
                    c.get_outputs()
                if plan.terrain_used:
                    terrain.evaluate(y, terrain_off)
                for c in order:
                    route(c, cplans[c.name])
            for c in order:
                c.exit_initialization()
            for c in order:
                c.get_outputs()
            if plan.terrain_used:
                terrain.evaluate(y, terrain_off)
            derived = plan.derived

            def update_derived():
                for slot, src, g, o in derived:
                    y[slot] = g * y[src] + o

            update_derived()

            schedule = sorted(plan.schedule, key=lambda e: e[0]["time"])
            pending = [(s["time"], i, s, target, s["value"]) for i, (s, target) in enumerate(schedule)]
            log_idx, log_dec = plan.log_index, sc.data["logging"]["decimation"]
            stops = [(r, s, r["after"], r["below"], r["above"]) for r, s in plan.stops]
            watches = [[e, s, float(y[s])] for e, s in plan.watches]
            jacobi = st["algorithm"] == "jacobi"
            due_all = [(c, cplans[c.name], cplans[c.name].decimation) for c in order]

            def log_row(t):
                v = y[log_idx]
                rows.append(t, v)
                if self.writer is not None:
                    self.writer.row(t, v)

            self.t = t0
            log_row(t0)
            self.acc.update(t0, y)
            if self.progress:
                from tqdm import tqdm
                bar = tqdm(total=round(t_stop - t0, 9), unit="s", desc=sc.name, leave=True,
                           bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.2f}/{total:.2f} s "
                                      "[{elapsed}<{remaining}{postfix}]")
            last_bar = time.perf_counter()
            self._loop_start = last_bar
            stop = False
            for n in range(n_total):
                t = t0 + n * h
                self.t = t
                while pending and pending[0][0] <= t + 0.5 * h:
                    pending.sort(key=lambda e: (e[0], e[1]))
                    _, i, s, target, value = pending.pop(0)
                    prev = self._apply(target, value, terrain, comps)
                    if plan.terrain_used:
                        terrain.evaluate(y, terrain_off)
                    self._event("schedule", s["set"], value, s["note"] or f"{s['set']} = {value!r}")
                    if s.get("duration") and s.get("_restore") is None:
                        r = dict(s, _restore=True, note=f"{s['set']} restored to {prev!r}")
                        pending.append((s["time"] + s["duration"], len(schedule) + i, r, target, prev))
                        pending.sort(key=lambda e: (e[0], e[1]))
                if plan.terrain_used and not terrain.static:
                    terrain.evaluate(y, terrain_off)
                if jacobi:
                    due = [(c, cp, k) for c, cp, k in due_all if n % k == 0]
                    for c, cp, k in due:
                        route(c, cp)
                    for c, cp, k in due:
                        if c.do_step(t, k * h) == 2:
                            stop = self._discard(c, state)
                    for c, cp, k in due:
                        c.get_outputs()
                else:
                    for c, cp, k in due_all:
                        if n % k:
                            continue
                        route(c, cp)
                        if c.do_step(t, k * h) == 2:
                            stop = self._discard(c, state)
                        c.get_outputs()
                t1 = t0 + (n + 1) * h
                self.t = t1
                state["n"] = n + 1
                if plan.terrain_used and not terrain.static:
                    terrain.evaluate(y, terrain_off)
                if derived:
                    update_derived()
                self.acc.update(t1, y)
                for w in watches:
                    e, s, prev = w
                    new = float(y[s])
                    if new != prev:
                        w[2] = new
                        trig = e["on"]
                        if (trig == "change" or (trig == "rise" and new > prev) or (trig == "nonzero" and new != 0)
                                or (trig == "equals" and new == e["value"])):
                            self._event(e["kind"], e["signal"], new, f"{e['signal']}: {prev:g} -> {new:g}")
                            if e["kind"] == "impact" and new - prev > 1:
                                for _ in range(int(new - prev) - 1):
                                    self.acc.count("impact")
                for r, s, after, below, above in stops:
                    if t1 >= after:
                        val = float(y[s])
                        if (below is not None and val < below) or (above is not None and val > above):
                            state["reason"] = f"stop rule: {r['reason']} (t = {t1:.4f} s, value {val:.6g})"
                            if r["fall"]:
                                state["fell"], state["fell_time"] = True, t1
                            self._event("stop", r["signal"], val, state["reason"])
                            stop = True
                            break
                if (n + 1) % log_dec == 0 or stop or n + 1 == n_total:
                    log_row(t1)
                if bar is not None:
                    now = time.perf_counter()
                    if now - last_bar > 0.2:
                        bar.n = round(t1 - t0, 9)
                        bar.set_postfix_str(f"RTF {(t1 - t0) / max(now - wall0, 1e-9):.2f}", refresh=False)
                        bar.refresh()
                        last_bar = now
                if stop:
                    break
            self._loop_end = time.perf_counter()
            if state["reason"] is None:
                state["reason"] = "stop_time reached"
                state["complete"] = True
            elif not state["fell"] and not state.get("discard"):
                state["complete"] = True  # a non-fall stop rule is a normal end
        except KeyboardInterrupt as exc:
            state["reason"] = f"interrupted ({getattr(exc, 'signame', 'SIGINT')}) at t = {self.t:.4f} s"
            exc.partial_result = self._finish(state, wall0, rows, records, comps, bar)
            raise
        except FMUCallError as exc:
            state["reason"] = f"error at t = {self.t:.4f} s: {exc}"
            self._finish(state, wall0, rows, records, comps, bar)
            where = f"; partial results in {self.out}" if self.out is not None else ""
            raise SimulationError(f"{sc.source}: the run failed at t = {self.t:.4f} s: {exc}{where}") from None
        except BaseException as exc:
            state["reason"] = f"error at t = {self.t:.4f} s: {type(exc).__name__}: {exc}"
            self._finish(state, wall0, rows, records, comps, bar)
            raise
        return self._finish(state, wall0, rows, records, comps, bar)

    def _discard(self, c: Component, state: dict) -> bool:
        state["reason"] = f"{c.name} returned fmi2Discard at t = {self.t:.4f} s (the FMU asked to stop)"
        state["discard"] = True
        self._event("stop", c.name, 2, state["reason"])
        return True

    def _apply(self, target, value, terrain: _Terrain, comps: dict):
        kind, what = target
        if kind == "terrain":
            if what == "mu":
                prev = terrain.patches[0].mu
                for p in terrain.patches:
                    p.mu = float(value)
                return prev
            _, idx, key = what.split(".")
            p = terrain.patches[int(idx)]
            prev = getattr(p, key)
            setattr(p, key, float(value))
            return prev
        c = comps[kind]
        prev = c.get_value(what)
        c.set_value(what, value)
        return prev

    def _finish(self, state, wall0, rows: _Rows, records, comps, bar) -> RunResult:
        wall = time.perf_counter() - wall0
        if bar is not None:  # the final state is drawn once, by close()
            bar.n = round(self.t - self.scenario.settings["start_time"], 9)
            bar.set_postfix_str(f"RTF {bar.n / max(wall, 1e-9):.2f}", refresh=False)
            bar.close()
        for c in comps.values():
            c.close()
        st = self.scenario.settings
        sim = self.t - st["start_time"]
        metrics = {
            "scenario": self.scenario.name,
            "complete": bool(state["complete"]),
            "stop_reason": state["reason"],
            "fell": bool(state["fell"]),
            "fell_time": state["fell_time"],
            "t_start": st["start_time"],
            "t_end": self.t,
            "base_steps": state["n"],
            "wall_time": wall,
            "real_time_factor": sim / wall if wall > 0 else None,
            "step_loop_wall_time": (getattr(self, "_loop_end", None) or time.perf_counter())
                                   - getattr(self, "_loop_start", wall0 + wall),
            "algorithm": st["algorithm"],
            **self.acc.summary(),
            "controllers": {n: {"role": r["role"], "fmu": r["path"], "sha256": r["sha256"]}
                            for n, r in records.items()},
            "overrides": list(self.scenario.overrides),
        }
        names = list(self.plan.log_names)
        data = rows.array()
        if self.writer is not None:
            self.writer.write_metrics(metrics)
            self.writer.close()
        return RunResult(names, data[:, 0].copy(), data[:, 1:], self.events, metrics, records, self.out,
                         self.scenario)
