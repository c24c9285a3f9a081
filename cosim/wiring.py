"""Wiring: resolve a scenario's names against the FMUs' model descriptions and build the routing plan.

Every signal the master touches gets one slot in a flat float64 vector ``y`` (component outputs in component
order, then the terrain outputs). A connection is ``input = gain * y[src] + offset``. Checks here: each
variable exists (else the closest names are listed), causality fits the use (outputs feed inputs, inputs are
set, parameters are tunable when scheduled) and types match.
"""
from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .component import FMUInfo, read_fmu
from .scenario import TERRAIN_OUTPUTS, Scenario, ScenarioError, closest, split_signal

NUMERIC = ("Real", "Integer", "Boolean", "Enumeration")
READABLE = ("output", "local", "parameter", "calculatedParameter", "input")


def _vtype(v) -> str:
    return "Integer" if v.type == "Enumeration" else v.type


@dataclass
class ComponentPlan:
    name: str
    info: FMUInfo
    role: str
    decimation: int
    parameters: list  # (ScalarVariable, value)
    outputs: list = field(default_factory=list)  # ScalarVariables read each step, in y order
    y_offset: int = 0
    inputs: list = field(default_factory=list)  # ScalarVariables set from connections
    src_index: np.ndarray | None = None  # y slot feeding each input
    gain: np.ndarray | None = None
    offset: np.ndarray | None = None
    identity: bool = True  # every connection into it has gain 1 and offset 0


@dataclass
class Plan:
    """The resolved routing of a scenario (see the module docstring)."""

    scenario: Scenario
    components: dict  # name -> ComponentPlan, in declaration order
    order: list  # Gauss-Seidel order
    n_signals: int
    signal_index: dict  # "comp.var" -> slot in y
    signal_types: dict  # "comp.var" -> Real/Integer/Boolean
    terrain_offset: int  # first terrain slot (k_x, k_y, z_0, mu, z)
    terrain_used: bool
    log_names: list
    log_index: np.ndarray
    aliases: dict  # alias -> slot
    probe: tuple  # (slot or None, slot or None)
    stops: list  # (rule dict, slot)
    watches: list  # (event dict, slot)
    schedule: list  # (entry dict, target) target: ("terrain", key) or (component, ScalarVariable)
    derived: list  # (slot, source slot, gain, offset): y[slot] = gain * y[source] + offset


class _Resolver:
    def __init__(self, scenario: Scenario, infos: dict):
        self.sc, self.infos = scenario, infos
        self.reads: dict[str, list] = {n: [] for n in scenario.components}  # comp -> [var names]

    def err(self, key, msg) -> ScenarioError:
        return self.sc.err(key, msg)

    def variable(self, key: str, comp: str, var: str):
        info = self.infos[comp]
        v = info.variables.get(var)
        if v is None:
            near = closest(var, info.variables, n=5)
            hint = f"; closest: {', '.join(near)}" if near else ""
            outs = [n for n, x in info.variables.items() if x.causality == "output"]
            ins = [n for n, x in info.variables.items() if x.causality == "input"]
            raise self.err(key, f"component '{comp}' ({info.path.name}) has no variable '{var}'{hint}. "
                                f"Its outputs: {', '.join(outs) or 'none'}; inputs: {', '.join(ins) or 'none'}")
        return v

    def readable(self, key: str, name: str):
        comp, var = split_signal(name)
        if comp == "terrain":
            if var not in TERRAIN_OUTPUTS:
                raise self.err(key, f"terrain has no output {var!r}; terrain outputs: {', '.join(TERRAIN_OUTPUTS)}")
            return "terrain", var, "Real"
        if comp not in self.infos:
            near = closest(comp, self.infos)
            raise self.err(key, f"unknown component {comp!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                           + f" Components: {', '.join(self.infos)}")
        v = self.variable(key, comp, var)
        if v.causality not in READABLE:
            raise self.err(key, f"'{name}' has causality {v.causality!r}; expected a readable variable "
                                f"(output, input, local or parameter)")
        if v.type not in NUMERIC:
            raise self.err(key, f"'{name}' is of type {v.type}; the master routes Real, Integer and Boolean")
        if var not in self.reads[comp]:
            self.reads[comp].append(var)
        return comp, var, _vtype(v)


_DIMS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _unit(info: FMUInfo, v):
    """(unit name, BaseUnit or None) of a variable, from its own unit or its declared type."""
    name = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType is not None else None)
    if not name:
        return None, None
    for u in info.md.unitDefinitions:
        if u.name == name:
            return name, u.baseUnit
    return name, None


def unit_conversion(src_info: FMUInfo, sv, dst_info: FMUInfo, dv):
    """``(factor, offset, note)`` converting a value in the source's unit to the destination's, from the
    FMUs' unit definitions (SI value = factor * value + offset); ``(1, 0, None)`` when either unit is
    undeclared. Raises ValueError if both are declared with different dimensions."""
    (sn, sb), (dn, db) = _unit(src_info, sv), _unit(dst_info, dv)
    if sn is None or dn is None or sn == dn:
        return 1.0, 0.0, None
    if sb is None or db is None:
        raise ValueError(f"units differ ('{sn}' -> '{dn}') and one of them has no definition in its FMU")
    if any(getattr(sb, d) != getattr(db, d) for d in _DIMS):
        raise ValueError(f"unit mismatch: '{sn}' and '{dn}' have different dimensions")
    fs, os_ = (sb.factor or 1.0), (sb.offset or 0.0)
    fd, od = (db.factor or 1.0), (db.offset or 0.0)
    # y = (fs x + os - od) / fd
    return fs / fd, (os_ - od) / fd, f"{sn} -> {dn}"


def load_fmu_infos(scenario: Scenario) -> dict:
    infos = {}
    for name, c in scenario.components.items():
        try:
            infos[name] = read_fmu(Path(c["fmu"]))
        except ValueError as exc:
            raise scenario.err(f"components.{name}.fmu", str(exc)) from None
    return infos


def _check_value_type(sc: Scenario, key: str, v, value) -> None:
    t = v.type
    ok = {"Real": isinstance(value, (int, float)) and not isinstance(value, bool),
          "Integer": isinstance(value, int) and not isinstance(value, bool),
          "Enumeration": isinstance(value, int) and not isinstance(value, bool),
          "Boolean": isinstance(value, bool) or value in (0, 1),
          "String": isinstance(value, str)}[t]
    if not ok:
        raise sc.err(key, f"'{v.name}' is of type {t}; got {type(value).__name__} {value!r}")


def build_plan(scenario: Scenario, infos: dict | None = None) -> Plan:
    """Check the scenario against its FMUs and return the routing :class:`Plan`.

    Raises
    ------
    ScenarioError
        Unknown variables (with the closest names), causality or type mismatches, FMUs that cannot be read.
    """
    sc = scenario
    if infos is None:
        infos = load_fmu_infos(sc)
    R = _Resolver(sc, infos)
    comps: dict[str, ComponentPlan] = {}
    for name, c in sc.components.items():
        params = []
        for pname, value in c["parameters"].items():
            key = f"components.{name}.parameters.{pname}"
            v = R.variable(key, name, pname)
            settable = (v.causality in ("parameter", "input")
                        or (v.causality in ("local", "output") and v.initial in ("exact", "approx")
                            and v.variability != "constant"))
            if not settable or v.variability == "constant":
                raise sc.err(key, f"'{pname}' has causality {v.causality!r} and variability {v.variability!r}"
                                  "; expected a parameter, an input or a state with a start value")
            _check_value_type(sc, key, v, value)
            params.append((v, value))
        comps[name] = ComponentPlan(name, infos[name], c["role"], c["decimation"], params)

    # connections
    conns = []
    for c, key in zip(sc.data["connections"], sc.connection_keys):  # key: the file's entry, a group's too
        src = R.readable(f"{key}.from", c["from"])
        scomp, svar, stype = src
        if scomp != "terrain":
            v = infos[scomp].variables[svar]
            if v.causality != "output":
                raise sc.err(f"{key}.from", f"'{c['from']}' has causality {v.causality!r}; expected an output")
        dcomp, dvar = split_signal(c["to"])
        dv = R.variable(f"{key}.to", dcomp, dvar)
        if dv.causality != "input":
            raise sc.err(f"{key}.to", f"'{c['to']}' has causality {dv.causality!r}; expected an input")
        if dv.type not in NUMERIC:
            raise sc.err(f"{key}.to", f"'{c['to']}' is of type {dv.type}; the master routes Real, Integer and "
                                      "Boolean")
        dtype = _vtype(dv)
        if stype != dtype:
            raise sc.err(key, f"type mismatch: '{c['from']}' is {stype} but '{c['to']}' is {dtype}")
        if dtype != "Real" and (c["gain"] != 1.0 or c["offset"] != 0.0):
            raise sc.err(f"{key}.gain", f"gain and offset apply to Real connections; '{c['to']}' is {dtype}")
        gain, offset = c["gain"], c["offset"]
        if scomp != "terrain" and dtype == "Real":
            try:
                f, o, _ = unit_conversion(infos[scomp], infos[scomp].variables[svar], infos[dcomp], dv)
            except ValueError as exc:
                raise sc.err(key, f"'{c['from']}' -> '{c['to']}': {exc}") from None
            # the unit conversion first, then the scenario's gain and offset
            gain, offset = gain * f, gain * o + offset
        conns.append((src, comps[dcomp], dv, gain, offset))

    aliases_raw = sc.data["signals"]
    alias_targets, derived_raw = {}, {}
    for a, t in aliases_raw.items():
        src = R.readable(f"signals.{a}", t["signal"])
        if t["gain"] == 1.0 and t["offset"] == 0.0:
            alias_targets[a] = src
        else:  # a derived signal with a slot of its own
            alias_targets[a] = ("signals", a, "Real")
            derived_raw[a] = (src, t["gain"], t["offset"])

    def signal(key, name):
        if name in alias_targets:
            return alias_targets[name]
        return R.readable(key, name)

    probe = [None, None]
    for j, k in enumerate(("probe_x", "probe_y")):
        if sc.data["terrain"][k] is not None:
            probe[j] = signal(f"terrain.{k}", sc.data["terrain"][k])
    stops = [(r, signal(f"stop[{i}].signal", r["signal"])) for i, r in enumerate(sc.data["stop"])]
    watches = [(e, signal(f"events[{i}].signal", e["signal"])) for i, e in enumerate(sc.data["events"])]

    # logged variables: names or fnmatch patterns over outputs ("*" is every output of every component)
    log_vars: list[tuple] = []
    for pat in sc.data["logging"]["variables"]:
        key = "logging.variables"
        if any(ch in pat for ch in "*?["):
            matched = []
            for cname, info in infos.items():
                for vname, v in info.variables.items():
                    full = f"{cname}.{vname}"
                    # patterns match outputs; other readable variables are logged by their exact name
                    if v.causality == "output" and v.type in NUMERIC and fnmatch.fnmatchcase(full, pat):
                        matched.append(R.readable(key, full))
            if not matched:
                raise sc.err(key, f"pattern {pat!r} matches no variable")
            log_vars.extend(matched)
        else:
            log_vars.append(signal(key, pat))
    for a in alias_targets.values():
        log_vars.append(a)

    log_vars.extend(src for src, _, _ in derived_raw.values())
    # terrain outputs used anywhere?
    terrain_used = any(s[0] == "terrain" for s in
                       [c[0] for c in conns] + list(alias_targets.values()) + [s for _, s in stops]
                       + [s for _, s in watches] + log_vars)
    if terrain_used:
        for k in TERRAIN_OUTPUTS:
            log_vars.append(("terrain", k, "Real"))

    # slots: component outputs in declaration order, then terrain
    signal_index, signal_types = {}, {}
    off = 0
    for name, cp in comps.items():
        cp.y_offset = off
        for vname in R.reads[name]:
            v = infos[name].variables[vname]
            cp.outputs.append(v)
            signal_index[f"{name}.{vname}"] = off
            signal_types[f"{name}.{vname}"] = _vtype(v)
            off += 1
    terrain_offset = off
    for k in TERRAIN_OUTPUTS:
        signal_index[f"terrain.{k}"] = off
        signal_types[f"terrain.{k}"] = "Real"
        off += 1
    for a in derived_raw:
        signal_index[f"signals.{a}"] = off
        signal_types[f"signals.{a}"] = "Real"
        off += 1

    def slot(s):
        return signal_index[f"{s[0]}.{s[1]}"]

    per_target: dict[str, list] = {n: [] for n in comps}
    for src, cp, dv, gain, offset in conns:
        per_target[cp.name].append((dv, slot(src), gain, offset))
    for name, cp in comps.items():
        rows = per_target[name]
        cp.inputs = [r[0] for r in rows]
        cp.src_index = np.array([r[1] for r in rows], dtype=np.intp)
        cp.gain = np.array([r[2] for r in rows], dtype=float)
        cp.offset = np.array([r[3] for r in rows], dtype=float)
        cp.identity = bool(np.all(cp.gain == 1.0) and np.all(cp.offset == 0.0))

    schedule = []
    connected = {f"{cp.name}.{v.name}" for cp in comps.values() for v in cp.inputs}
    for i, s in enumerate(sc.data["schedule"]):
        comp, var = split_signal(s["set"])
        if comp == "terrain":
            schedule.append((s, ("terrain", var)))
            continue
        v = R.variable(f"schedule[{i}].set", comp, var)
        if not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
            raise sc.err(f"schedule[{i}].set", f"'{s['set']}' has causality {v.causality!r} and variability "
                                               f"{v.variability!r}; expected an input or a tunable parameter")
        if s["set"] in connected:
            raise sc.err(f"schedule[{i}].set", f"'{s['set']}' is driven by a connection")
        _check_value_type(sc, f"schedule[{i}].value", v, s["value"])
        schedule.append((s, (comp, v)))

    # unique log columns, first occurrence order
    log_names, seen = [], set()
    for s in log_vars:
        n = f"{s[0]}.{s[1]}"
        if n not in seen:
            seen.add(n)
            log_names.append(n)
    return Plan(
        scenario=sc, components=comps, order=list(sc.settings["order"]), n_signals=off,
        signal_index=signal_index, signal_types=signal_types, terrain_offset=terrain_offset,
        terrain_used=terrain_used, log_names=log_names,
        log_index=np.array([signal_index[n] for n in log_names], dtype=np.intp),
        aliases={a: slot(t) for a, t in alias_targets.items()},
        probe=tuple(slot(p) if p is not None else None for p in probe),
        stops=[(r, slot(s)) for r, s in stops], watches=[(e, slot(s)) for e, s in watches],
        schedule=schedule,
        derived=[(signal_index[f"signals.{a}"], slot(src), g, o) for a, (src, g, o) in derived_raw.items()])
