"""The reference of every scenario, sweep and comparison key, generated from the schemas.

Owns :func:`reference_markdown`, which walks the schemas the loaders validate
with (scenario tables, every plant and controller type of the registries,
signal and fault types, sensors, turbulence, sweeps, comparisons) and writes
one table row per key: its type and bounds, default, and one line of
meaning.  Because it reads the same objects the loaders use, the reference
cannot drift from the code (``tests/test_docs.py`` checks the committed page
against it).  It must not validate or run anything.
"""
from __future__ import annotations

import math

from . import compare, faults, scenario, sensors, sweep, turbulence
from .commands import SIGNAL_TYPES
from .controllers import CONTROLLERS
from .controllers import EXTERNAL_FORM as EXTERNAL_CONTROLLER
from .plants import EXTERNAL_FORM as EXTERNAL_PLANT
from .plants import PLANTS
from .schema import REQUIRED, Field, ListOf, MapOf

__all__ = ["TYPE_KEYS", "reference_markdown"]

# the two keys that choose a registry entry: a shipped name, or an object outside the package
TYPE_KEYS = {
    "plant": {"type": Field("str", doc="the plant: a shipped type (the tables below) or " + EXTERNAL_PLANT
                            + "; its SCHEMA gives the other keys of [plant], and the plant it builds must obey "
                            "flightmfsmc.protocols.Plant")},
    "controller": {"type": Field("str", doc="the controller: a shipped type (the tables below) or "
                                 + EXTERNAL_CONTROLLER + "; its SCHEMA gives the other keys of [controller], its "
                                 "optional CHANNEL_SCHEMA those of each [controller.<channel>] and its optional "
                                 "MODEL_BASED (default false) its kind; the controller it builds must obey "
                                 "flightmfsmc.protocols.Controller")},
}


def _default(f):
    d = f.default
    if d is REQUIRED:
        return "required"
    if d is None:
        return "none"
    if isinstance(d, float) and math.isinf(d):
        return "inf" if d > 0 else "-inf"
    if isinstance(d, str):
        return f'`"{d}"`' if d else '`""`'
    if isinstance(d, bool):
        return f"`{str(d).lower()}`"
    return f"`{d!r}`"


def _kind(f):
    base = {"float": "number", "int": "integer", "str": "string", "bool": "boolean", "floats": "list of numbers",
            "strs": "list of strings", "matrix": "matrix", "any": "any"}[f.kind]
    if f.choices:
        base += ": " + ", ".join(f"`{c}`" for c in f.choices)
    if f.low is not None:
        base += f", {'>' if f.low_open else '>='} {f.low:g}"
    if f.high is not None:
        base += f", <= {f.high:g}"
    if f.kind == "float" and f.allow_inf:
        base += ", inf allowed"
    return base


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def _rows(schema, prefix):
    out = []
    for name, spec in schema.items():
        key = f"{prefix}{name}"
        if isinstance(spec, Field):
            out.append(f"| `{key}` | {_cell(_kind(spec))} | {_default(spec)} | {_cell(spec.doc)} |")
        elif isinstance(spec, MapOf):
            out.append(f"| `{key}.<name>` | table | | {_cell(spec.doc)} |")
            out += _rows(spec.schema, f"{key}.<name>.")
        elif isinstance(spec, ListOf):
            out.append(f"| `{key}` | array of tables | `[]` | {_cell(spec.doc)} (see below) |")
            if not callable(spec.schema):
                out += _rows(spec.schema, f"{key}[i].")
        elif isinstance(spec, dict):
            out += _rows(spec, f"{key}.")
    return out


def _table(title, schema, prefix, note=""):
    lines = [f"### {title}", ""] + ([note, ""] if note else [])
    lines += ["| key | type | default | meaning |", "|---|---|---|---|"] + _rows(schema, prefix)
    return lines + [""]


def reference_markdown():
    """The whole key reference as one markdown page (the text of ``docs/reference/keys.md``)."""
    lines = ["# Key reference", "",
             "Generated from the schemas by `flightmfsmc keys` (`flightmfsmc keys --out docs/reference/keys.md` "
             "rewrites this page; a test fails when it is stale). Every key is validated when the file is read: "
             "an unknown key, a wrong type or a value out of its bounds is an error that names the file and the key. "
             "Units are in the key names (`_s`, `_radps`, `_ps` = per second, `_nd` = dimensionless).", "",
             "## Scenario files", ""]
    lines += _table("[meta]", scenario.META_SCHEMA, "meta.")
    lines += _table("[run]", scenario.RUN_SCHEMA, "run.")
    lines += _table("plant.type and controller.type", TYPE_KEYS, "",
                    "A value with a colon names a class outside the package: the module before the colon is "
                    "imported (from an installed package or a directory on `PYTHONPATH`) and the attribute after "
                    "it is taken; a module that cannot be imported, a missing attribute or a class that does not "
                    "conform is an error on this key that names what is missing.")
    for name, entry in PLANTS.items():
        lines += _table(f"[plant] type = \"{name}\"", entry.schema, "plant.", entry.doc)
    lines += _table("[actuator]", scenario.ACTUATOR_SCHEMA, "actuator.")
    lines += _table("[channels.<name>]", scenario.CHANNEL_SCHEMA, "channels.<name>.")
    for kind in SIGNAL_TYPES:
        lines += _table(f"[[channels.<name>.command.signals]] type = \"{kind}\"",
                        scenario.signal_schema({"type": kind}, None, "signals"), "signals[i].",
                        (SIGNAL_TYPES[kind].__doc__ or "").strip().split("\n")[0])
    for name, entry in CONTROLLERS.items():
        lines += _table(f"[controller] type = \"{name}\"", entry.schema, "controller.", entry.doc)
        if entry.channel_schema:
            lines += _table(f"[controller.<channel>] of \"{name}\"", entry.channel_schema, "controller.<channel>.")
    lines += _table("[sensors.<signal>]", sensors.SENSOR_SCHEMA, "sensors.<signal>.")
    for kind in faults.FAULT_TYPES:
        lines += _table(f"[[faults]] type = \"{kind}\"", faults.fault_schema({"type": kind}, None, "faults"),
                        "faults[i].")
    lines += _table("[turbulence]", turbulence.SCHEMA, "turbulence.")
    lines += ["## Sweep files", ""]
    lines += _table("[sweep]", sweep.SWEEP_SCHEMA, "sweep.")
    lines += _table("[[sweep.params]]", sweep.PARAM_SCHEMA, "sweep.params[i].")
    lines += ["## Comparison files", ""]
    lines += _table("[compare]", compare.COMPARE_SCHEMA, "compare.")
    lines += _table("[[compare.runs]]", compare.RUN_SCHEMA, "compare.runs[i].")
    return "\n".join(lines).rstrip() + "\n"
