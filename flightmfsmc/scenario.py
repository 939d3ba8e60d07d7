"""Scenario files: TOML in, a ready-to-run set of objects out.

Owns the scenario schema (``[meta]``, ``[run]``, ``[plant]``, ``[actuator]``,
``[channels.<name>]``, ``[controller]``, and the degradations ``[sensors.<signal>]``,
``[[faults]]``, ``[turbulence]``), ``extends`` (with ``replace = true``
to swap a whole table), ``--set`` overrides, resolution of
paths relative to the scenario file, and the construction of plant,
actuators, references and controller through the registries (a shipped type,
or ``"package.module:Class"`` from outside the package), each built plant and
controller checked against :mod:`~flightmfsmc.protocols`.  Every problem
raises :class:`~flightmfsmc.errors.ScenarioError` naming the file, the key and
what was expected.  It must not run simulations or write files.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import commands, coordination, faults, sensors, turbulence
from .actuators import Actuator
from .controllers import controller_entry
from .errors import ScenarioError
from .textfiles import read_toml_file
from .plants import plant_entry
from .protocols import ConformanceError, check_controller, check_plant
from .resources import resource_dir
from .schema import Field, ListOf, MapOf, validate
from .simulation import CHUNK_STEPS, Channel, Instrumentation

__all__ = ["META_SCHEMA", "RUN_SCHEMA", "ACTUATOR_SCHEMA", "COMMAND_SCHEMA", "CHANNEL_SCHEMA", "TOP_KEYS",
           "PATH_KEYS", "REPLACE_KEY", "MAX_STEPS", "BYTES_PER_VALUE_MEMORY", "Setup", "Context", "parse_override",
           "apply_overrides", "read_toml", "absolute_paths", "read_scenario", "resolve", "check_log_fits", "load",
           "build_reference", "build"]

META_SCHEMA = {k: Field("str", "", doc=d) for k, d in {
    "title": "one-line title", "description": "what the scenario shows",
    "thesis_section": "thesis section reproduced, e.g. '3.3.4'",
    "differs_from_thesis": "what differs from the thesis's settings and why",
    "notes": "free text", "expect": "'tracks' or 'diverges' (what the report checks)"}.items()}

RUN_SCHEMA = {
    "dt_s": Field("float", 0.001, low=0.0, low_open=True, doc="plant step (s)"),
    "t_final_s": Field("float", 10.0, low=0.0, low_open=True, doc="final time (s)"),
    "controller_every": Field("int", 1, low=1, doc="controller step in plant steps"),
    "seed": Field("int", 0, low=0, doc="seed of every random generator of the run"),
    "transient_s": Field("float", 1.0, low=0.0, doc="initial window left out of max_error_pct (s)"),
    "max_abs_output": Field("float", 1e6, low=0.0, low_open=True, allow_inf=True,
                            doc="the run stops when a plant output leaves +-this"),
    "max_abs_command": Field("float", 1e6, low=0.0, low_open=True, allow_inf=True,
                             doc="the run stops when a command leaves +-this"),
    "log_format": Field("str", "csv", choices=("csv", "parquet"), doc="log file format"),
    "engine": Field("str", "auto", choices=("auto", "python"), doc="which loop runs it: 'auto' takes the compiled "
                    "closed loop wherever it applies (every shipped controller: SISO or MIMO MFSMC, PID, LQR, INDI, "
                    "SMC, with online identification or zero tuning where the law has them; the scenario's sensors, "
                    "faults, dither and turbulence; a linear plant or a thesis example system compiled, any other "
                    "plant, JSBSim included, its step called back from the compiled loop) and the per-step loop for "
                    "the rest (a controller from outside the package, a plant whose input gains vary in time, "
                    "instrumentation a plant carries by itself); 'python' the per-step loop always (the same log, "
                    "bit for bit; for checking and debugging)"),
    "target_max_error_pct": Field("float", 0.0, low=0.0, doc="largest acceptable max_error_pct of every channel "
                                                         "(the verdict warns above it); 0 for no target"),
}

_ACT_FIELDS = {
    "tau_s": Field("float", 0.0, low=0.0, doc="lag time constant (s), 0 for none"),
    "rate_limit_ps": Field("float", math.inf, low=0.0, low_open=True, allow_inf=True,
                           doc="rate limit (input unit per s)"),
    "position_limit": Field("float", math.inf, low=0.0, low_open=True, allow_inf=True,
                            doc="position limit (input unit)"),
}
ACTUATOR_SCHEMA = dict(_ACT_FIELDS, per_input=MapOf(_ACT_FIELDS, doc="overrides per plant input name"),
                       limit_from_plant=Field("bool", False, doc="cap each position limit at the plant's own "
                                              "travel of that input (JSBSim: the command range from the trim point)"))


def signal_schema(table, file, key):
    """Schema of one ``[[...signals]]`` entry, from its ``type`` and the dataclass fields."""
    kind = table.get("type") if isinstance(table, dict) else None
    if not isinstance(kind, str) or kind not in commands.SIGNAL_TYPES:
        raise ScenarioError(file, f"{key}.type", "one of " + ", ".join(sorted(commands.SIGNAL_TYPES)), kind,
                            has_got=True)
    schema = {"type": Field("str", doc="the signal: " + ", ".join(commands.SIGNAL_TYPES))}
    for f in dataclasses.fields(commands.SIGNAL_TYPES[kind]):
        default = f.default if f.default is not dataclasses.MISSING else Field("float").default
        schema[f.name] = Field("float", default, allow_inf=f.name == "t_end_s",
                               low=0.0 if f.name == "width_s" else None, low_open=f.name == "width_s",
                               doc=SIGNAL_FIELD_DOCS.get(f.name, ""))
    return schema


SIGNAL_FIELD_DOCS = {
    "amplitude": "height, in the unit of the channel's y (rad/s for a rate)",
    "t_start_s": "when it starts (s)", "width_s": "duration of the pulse, or of each half of the doublet (s)",
    "slope_ps": "rate of the ramp (the channel's unit per s)", "t_end_s": "when the ramp stops rising (s)",
    "frequency_radps": "angular frequency (rad/s)", "phase_rad": "phase at t_start_s (rad)",
    "w_start_radps": "chirp start frequency (rad/s)", "w_end_radps": "chirp end frequency (rad/s)",
    "duration_s": "chirp length (s); logarithmic sweep from w_start to w_end"}


COMMAND_SCHEMA = {
    "filter": Field("str", "none", choices=("none", "first_order", "second_order"),
                    doc="handling-quality command filter"),
    "gain": Field("float", 1.0, doc="filter gain K"),
    "tau_s": Field("float", 0.3, low=0.0, low_open=True, doc="first-order filter time constant (s)"),
    "wn_radps": Field("float", 2.0, low=0.0, low_open=True, doc="second-order filter natural frequency (rad/s)"),
    "zeta": Field("float", 0.8, low=0.0, doc="second-order filter damping ratio"),
    "numerator": Field("str", "unity", choices=("unity", "printed"),
                       doc="second-order numerator: K w_n^2 (unity DC gain) or the printed w_n"),
    "magnitude": Field("float", 0.0, low=0.0, doc="command magnitude for max_error_pct (0: automatic)"),
    "signals": ListOf(signal_schema, doc="components summed into the filter input"),
    "coordination": Field("str", "none", choices=coordination.COORDINATION_MODES,
                          doc="yaw-rate channels: add the coordinated-turn yaw rate (g/V) sin(phi) cos(theta) "
                              "('turn'), plus a sideslip hold k_beta beta ('sideslip'), to the reference online"),
    "sideslip_gain_ps": Field("float", 1.0, low=0.0, doc="k_beta of the 'sideslip' coordination (1/s)"),
}

CHANNEL_SCHEMA = {
    "input": Field("str", doc="plant input the channel drives; a name without a unit suffix ('da') matches the "
                              "plant input of that stem ('da_nd', 'da_rad')"),
    "y": Field("str", doc="controlled output"),
    "ydot": Field("str", doc="its measured derivative"),
    "yddot": Field("str", "", doc="its measured second derivative (second-order law)"),
    "command": COMMAND_SCHEMA,
}

TOP_KEYS = ("meta", "run", "plant", "actuator", "channels", "controller", "sensors", "faults", "turbulence")

# keys whose values are file paths, resolved relative to the file that sets them
PATH_KEYS = (("plant", "aircraft"), ("controller", "model"))


@dataclass
class Setup:
    """Everything a run needs, built from one scenario."""

    path: Path | None
    config: dict
    plant: object
    actuators: list
    controller: object
    channels: list
    magnitudes: dict
    sensors: object = None       # flightmfsmc.sensors.SensorSuite or None
    faults: object = None        # flightmfsmc.faults.FaultSet or None


class Context:
    """Resolves paths relative to the scenario file and names errors after it."""

    def __init__(self, file):
        self.file = file
        self.base = Path(file).resolve().parent if file else Path.cwd()

    def resolve(self, rel):
        return (self.base / rel).resolve()

    def cwd_hint(self, ref):
        """For a relative path ``ref`` that names no file relative to the scenario but one relative to the working
        directory, a clause saying so (a path typed in ``--set`` is easily meant from there); else ``""``."""
        here = Path(ref).resolve()
        if Path(ref).is_absolute() or not here.is_file() or here == self.resolve(ref):
            return ""
        return (f"; there is one at {here} relative to the working directory: a path in a scenario, --set included, "
                "is taken relative to the scenario file, so give that one as an absolute path")

    def resolve_aircraft(self, ref, key):
        if ref.endswith(".toml") or "/" in ref:
            p = self.resolve(ref)
        else:
            d = resource_dir("aircraft")
            p = d / f"{ref}.toml" if d else Path(ref)
        if not p.is_file():
            raise ScenarioError(self.file, key, "an existing aircraft file (path relative to the scenario, "
                                f"or the name of a shipped aircraft{self.cwd_hint(ref)})", ref)
        return p


def parse_override(text):
    """Split ``'a.b.c=value'`` into (``['a','b','c']``, value parsed as TOML, else a string)."""
    if "=" not in text:
        raise ScenarioError(None, text, "an override of the form key.path=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(None, text, "an override of the form key.path=value")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(doc, overrides, file=None):
    """Return a copy of ``doc`` with each ``key.path=value`` override set."""
    if isinstance(overrides, (str, bytes)):
        raise ScenarioError(file, "overrides", "a list of 'key.path=value' strings (one string was given: wrap it "
                            "in a list)", overrides)
    doc = copy.deepcopy(doc)
    for text in overrides:
        path, value = parse_override(text)
        node = doc
        for i, part in enumerate(path[:-1]):
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(file, ".".join(path[: i + 1]), f"an index below {len(node)}", part)
                node = node[int(part)]
            else:
                node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):
                raise ScenarioError(file, ".".join(path[: i + 1]), "a table to set keys in", node, has_got=True)
        last = path[-1]
        if isinstance(node, list):
            if not last.isdigit() or int(last) >= len(node):
                raise ScenarioError(file, ".".join(path), f"an index below {len(node)}", last)
            node[int(last)] = value
        else:
            node[last] = value
    return doc


def read_toml(path):
    """Parse a TOML file; a missing file or syntax error becomes a :class:`ScenarioError`."""
    return read_toml_file(path, "scenario file")


REPLACE_KEY = "replace"


def _strip_replace(doc):
    """``doc`` without the boolean :data:`REPLACE_KEY` markers of its tables (recursively)."""
    if not isinstance(doc, dict):
        return doc
    return {k: _strip_replace(v) for k, v in doc.items() if not (k == REPLACE_KEY and isinstance(v, bool))}


def _merge(base, over):
    """Deep-merge ``over`` onto ``base``: tables merge key by key, anything else replaces.

    A table of ``over`` that holds ``replace = true`` replaces the base's table
    of that name whole instead (e.g. ``[controller]`` with ``replace = true``
    drops the base's per-channel ``[controller.<channel>]`` tables).
    """
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and v.get(REPLACE_KEY) is not True and isinstance(out.get(k), dict):
            # drop this table's own 'replace = false' marker; nested markers are handled by the recursion
            out[k] = _merge(out[k], {kk: vv for kk, vv in v.items() if not (kk == REPLACE_KEY and vv is False)})
        else:
            out[k] = _strip_replace(v)
    return out


def absolute_paths(doc, path):
    """Rewrite the relative :data:`PATH_KEYS` of ``doc`` (read from ``path``) as absolute paths."""
    for table, key in PATH_KEYS:
        v = doc.get(table, {}).get(key) if isinstance(doc.get(table), dict) else None
        if isinstance(v, str) and (v.endswith(".toml") or "/" in v):
            doc[table][key] = str((Path(path).resolve().parent / v).resolve())
    return doc


def read_scenario(path, _seen=()):
    """Parse a scenario file and, when it says ``extends = "other.toml"``, merge it onto that base.

    The base is resolved relative to the extending file; its own relative
    paths stay relative to the base file.  Cycles are errors.  Tables merge
    key by key; a table of the extending file with ``replace = true`` replaces
    the base's table whole (used to swap the controller: ``[controller]
    replace = true`` drops the base's ``[controller.<channel>]`` tables).  The
    ``replace`` markers are removed from the returned document.
    """
    path = Path(path)
    doc = read_toml(path)
    ext = doc.pop("extends", None)
    if ext is None:
        return _strip_replace(doc)
    if not isinstance(ext, str):
        raise ScenarioError(path, "extends", "the path of a base scenario (string)", ext, has_got=True)
    base_path = (path.resolve().parent / ext).resolve()
    if base_path in _seen or base_path == path.resolve():
        raise ScenarioError(path, "extends", "a base scenario that does not extend this one (cycle)", ext)
    if not base_path.is_file():
        raise ScenarioError(path, "extends", "an existing base scenario file (relative to this file)", ext)
    base = absolute_paths(read_scenario(base_path, _seen + (path.resolve(),)), base_path)
    return _merge(base, doc)


def resolve(doc, file=None):
    """Validate a parsed scenario; return the resolved configuration (defaults filled)."""
    if not isinstance(doc, dict):
        raise ScenarioError(file, None, "a TOML document")
    unknown = [k for k in doc if k not in TOP_KEYS]
    if unknown:
        other = {"compare": "a comparison file: flightmfsmc compare FILE runs it",
                 "sweep": "a sweep file: flightmfsmc sweep FILE runs it"}.get(unknown[0])
        raise ScenarioError(file, unknown[0], "one of the valid top-level keys: extends (in a file), "
                            + ", ".join(TOP_KEYS),
                            f"unknown key {unknown[0]!r}" + (f" ({other})" if other else ""), has_got=True)
    for key in ("plant", "channels", "controller"):
        if key not in doc:
            raise ScenarioError(file, key, f"a [{key}] table (required)")
        if not isinstance(doc[key], dict):
            raise ScenarioError(file, key, f"a [{key}] table", doc[key], has_got=True)
    cfg = {"meta": validate(doc.get("meta", {}), META_SCHEMA, file, "meta"),
           "run": validate(doc.get("run", {}), RUN_SCHEMA, file, "run")}
    _check_run(cfg["run"], file)
    plant = doc["plant"]
    ptype = plant.get("type") if isinstance(plant, dict) else None
    cfg["plant"] = validate(plant, plant_entry(ptype, file).schema, file, "plant")
    cfg["actuator"] = validate(doc.get("actuator", {}), ACTUATOR_SCHEMA, file, "actuator")
    chans = doc["channels"]
    if not isinstance(chans, dict):
        raise ScenarioError(file, "channels", "a table of [channels.<name>] tables", chans, has_got=True)
    channels = {n: validate(v, CHANNEL_SCHEMA, file, f"channels.{n}") for n, v in chans.items()}
    if not channels:
        raise ScenarioError(file, "channels", "at least one [channels.<name>] table")
    cfg["channels"] = channels
    ctrl = doc["controller"]
    ctype = ctrl.get("type") if isinstance(ctrl, dict) else None
    entry = controller_entry(ctype, file)
    shared = entry.schema
    per_channel = entry.channel_schema
    valid = ["type", *shared] + (list(channels) if per_channel else [])
    extra = [k for k in ctrl if k not in valid]
    if extra:
        what = "one of the controller's keys: " + ", ".join(valid[:1 + len(shared)])
        if per_channel:
            what += ", or a channel name: " + ", ".join(channels)
        raise ScenarioError(file, f"controller.{extra[0]}", what, f"unknown key {extra[0]!r}", has_got=True)
    ccfg = {"type": ctype}
    ccfg.update(validate({k: v for k, v in ctrl.items() if k in shared}, shared, file, "controller"))
    if per_channel:
        ccfg.update({name: validate(ctrl.get(name, {}), per_channel, file, f"controller.{name}")
                     for name in channels})
    cfg["controller"] = ccfg
    sens = doc.get("sensors", {})
    if not isinstance(sens, dict):
        raise ScenarioError(file, "sensors", "a table of [sensors.<signal>] tables", sens, has_got=True)
    cfg["sensors"] = {n: validate(v, sensors.SENSOR_SCHEMA, file, f"sensors.{n}") for n, v in sens.items()}
    cfg["faults"] = validate({"faults": doc.get("faults", [])}, {"faults": ListOf(faults.fault_schema)}, file)["faults"]
    cfg["turbulence"] = validate(doc.get("turbulence", {}), turbulence.SCHEMA, file, "turbulence")
    return cfg


# measured on the 3.3.4 roll case (48 log columns): 2.0 kB of memory per plant step while the run holds its
# log; the estimate rounds it up
BYTES_PER_VALUE_MEMORY = 48


def check_log_fits(n_rows, n_cols, t_final_s, file):
    """Refuse a run whose in-memory log (``n_rows`` x ``n_cols`` values) would not fit 80 % of this machine's RAM."""
    import os

    need = n_rows * n_cols * BYTES_PER_VALUE_MEMORY
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * have:
        raise ScenarioError(file, "run.t_final_s", f"a run whose log fits in memory: {n_rows} steps x about {n_cols} "
                            f"columns needs about {need / 2**30:.1f} GiB, this machine has {have / 2**30:.1f} GiB "
                            "(shorten the run or raise run.dt_s)", t_final_s)


MAX_STEPS = 500_000_000     # a run of more plant steps is refused at load (memory and time, before any work)


def _check_run(run, file):
    """Relations between the ``[run]`` keys, checked before any work.

    A transient window as long as the run, or a fault after its end, is
    legal (a shortened run of a longer scenario) and named in the verdict.
    """
    n = run["t_final_s"] / run["dt_s"]
    if not n <= MAX_STEPS:
        raise ScenarioError(file, "run.t_final_s", f"at most {MAX_STEPS:.0e} plant steps (t_final_s / dt_s with "
                            f"dt_s = {run['dt_s']:g} s)", f"{n:.3g} steps")
    steps = n
    n = int(round(n))
    if n < 1:
        raise ScenarioError(file, "run.t_final_s", f"at least one plant step of dt_s = {run['dt_s']:g} s",
                            run["t_final_s"])
    if abs(steps - n) > 1e-6:       # a millionth of a step: the rounding of t_final_s / dt_s, not a fraction
        raise ScenarioError(file, "run.t_final_s", f"a whole number of plant steps of dt_s = {run['dt_s']:g} s "
                            f"(the run ends at a step: {n * run['dt_s']:g} s is the nearest)",
                            f"{run['t_final_s']:g} ({steps:.4g} steps)")
    if run["controller_every"] > n:
        raise ScenarioError(file, "run.controller_every", f"at most the run's {n} plant steps (t_final_s / dt_s)",
                            run["controller_every"])


def load(path, overrides=()):
    """Read, override and resolve a scenario file; return ``(resolved config, path)``."""
    path = Path(path)
    doc = apply_overrides(read_scenario(path), overrides, path)
    return resolve(doc, path), path


def build_reference(cmd, dt, file, key):
    """The :class:`~flightmfsmc.commands.Reference` of a validated ``[channels.<ch>.command]`` table at step ``dt``."""
    comps = []
    for sig in cmd["signals"]:
        cls = commands.SIGNAL_TYPES[sig["type"]]
        comps.append(cls(**{k: v for k, v in sig.items() if k != "type"}))
    signal = commands.SignalSum(comps)
    try:
        if cmd["filter"] == "first_order":
            filt = commands.FirstOrderFilter(cmd["gain"], cmd["tau_s"], dt)
        elif cmd["filter"] == "second_order":
            filt = commands.SecondOrderFilter(cmd["wn_radps"], cmd["zeta"], cmd["gain"], cmd["numerator"], dt)
        else:
            filt = commands.NoFilter(dt)
    except ValueError as exc:
        raise ScenarioError(file, key, str(exc)) from None
    return commands.Reference(signal, filt)


def build(cfg, file=None):
    """Construct plant, actuators, references and controller from a resolved configuration."""
    ctx = Context(file)
    run = cfg["run"]
    dt = run["dt_s"]
    if run["t_final_s"] < dt:
        raise ScenarioError(file, "run.t_final_s", f"at least one step (>= dt_s = {dt:g} s)", run["t_final_s"])
    ptype = cfg["plant"]["type"]
    try:
        plant = plant_entry(ptype, file).build(cfg["plant"], dt, ctx)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(file, "plant", str(exc)) from None
    _conforms(check_plant, plant, file, "plant.type", ptype, "flightmfsmc.protocols.Plant")
    if "turbulence" in cfg:
        plant = turbulence.apply(plant, cfg["turbulence"], dt, file)
    act = cfg["actuator"]
    for name in act["per_input"]:
        if name not in plant.input_names:
            raise ScenarioError(file, f"actuator.per_input.{name}", "a plant input: " + ", ".join(plant.input_names))
    actuators = []
    travel = plant.input_travel() if act["limit_from_plant"] and callable(getattr(plant, "input_travel", None)) \
        else {}
    for name in plant.input_names:
        a = dict(act, **act["per_input"].get(name, {}))
        lim = a["position_limit"]
        if name in travel:
            if not travel[name] > 0:
                raise ScenarioError(file, "actuator.limit_from_plant", f"an input with travel left at the trim point "
                                    f"({name} has {travel[name]:.4g})", True)
            lim = min(lim, travel[name])
        actuators.append(Actuator(dt, a["tau_s"], a["rate_limit_ps"], lim))
    meas_names = list(plant.output_names) + list(plant.input_names)
    cdt = dt * run["controller_every"]
    channels, used_inputs = [], set()
    for name, ch in cfg["channels"].items():
        key = f"channels.{name}"
        ch = dict(ch, input=_input_by_stem(ch["input"], plant.input_names))
        if ch["input"] not in plant.input_names:
            raise ScenarioError(file, f"{key}.input", "a plant input: " + ", ".join(plant.input_names), ch["input"])
        if ch["input"] in used_inputs:
            raise ScenarioError(file, f"{key}.input", "an input no other channel drives", ch["input"])
        used_inputs.add(ch["input"])
        for sig in ("y", "ydot", "yddot"):      # y and ydot required; yddot "" means none
            if (ch[sig] or sig != "yddot") and ch[sig] not in plant.output_names:
                raise ScenarioError(file, f"{key}.{sig}", "a plant output: " + ", ".join(plant.output_names),
                                    ch[sig])
        ref = build_reference(ch["command"], cdt, file, f"{key}.command")
        mode = ch["command"]["coordination"]
        if mode != "none" and ch["y"].split("_", 1)[0] != "r":
            raise ScenarioError(file, f"{key}.command.coordination", "'none' on a channel that does not control "
                                f"the yaw rate r (this one controls {ch['y']})", mode)
        if mode != "sideslip" and ch["command"]["sideslip_gain_ps"] != 1.0:
            raise ScenarioError(file, f"{key}.command.sideslip_gain_ps", "its default 1.0 unless coordination = "
                                f"'sideslip' (here {mode!r}: it would be ignored)", ch["command"]["sideslip_gain_ps"])
        try:
            coord = coordination.build(ch["command"]["coordination"], plant, meas_names,
                                       ch["command"]["sideslip_gain_ps"])
        except ValueError as exc:
            raise ScenarioError(file, f"{key}.command.coordination", f"a plant that measures what it needs ({exc})",
                                ch["command"]["coordination"]) from None
        channels.append(Channel(name, ref, ch["input"], ch["y"], ch["ydot"], ch["yddot"] or None, coord))
    magnitudes = _magnitudes(cfg, channels, cdt)
    for ch in channels:
        ch.magnitude = magnitudes[ch.name]
    ctype = cfg["controller"]["type"]
    try:
        controller = controller_entry(ctype, file).build(cfg["controller"], channels, meas_names, cdt, file,
                                                         plant=plant, actuators=actuators)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(file, "controller", str(exc)) from None
    _conforms(check_controller, controller, file, "controller.type", ctype, "flightmfsmc.protocols.Controller")
    suite = sensors.build_suite(cfg.get("sensors"), meas_names, channels, dt, plant, file)
    fset = faults.FaultSet(cfg["faults"], plant, actuators, dt, file) if cfg.get("faults") else None
    if suite is not None or fset is not None:
        # the simulation loop picks the instrumented variant from this attribute (runs without it pay nothing)
        plant.instrumentation = Instrumentation(suite, fset)
    return Setup(Path(file) if file else None, cfg, plant, actuators, controller, channels, magnitudes, suite, fset)


def _conforms(check, obj, file, key, type_name, protocol):
    """``check(obj)``, its :class:`~flightmfsmc.protocols.ConformanceError` turned into a :class:`ScenarioError`."""
    try:
        check(obj)
    except ConformanceError as exc:
        raise ScenarioError(file, key, f"a type whose objects obey {protocol} ({exc})", type_name) from None


def _input_by_stem(name, input_names):
    """``name``, or the one plant input whose name is ``name`` plus a unit suffix (``'da'`` -> ``'da_nd'``).

    Lets one scenario drive plants whose inputs carry different units (a
    linear model's ``da_rad``, a JSBSim aircraft's normalized ``da_nd``).
    """
    if name in input_names or "_" in name:
        return name
    matches = [n for n in input_names if n.split("_", 1)[0] == name]
    return matches[0] if len(matches) == 1 else name


def _magnitudes(cfg, channels, cdt):
    """Command magnitude per channel for ``max_error_pct``.

    The scenario's ``command.magnitude`` when given; else the largest ``|y_d|``
    over the run; a channel commanded to zero takes the largest magnitude of
    the other channels (so a 0.5 rad/s yaw-rate excursion during a 20 rad/s
    roll step reads 2.5 %).
    """
    n = int(round(cfg["run"]["t_final_s"] / cdt))
    auto = {}
    for ch in channels:
        # a chunk at a time, so that memory does not grow with the run's length
        auto[ch.name] = max(float(np.max(np.abs(a[:, 0]))) for a in ch.reference.chunk_arrays(n + 1, cdt, CHUNK_STEPS))
    largest = max(auto.values())
    out = {}
    for ch in channels:
        given = cfg["channels"][ch.name]["command"]["magnitude"]
        out[ch.name] = given if given > 0 else (auto[ch.name] if auto[ch.name] > 0 else largest)
    return out
