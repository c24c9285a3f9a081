"""Scenario files: schema, loading, validation, overrides and FMU path resolution.

A scenario is a TOML file (see ``docs/scenarios.md``) with the tables ``[scenario]``, ``[components.<name>]``,
``[[connections]]``, ``[terrain]``, ``[[schedule]]``, ``[[stop]]``, ``[logging]``, ``[signals]``,
``[[events]]`` and ``[metrics]``. :func:`load_scenario` checks everything that can be checked without opening
an FMU (keys, types, ranges, names) and expands each connection group into single connections from the names
in the FMUs' model descriptions; :mod:`cosim.wiring` checks variables, causalities and types against them.
Every error is a :class:`ScenarioError` naming the file, the key and what was expected.
"""
from __future__ import annotations

import copy
import difflib
import fnmatch
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .cli import UserError
from .component import read_fmu

PACKAGE_DIR = Path(__file__).resolve().parent
SCENARIO_DIR = PACKAGE_DIR / "scenarios"
ALGORITHMS = ("gauss-seidel", "jacobi")
EVENT_KINDS = ("impact", "mode", "slip", "status", "step", "contact")
EVENT_TRIGGERS = ("change", "rise", "nonzero", "equals")
TERRAIN_OUTPUTS = ("k_x", "k_y", "z_0", "mu", "z")
#: relative tolerance used for every comparison of communication points and step ratios
TIME_RTOL = 1e-9


class ScenarioError(UserError, ValueError):
    """A scenario file (or an override of it) is malformed; the message names the file and the key."""


def fmu_dirs() -> list[Path]:
    """Folders searched for FMUs given by a relative path: ``$COSIM_FMU_DIR`` (os.pathsep separated), then
    the project's ``fmus/``."""
    dirs = [Path(p) for p in os.environ.get("COSIM_FMU_DIR", "").split(os.pathsep) if p]
    dirs.append(PACKAGE_DIR.parent / "fmus")
    return dirs


def closest(name: str, candidates, n: int = 3) -> list[str]:
    """The ``n`` names in ``candidates`` closest to ``name`` (difflib), best first."""
    return difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.5)


def _did_you_mean(name: str, candidates) -> str:
    near = closest(name, candidates)
    return f"; did you mean {', '.join(repr(c) for c in near)}?" if near else ""


def _choices(name: str, candidates, label: str) -> str:
    """'; did you mean 'x'? <label>: a, b' or '. <label>: a, b'."""
    cands = list(candidates)
    near = _did_you_mean(name, cands)
    listing = f"{label}: {', '.join(cands) or 'none'}"
    return f"{near} {listing}" if near else f". {listing}"


# ---------------------------------------------------------------------------------------------------------
# The schema: one declarative entry per key: (kind, required, default, doc)
# kinds: "str", "float", "pos_float", "nonneg_float", "int", "nonneg_int", "bool", "str_list", "range",
# "signal" (a "component.variable" string), "choice:<a>|<b>", "value" (number, bool or string)
# ---------------------------------------------------------------------------------------------------------
REQUIRED = object()

SCHEMA_SCENARIO = {
    "name": ("str", False, None, "scenario name (default: the file name without .toml)"),
    "description": ("str", False, "", "one line shown by `cosim list`"),
    "robot": ("str", False, "", "robot the scenario is about (rabbit, cassie, digit, alip)"),
    "start_time": ("nonneg_float", False, 0.0, "start time (s)"),
    "stop_time": ("pos_float", True, REQUIRED, "stop time (s)"),
    "step": ("pos_float", True, REQUIRED, "base communication step (s); component steps are multiples of it"),
    "algorithm": ("choice:gauss-seidel|jacobi", False, "gauss-seidel", "coupling algorithm"),
    "order": ("str_list", False, None, "Gauss-Seidel order of the components (default: as declared)"),
    "init_iterations": ("nonneg_int", False, None,
                        "passes of output->input propagation in initialisation mode (default: number of "
                        "components)"),
}
SCHEMA_COMPONENT = {
    "fmu": ("str", True, REQUIRED, "path of the FMU (relative: to the scenario file, the working folder, "
                                   "then the FMU folders)"),
    "role": ("str", False, None, "role the component plays, for --controller ROLE=FMU (default: its name)"),
    "step": ("pos_float", False, None, "communication step of this component (s), an integer multiple of "
                                       "scenario.step (default: scenario.step)"),
    "parameters": ("table", False, {}, "start values of parameters, inputs and states, by variable name"),
    "terrain_parameters": ("bool", False, False, "a plant FMU whose terrain is [terrain]: its parameters "
                                                 "terrain_kind = 3, n_patches and patch_<i>_* are set from "
                                                 "[terrain].patches"),
    "description": ("str", False, "", "free text"),
}
SCHEMA_CONNECTION = {
    "from": ("signal", True, REQUIRED, "source 'component.output' (or 'terrain.k_x|k_y|z_0|mu|z')"),
    "to": ("signal", True, REQUIRED, "destination 'component.input'"),
    "gain": ("float", False, 1.0, "the input receives gain * output + offset (Real only)"),
    "offset": ("float", False, 0.0, "see gain (Real only)"),
}
SCHEMA_CONNECTION_GROUP = {
    "from": ("str", True, REQUIRED, "source component name (or 'terrain'): the entry is a connection group"),
    "to": ("str", True, REQUIRED, "destination component name"),
    "match": ("str", False, "*", "fnmatch pattern selecting the source's outputs by name (default: all)"),
    "rename": ("table", False, {}, "source output = 'destination input', for the names that differ"),
    "gain": ("float", False, 1.0, "gain of every connection of the group (Real only)"),
    "offset": ("float", False, 0.0, "offset of every connection of the group (Real only)"),
}
SCHEMA_TERRAIN = {
    "probe_x": ("signal", False, None, "signal giving the x where terrain.* outputs are evaluated"),
    "probe_y": ("signal", False, None, "signal giving the y where terrain.* outputs are evaluated"),
    "patches": ("array", False, None, "piecewise-planar patches z = k_x x + k_y y + z_0"),
}
SCHEMA_PATCH = {
    "k_x": ("float", False, None, "slope dz/dx (tan of the angle)"),
    "k_y": ("float", False, None, "slope dz/dy (tan of the angle)"),
    "angle_x_deg": ("float", False, None, "slope angle about y (deg); k_x = tan(angle)"),
    "angle_y_deg": ("float", False, None, "lateral slope angle (deg); k_y = tan(angle)"),
    "z_0": ("float", False, 0.0, "height at x = y = 0 (m)"),
    "mu": ("pos_float", False, 1.0, "friction coefficient"),
    "x": ("range", False, [-math.inf, math.inf], "[x_min, x_max] bounds of the patch (m)"),
    "y": ("range", False, [-math.inf, math.inf], "[y_min, y_max] bounds of the patch (m)"),
}
SCHEMA_SCHEDULE = {
    "time": ("nonneg_float", True, REQUIRED, "when the value is set (s)"),
    "set": ("str", True, REQUIRED, "'component.variable', 'terrain.mu' or 'terrain.patches.N.<key>'"),
    "value": ("value", True, REQUIRED, "the value set"),
    "duration": ("pos_float", False, None, "restore the previous value after this long (s), e.g. a push"),
    "note": ("str", False, "", "free text written to the event log"),
}
SCHEMA_STOP = {
    "signal": ("signal", True, REQUIRED, "'component.output' or a [signals] alias"),
    "below": ("float", False, None, "stop when the signal drops below this value"),
    "above": ("float", False, None, "stop when the signal rises above this value"),
    "after": ("nonneg_float", False, 0.0, "ignore the rule before this time (s)"),
    "fall": ("bool", False, True, "the rule detects a fall (metrics fell / fell_time)"),
    "reason": ("str", False, None, "text for the event log and metrics (default: generated)"),
}
SCHEMA_LOGGING = {
    "interval": ("pos_float", False, None, "logging interval (s), a multiple of scenario.step (default: the "
                                           "multiple of scenario.step closest to 0.01 s)"),
    "variables": ("str_list", False, ["*"], "'component.variable' names or fnmatch patterns ('plant.*'); "
                                           "'*' is every output"),
    "flush_interval": ("pos_float", False, 1.0, "wall-clock seconds between flushes of the CSV"),
}
SCHEMA_EVENT = {
    "signal": ("signal", True, REQUIRED, "watched 'component.output' or alias"),
    "kind": ("choice:" + "|".join(EVENT_KINDS), True, REQUIRED, "event kind, used by the metrics"),
    "on": ("choice:" + "|".join(EVENT_TRIGGERS), False, "change", "when to log: any change, an increase, "
                                                                  "a change to a non-zero value, or a change "
                                                                  "to 'value'"),
    "value": ("float", False, None, "the value of on = 'equals' (e.g. a contact mode code)"),
}
SCHEMA_METRICS = {
    "settle_time": ("nonneg_float", False, 0.0, "time excluded from the velocity tracking error (s)"),
}
SCHEMA_DERIVED = {
    "signal": ("signal", True, REQUIRED, "'component.variable' the alias reads"),
    "gain": ("float", False, 1.0, "the alias is gain * signal + offset"),
    "offset": ("float", False, 0.0, "see gain"),
}
TOP_LEVEL = ("scenario", "components", "connections", "terrain", "schedule", "stop", "logging", "signals",
             "events", "metrics")


@dataclass
class Patch:
    k_x: float
    k_y: float
    z_0: float
    mu: float
    x: tuple[float, float]
    y: tuple[float, float]

    def contains(self, x: float, y: float) -> bool:
        return self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]

    def height(self, x: float, y: float) -> float:
        return self.k_x * x + self.k_y * y + self.z_0


@dataclass
class Scenario:
    """A loaded, schema-checked scenario.

    ``data`` is the resolved document (defaults filled in, FMU paths absolute); ``source`` the file it came
    from; ``overrides`` the ``--set`` and ``--controller`` changes applied to it, in order.
    """

    data: dict
    source: Path
    overrides: list[str] = field(default_factory=list)
    raw: dict = field(default_factory=dict, repr=False)  #: the document before validation (for re-loading)
    #: per entry of ``data["connections"]``: the key of the file's entry it came from (a group gives several)
    connection_keys: list[str] = field(default_factory=list, repr=False)

    @property
    def name(self) -> str:
        return self.data["scenario"]["name"]

    @property
    def settings(self) -> dict:
        return self.data["scenario"]

    @property
    def components(self) -> dict:
        return self.data["components"]

    def patches(self) -> list[Patch]:
        return [Patch(**p) for p in self.data["terrain"]["patches"]]

    def err(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: key '{key}': {message}")


# ---------------------------------------------------------------------------------------------------------
def _type_name(v) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(v), type(v).__name__)


# Value kinds of the schemas that are a plain type check: kind -> (Python type, what the error says is expected)
_PLAIN_KINDS = {
    "str": (str, "a string"),
    "bool": (bool, "true or false"),
    "signal": (str, "a string 'component.variable'"),
    "table": (dict, "a table"),
    "array": (list, "an array of tables"),
}


class _Checker:
    def __init__(self, source: Path):
        self.source = source

    def fail(self, key: str, message: str):
        raise ScenarioError(f"{self.source}: key '{key}': {message}")

    def value(self, key: str, kind: str, v):
        if kind in _PLAIN_KINDS:                       # a type check only
            python_type, expected = _PLAIN_KINDS[kind]
            if not isinstance(v, python_type):
                self.fail(key, f"expected {expected}, got {_type_name(v)} {v!r}")
            return v

        def num():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.fail(key, f"expected a number, got {_type_name(v)} {v!r}")
            if not math.isfinite(v):
                self.fail(key, f"expected a finite number, got {v!r}")
            return float(v)

        if kind == "float":
            return num()
        if kind == "pos_float":
            x = num()
            if not x > 0:
                self.fail(key, f"expected a positive number, got {v!r}")
            return x
        if kind == "nonneg_float":
            x = num()
            if x < 0:
                self.fail(key, f"expected a non-negative number, got {v!r}")
            return x
        if kind in ("int", "nonneg_int"):
            if isinstance(v, bool) or not isinstance(v, int):
                self.fail(key, f"expected an integer, got {_type_name(v)} {v!r}")
            if kind == "nonneg_int" and v < 0:
                self.fail(key, f"expected a non-negative integer, got {v!r}")
            return v
        if kind == "str_list":
            if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
                self.fail(key, f"expected an array of strings, got {v!r}")
            return list(v)
        if kind == "range":
            if (not isinstance(v, list) or len(v) != 2
                    or any(isinstance(s, bool) or not isinstance(s, (int, float)) for s in v)):
                self.fail(key, f"expected [min, max] (two numbers), got {v!r}")
            if not v[0] < v[1]:
                self.fail(key, f"expected [min, max] with min < max, got {v!r}")
            return [float(v[0]), float(v[1])]
        if kind.startswith("choice:"):
            choices = kind.split(":", 1)[1].split("|")
            if v not in choices:
                self.fail(key, f"expected one of {', '.join(repr(c) for c in choices)}, got {v!r}"
                               f"{_did_you_mean(str(v), choices)}")
            return v
        if kind == "value":
            if isinstance(v, float) and not math.isfinite(v):
                self.fail(key, f"expected a finite value, got {v!r}")
            if not isinstance(v, (bool, int, float, str)):
                self.fail(key, f"expected a number, boolean or string, got {_type_name(v)} {v!r}")
            return v
        raise AssertionError(kind)

    def table(self, key: str, t, schema: dict) -> dict:
        if not isinstance(t, dict):
            self.fail(key, f"expected a table with keys {', '.join(schema)}, got {_type_name(t)} {t!r}")
        for k in t:
            if k not in schema:
                self.fail(f"{key}.{k}" if key else k,
                          f"unknown key{_choices(k, schema, 'Valid keys here')}")
        out = {}
        for k, (kind, required, default, doc) in schema.items():
            full = f"{key}.{k}" if key else k
            if k in t:
                out[k] = self.value(full, kind, t[k])
            elif required:
                self.fail(full, f"missing; expected {doc}")
            else:
                out[k] = copy.deepcopy(default)
        return out

    def array_of_tables(self, key: str, a, schema: dict) -> list[dict]:
        if a is None:
            return []
        if not isinstance(a, list):
            self.fail(key, f"expected an array of tables ([[{key}]]), got {_type_name(a)} {a!r}")
        return [self.table(f"{key}[{i}]", t, schema) for i, t in enumerate(a)]


def split_signal(name: str) -> tuple[str, str]:
    """``'plant.com_z'`` -> ``('plant', 'com_z')``; the variable part may contain dots (FMI names)."""
    comp, _, var = name.partition(".")
    return comp, var


def _check_signal_syntax(chk: _Checker, key: str, name: str, aliases: dict | None = None) -> None:
    if aliases is not None and name in aliases:
        return
    comp, var = split_signal(name)
    if not comp or not var:
        extra = f" or one of the [signals] aliases {sorted(aliases)}" if aliases else ""
        chk.fail(key, f"expected 'component.variable'{extra}, got {name!r}")


def is_connection_group(entry) -> bool:
    """A ``[[connections]]`` entry whose ``from`` is a bare component name (no ``.variable``) is a group."""
    return isinstance(entry, dict) and isinstance(entry.get("from"), str) and "." not in entry["from"]


PLANT_MAX_PATCHES = 8      # n_patches of the plant FMUs (fmus/plant_common/plant_fmu.py MAX_PATCHES)
PLANT_UNBOUNDED = 1e300    # their "no bound" (an infinite [terrain] range becomes this)


def _set_plant_terrain(chk, name: str, c: dict, patches: list) -> None:
    """The plant FMU parameters of ``[terrain].patches`` (terrain_kind 3), added to component ``name``."""
    taken = [k for k in c["parameters"] if k in ("terrain_kind", "n_patches") or k.startswith("patch_")]
    if taken:
        chk.fail(f"components.{name}.parameters.{taken[0]}", "is set from [terrain] because the component has "
                                                             "terrain_parameters = true; remove one of them")
    if len(patches) > PLANT_MAX_PATCHES:
        chk.fail("terrain.patches", f"a plant with terrain_parameters takes at most {PLANT_MAX_PATCHES} patches, "
                                    f"got {len(patches)}")

    def bound(v):
        return max(-PLANT_UNBOUNDED, min(PLANT_UNBOUNDED, float(v)))

    c["parameters"]["terrain_kind"] = 3
    c["parameters"]["n_patches"] = len(patches)
    for i, p in enumerate(patches):
        c["parameters"].update({f"patch_{i}_x_min": bound(p["x"][0]), f"patch_{i}_x_max": bound(p["x"][1]),
                                f"patch_{i}_z_0": p["z_0"], f"patch_{i}_k_x": p["k_x"], f"patch_{i}_mu": p["mu"]})
        # the lateral keys only where used: a planar plant (RABBIT) has none, and an unknown one is an error there
        if math.isfinite(p["y"][0]) or math.isfinite(p["y"][1]):
            c["parameters"].update({f"patch_{i}_y_min": bound(p["y"][0]), f"patch_{i}_y_max": bound(p["y"][1])})
        if p["k_y"] != 0.0:
            c["parameters"][f"patch_{i}_k_y"] = p["k_y"]


def _connection_entries(chk: _Checker, entries, names: list[str]) -> list[dict]:
    """Check the ``[[connections]]`` entries, single connections and groups, against the component names."""
    if entries is None:
        return []
    if not isinstance(entries, list):
        chk.fail("connections", f"expected an array of tables ([[connections]]), got {_type_name(entries)} "
                                f"{entries!r}")
    out = []
    for i, entry in enumerate(entries):
        key = f"connections[{i}]"
        if is_connection_group(entry):
            g = chk.table(key, entry, SCHEMA_CONNECTION_GROUP)
            if g["from"] not in names and g["from"] != "terrain":
                chk.fail(f"{key}.from", f"unknown component {g['from']!r}"
                                        f"{_choices(g['from'], names + ['terrain'], 'Sources')}")
            if "." in g["to"]:
                chk.fail(f"{key}.to", f"expected a component name (a group connects 'from' = {g['from']!r} to a "
                                      f"component over matching names), got {g['to']!r}")
            if g["to"] == "terrain":
                chk.fail(f"{key}.to", "the terrain is a source; it has no inputs")
            if g["to"] not in names:
                chk.fail(f"{key}.to", f"unknown component {g['to']!r}{_choices(g['to'], names, 'Components')}")
            for src, dst in g["rename"].items():
                chk.value(f"{key}.rename.{src}", "str", dst)
            out.append(g)
            continue
        for k in ("match", "rename"):
            if isinstance(entry, dict) and k in entry:
                chk.fail(f"{key}.{k}", f"'{k}' belongs to a connection group, whose 'from' and 'to' are component "
                                       f"names; this entry connects the single variable {entry.get('from')!r}")
        c = chk.table(key, entry, SCHEMA_CONNECTION)
        for end in ("from", "to"):
            _check_signal_syntax(chk, f"{key}.{end}", c[end])
            comp, var = split_signal(c[end])
            if comp == "terrain":
                if end == "to":
                    chk.fail(f"{key}.to", "the terrain is a source; it has no inputs")
                if var not in TERRAIN_OUTPUTS:
                    chk.fail(f"{key}.from", f"terrain has no output {var!r}"
                                            f"{_choices(var, TERRAIN_OUTPUTS, 'Terrain outputs')}")
            elif comp not in names:
                chk.fail(f"{key}.{end}", f"unknown component {comp!r}{_choices(comp, names, 'Components')}")
        out.append(c)
    return out


def validate(raw: dict, source: Path) -> dict:
    """Check ``raw`` (a parsed TOML document) against the schema; return the resolved document."""
    chk = _Checker(source)
    for k in raw:
        if k not in TOP_LEVEL:
            chk.fail(k, f"unknown top-level table{_choices(k, TOP_LEVEL, 'Valid tables')}")
    if "scenario" not in raw:
        chk.fail("scenario", "missing; expected a [scenario] table with at least stop_time and step")
    doc: dict = {"scenario": chk.table("scenario", raw["scenario"], SCHEMA_SCENARIO)}
    sc = doc["scenario"]
    if sc["name"] is None:
        sc["name"] = source.stem
    if sc["stop_time"] <= sc["start_time"]:
        chk.fail("scenario.stop_time", f"expected a time after scenario.start_time = {sc['start_time']}, "
                                       f"got {sc['stop_time']}")
    base = sc["step"]
    if sc["step"] > sc["stop_time"] - sc["start_time"]:
        chk.fail("scenario.step", f"expected a step no longer than the run ({sc['stop_time']} s), got {base}")

    comps = raw.get("components")
    if not isinstance(comps, dict) or not comps:
        chk.fail("components", "missing or empty; expected at least one [components.<name>] table with fmu")
    doc["components"] = {}
    for name, t in comps.items():
        if name == "terrain" or not name.isidentifier():
            chk.fail(f"components.{name}", "expected a component name that is an identifier and not "
                                           "'terrain' (which is the built-in terrain source)")
        c = chk.table(f"components.{name}", t, SCHEMA_COMPONENT)
        if c["role"] is None:
            c["role"] = name
        if c["step"] is None:
            c["step"] = base
        ratio = c["step"] / base
        if abs(ratio - round(ratio)) > TIME_RTOL * ratio or round(ratio) < 1:
            chk.fail(f"components.{name}.step", f"expected an integer multiple of scenario.step = {base}, "
                                                f"got {c['step']} ({ratio:g} times)")
        c["decimation"] = int(round(ratio))
        for pk, pv in c["parameters"].items():
            chk.value(f"components.{name}.parameters.{pk}", "value", pv)
        doc["components"][name] = c
    roles = [c["role"] for c in doc["components"].values()]
    for r in roles:
        if roles.count(r) > 1:
            chk.fail("components", f"role {r!r} is played by more than one component; roles must be unique "
                                   "so that --controller ROLE=FMU is unambiguous")

    names = list(doc["components"])
    if sc["order"] is None:
        sc["order"] = names
    else:
        for n in sc["order"]:
            if n not in names:
                chk.fail("scenario.order", f"unknown component {n!r}{_choices(n, names, 'Components')}")
        if sorted(sc["order"]) != sorted(names):
            missing = [n for n in names if n not in sc["order"]]
            dup = sorted({n for n in sc["order"] if sc["order"].count(n) > 1})
            chk.fail("scenario.order", f"expected every component exactly once; missing {missing}, "
                                       f"repeated {dup}")
    if sc["init_iterations"] is None:
        sc["init_iterations"] = len(names)

    aliases = raw.get("signals", {})
    if not isinstance(aliases, dict):
        chk.fail("signals", f"expected a table alias = 'component.variable', got {_type_name(aliases)}")
    doc["signals"] = {}
    for a, target in aliases.items():
        if not a.isidentifier():
            chk.fail(f"signals.{a}", "expected an alias name that is an identifier")
        if isinstance(target, dict):
            t = chk.table(f"signals.{a}", target, SCHEMA_DERIVED)
        else:
            t = {"signal": chk.value(f"signals.{a}", "signal", target), "gain": 1.0, "offset": 0.0}
        _check_signal_syntax(chk, f"signals.{a}", t["signal"])
        doc["signals"][a] = t

    doc["connections"] = _connection_entries(chk, raw.get("connections"), names)

    terrain = raw.get("terrain", {})
    t = chk.table("terrain", terrain, SCHEMA_TERRAIN)
    patches = chk.array_of_tables("terrain.patches", t["patches"], SCHEMA_PATCH)
    if not patches:
        patches = [chk.table("terrain.patches[0]", {}, SCHEMA_PATCH)]
    for i, p in enumerate(patches):
        for axis in ("x", "y"):
            if p[f"k_{axis}"] is not None and p[f"angle_{axis}_deg"] is not None:
                chk.fail(f"terrain.patches[{i}].k_{axis}", f"give either k_{axis} or angle_{axis}_deg, not both")
            if p[f"angle_{axis}_deg"] is not None:
                if not abs(p[f"angle_{axis}_deg"]) < 80.0:
                    chk.fail(f"terrain.patches[{i}].angle_{axis}_deg",
                             f"expected an angle within (-80, 80) deg, got {p[f'angle_{axis}_deg']}")
                p[f"k_{axis}"] = math.tan(math.radians(p[f"angle_{axis}_deg"]))
            elif p[f"k_{axis}"] is None:
                p[f"k_{axis}"] = 0.0
            del p[f"angle_{axis}_deg"]
    t["patches"] = patches
    for k in ("probe_x", "probe_y"):
        if t[k] is not None:
            _check_signal_syntax(chk, f"terrain.{k}", t[k], doc["signals"])
    doc["terrain"] = t
    for name, c in doc["components"].items():
        if c["terrain_parameters"]:
            _set_plant_terrain(chk, name, c, patches)

    doc["schedule"] = chk.array_of_tables("schedule", raw.get("schedule"), SCHEMA_SCHEDULE)
    for i, s in enumerate(doc["schedule"]):
        comp, var = split_signal(s["set"])
        if comp == "terrain" and var.startswith("patches") and any(
                c["terrain_parameters"] for c in doc["components"].values()):
            chk.fail(f"schedule[{i}].set", f"{s['set']!r} cannot change a plant whose terrain_parameters come "
                                           "from [terrain] (its terrain is fixed at initialisation); use the "
                                           "plant's friction_change_time / friction_change_mu parameters")
        if comp == "terrain":
            if var == "mu":
                pass
            elif var.startswith("patches."):
                parts = var.split(".")
                if (len(parts) != 3 or not parts[1].isdigit() or int(parts[1]) >= len(patches)
                        or parts[2] not in ("mu", "k_x", "k_y", "z_0")):
                    chk.fail(f"schedule[{i}].set", f"expected 'terrain.patches.N.mu|k_x|k_y|z_0' with N < "
                                                   f"{len(patches)}, got {s['set']!r}")
            else:
                chk.fail(f"schedule[{i}].set", f"expected 'terrain.mu' or 'terrain.patches.N.<key>', got "
                                               f"{s['set']!r}")
        else:
            _check_signal_syntax(chk, f"schedule[{i}].set", s["set"])
            if comp not in names:
                chk.fail(f"schedule[{i}].set", f"unknown component {comp!r}{_choices(comp, names, 'Components')}")
        # an entry after stop_time is not an error: a run shortened by --set stop_time simply never reaches it

    doc["stop"] = chk.array_of_tables("stop", raw.get("stop"), SCHEMA_STOP)
    for i, r in enumerate(doc["stop"]):
        _check_signal_syntax(chk, f"stop[{i}].signal", r["signal"], doc["signals"])
        if r["below"] is None and r["above"] is None:
            chk.fail(f"stop[{i}]", "expected 'below' or 'above' (or both)")
        if r["reason"] is None:
            cond = " or ".join(x for x in (f"< {r['below']}" if r["below"] is not None else "",
                                            f"> {r['above']}" if r["above"] is not None else "") if x)
            r["reason"] = f"{r['signal']} {cond}"

    lg = chk.table("logging", raw.get("logging", {}), SCHEMA_LOGGING)
    if lg["interval"] is None:
        lg["interval"] = base * max(1, round(0.01 / base))
    ratio = lg["interval"] / base
    if abs(ratio - round(ratio)) > TIME_RTOL * ratio or round(ratio) < 1:
        chk.fail("logging.interval", f"expected an integer multiple of scenario.step = {base}, got "
                                     f"{lg['interval']}")
    lg["decimation"] = int(round(ratio))
    doc["logging"] = lg

    doc["events"] = chk.array_of_tables("events", raw.get("events"), SCHEMA_EVENT)
    for i, e in enumerate(doc["events"]):
        _check_signal_syntax(chk, f"events[{i}].signal", e["signal"], doc["signals"])
        if (e["on"] == "equals") != (e["value"] is not None):
            chk.fail(f"events[{i}].value", "expected 'value' exactly when on = 'equals'")
    doc["metrics"] = chk.table("metrics", raw.get("metrics", {}), SCHEMA_METRICS)
    return doc


# ---------------------------------------------------------------------------------------------------------
# Connection groups: expanded into single connections from the FMUs' variable names
def _variables_by_causality(chk: _Checker, components: dict, name: str, causality: str) -> list[str]:
    try:
        info = read_fmu(Path(components[name]["fmu"]))
    except ValueError as exc:
        chk.fail(f"components.{name}.fmu", str(exc))
    return [n for n, v in info.variables.items() if v.causality == causality]


def _group_pairs(chk: _Checker, key: str, group: dict, components: dict) -> list[tuple[str, str]]:
    """The (source output, destination input) name pairs one group connects, in the source's variable order."""
    src, dst, pattern = group["from"], group["to"], group["match"]
    outputs = (list(TERRAIN_OUTPUTS) if src == "terrain"
               else _variables_by_causality(chk, components, src, "output"))
    inputs = _variables_by_causality(chk, components, dst, "input")
    selected = [o for o in outputs if fnmatch.fnmatchcase(o, pattern)]
    for o, i in group["rename"].items():
        if o not in selected:
            chk.fail(f"{key}.rename.{o}", f"'{src}' has no output {o!r} matching {pattern!r}"
                                         f"{_choices(o, selected, f'Its outputs matching {pattern!r}')}")
        if i not in inputs:
            chk.fail(f"{key}.rename.{o}", f"'{dst}' has no input {i!r}{_choices(i, inputs, 'Its inputs')}")
    pairs, driven_by = [], {}
    for o in selected:
        i = group["rename"].get(o, o)
        if i not in inputs:
            continue
        if i in driven_by:
            chk.fail(key, f"ambiguous group: outputs '{src}.{driven_by[i]}' and '{src}.{o}' both match the input "
                          f"'{dst}.{i}'; narrow 'match' or change 'rename'")
        driven_by[i] = o
        pairs.append((o, i))
    if not pairs:
        chk.fail(key, f"the group {src} -> {dst} matches nothing: no output of '{src}' matching {pattern!r} "
                      f"has an input of the same name (or its 'rename') in '{dst}'. Outputs matching: "
                      f"{', '.join(selected) or 'none'}; inputs of '{dst}': {', '.join(inputs) or 'none'}")
    return pairs


def expand_connections(doc: dict, source: Path) -> tuple[list[dict], list[str]]:
    """The document's connections with every group replaced by its single connections, and for each the key of
    the entry it came from (``connections[i]``), for error messages. FMU paths must be resolved."""
    chk = _Checker(source)
    connections, keys = [], []
    for i, entry in enumerate(doc["connections"]):
        key = f"connections[{i}]"
        if not is_connection_group(entry):
            connections.append(entry)
            keys.append(key)
            continue
        for o, inp in _group_pairs(chk, key, entry, doc["components"]):
            connections.append({"from": f"{entry['from']}.{o}", "to": f"{entry['to']}.{inp}",
                                "gain": entry["gain"], "offset": entry["offset"]})
            keys.append(key)
    return connections, keys


def _check_driven_inputs(doc: dict, keys: list[str], source: Path) -> None:
    """Each input takes one connection, and a scheduled input is not driven by one."""
    chk = _Checker(source)
    driven: dict[str, str] = {}
    for c, key in zip(doc["connections"], keys):
        if c["to"] in driven:
            chk.fail(f"{key}.to", f"input {c['to']!r} is already driven by {driven[c['to']]}; an input takes one "
                                  "connection")
        driven[c["to"]] = key
    for i, s in enumerate(doc["schedule"]):
        if s["set"] in driven:
            chk.fail(f"schedule[{i}].set", f"input {s['set']!r} is driven by {driven[s['set']]}; a scheduled "
                                           "value would be overwritten every step")


# ---------------------------------------------------------------------------------------------------------
def find_scenario(name_or_path: str | os.PathLike) -> Path:
    """A scenario file: a path, or the name of a bundled scenario (``cosim list``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p.resolve()
    if p.suffix != ".toml" and (SCENARIO_DIR / f"{p.name}.toml").is_file() and len(p.parts) == 1:
        return SCENARIO_DIR / f"{p.name}.toml"
    bundled = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
    raise ScenarioError(f"{name_or_path}: no such scenario file and no bundled scenario of that name"
                        f"{_choices(p.stem, bundled, 'Bundled scenarios')}")


def resolve_fmu(path: str, base_dir: Path | None, key: str, source: Path | str) -> Path:
    """Absolute path of an FMU: as given if absolute, else relative to ``base_dir`` (the scenario's folder),
    the working folder, then each of :func:`fmu_dirs`."""
    p = Path(path).expanduser()
    tried = []
    if p.is_absolute():
        tried.append(p)
    else:
        if base_dir is not None:
            tried.append(base_dir / p)
        tried.append(Path.cwd() / p)
        tried.extend(d / p for d in fmu_dirs())
    for q in tried:
        if q.is_file():
            return q.resolve()
    if not p.suffix == ".fmu":
        raise ScenarioError(f"{source}: key '{key}': expected the path of an .fmu file, got {path!r}")
    raise ScenarioError(f"{source}: key '{key}': FMU {path!r} not found; looked in "
                        f"{', '.join(str(q.parent) for q in tried)}. Build the project's FMUs with "
                        "`cosim fmus build`.")


def parse_value(text: str):
    """A ``--set`` value: TOML syntax (``0.6``, ``true``, ``[1, 2]``, ``"x"``), else the raw string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _set_path(doc: dict, key: str, value, source: Path) -> None:
    parts = key.split(".")
    if parts[0] not in TOP_LEVEL:
        comps = doc.get("components", {})
        if parts[0] in comps and len(parts) >= 2:
            # shorthand: COMPONENT.VARIABLE=value sets a start value / parameter
            parts = ["components", parts[0], "parameters", ".".join(parts[1:])]
        elif parts[0] in SCHEMA_SCENARIO and len(parts) == 1:
            parts = ["scenario", parts[0]]
        else:
            raise ScenarioError(
                f"{source}: --set {key}: expected a key path into the scenario ('scenario.stop_time', "
                f"'components.NAME.parameters.VAR', 'terrain.patches.0.mu'), a shorthand 'COMPONENT.VARIABLE' "
                f"or a [scenario] key; components are {', '.join(comps) or 'none'}")
    node = doc
    for i, part in enumerate(parts[:-1]):
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"{source}: --set {key}: '{where}' expected an index below {len(node)}")
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node:
                if parts[0] == "components" and i == 2 and part == "parameters":
                    node[part] = {}
                elif parts[0] in ("terrain",) and part == "patches" and i == 1:
                    node[part] = [{}]
                elif i == 0 and part in ("terrain", "logging", "metrics", "signals"):
                    node[part] = {}
                else:
                    raise ScenarioError(f"{source}: --set {key}: no key '{where}' in the scenario"
                                        f"{_did_you_mean(part, node)}")
            node = node[part]
        else:
            raise ScenarioError(f"{source}: --set {key}: '{where}' is a value, not a table")
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ScenarioError(f"{source}: --set {key}: expected an index below {len(node)}")
        node[int(last)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ScenarioError(f"{source}: --set {key}: cannot set a key inside a value")


def load_scenario(scenario, sets=(), controllers=()) -> Scenario:
    """Load and check a scenario.

    Parameters
    ----------
    scenario : str, os.PathLike, Scenario or dict
        A TOML file, the name of a bundled scenario, an already loaded :class:`Scenario` (overrides are
        applied to a copy) or a raw document (its FMU paths relative to the working folder).
    sets : sequence of str or (str, value)
        ``"key=value"`` overrides (``--set``); values in TOML syntax. Applied before validation.
    controllers : sequence of str or (str, str)
        ``"ROLE=FMU"`` swaps (``--controller``): the component playing ROLE runs FMU instead.

    Returns
    -------
    Scenario
        With FMU paths resolved to absolute paths and defaults filled in.

    Raises
    ------
    ScenarioError
        Naming the file and the key, with what was expected.
    """
    overrides: list[str] = []
    if isinstance(scenario, Scenario):
        raw, source, overrides = copy.deepcopy(scenario.raw), scenario.source, list(scenario.overrides)
        base_dir = source.parent if source.is_file() else None
    elif isinstance(scenario, dict):
        raw, source, base_dir = copy.deepcopy(scenario), Path("<scenario>"), None
    else:
        source = find_scenario(scenario)
        try:
            with open(source, "rb") as fh:
                raw = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{source}: not valid TOML (not UTF-8 text): {exc}") from None
        base_dir = source.parent
    for s in sets:
        key, value = _split_override(s, "--set", "key=value", source)
        _set_path(raw, key, parse_value(value) if isinstance(s, str) else value, source)
        overrides.append(f"set {key}={value!r}" if not isinstance(s, str) else f"set {s}")
    swaps = []
    for s in controllers:
        role, fmu = _split_override(s, "--controller", "ROLE=FMU", source)
        swaps.append((role, str(fmu)))
    doc = validate(raw, source)
    for name, c in doc["components"].items():
        # a relative fmu given in the file is relative to the file; a resolved one stays absolute
        c["fmu"] = str(resolve_fmu(c["fmu"], base_dir, f"components.{name}.fmu", source))
    roles = {c["role"]: n for n, c in doc["components"].items()}
    for role, fmu in swaps:
        if role not in roles:
            raise ScenarioError(f"{source}: --controller {role}={fmu}: no component plays role {role!r}"
                                f"{_choices(role, sorted(roles), 'Roles')}")
        c = doc["components"][roles[role]]
        c["fmu"] = str(resolve_fmu(fmu, None, f"--controller {role}", source))
        raw["components"][roles[role]]["fmu"] = c["fmu"]  # so that re-loading keeps the swap
        overrides.append(f"controller {role}={c['fmu']}")
    doc["connections"], keys = expand_connections(doc, source)
    _check_driven_inputs(doc, keys, source)
    return Scenario(doc, source, overrides, raw, keys)


def _split_override(s, flag: str, form: str, source) -> tuple[str, object]:
    if isinstance(s, tuple):
        return s
    key, eq, value = str(s).partition("=")
    if not eq or not key.strip():
        raise ScenarioError(f"{source}: {flag} {s!r}: expected {form}")
    return key.strip(), value.strip()


def bundled_scenarios() -> list[Path]:
    """The bundled scenario files, by name."""
    return sorted(SCENARIO_DIR.glob("*.toml"))
