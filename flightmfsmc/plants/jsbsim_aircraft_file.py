"""JSBSim aircraft files: the ``[jsbsim]`` table, its schema and its validation, without JSBSim.

Owns the format of a JSBSim aircraft file (see ``aircraft/global5000.toml``: model, trim
condition, ``[[jsbsim.set]]`` properties, ``[[jsbsim.patch]]`` edits of the model's XML, inputs,
outputs, safety limits), :func:`load_aircraft` and :func:`aircraft_from_table`, the validation of
JSBSim property names before they reach JSBSim (:func:`check_property_name`) and the trim condition
in words (:func:`describe_condition`).  It is the lowest of the JSBSim plant modules: it checks
tables and strings only, so it must not import jsbsim nor the other ``jsbsim_*`` modules, and it
never touches a model's XML.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from ..errors import ScenarioError
from ..schema import Field, ListOf, MapOf, validate
from ..textfiles import read_toml_file

# Units: inside, SI and radians.  JSBSim commands are normalized (-1..1), so the plant inputs
# are dimensionless increments on the trim commands (da_nd, dr_nd): a surface angle in radians
# would not be honest, as a model's command-to-angle map may have kinks (c172p aileron:
# +15/-20 deg).  Feet and knots appear only at the JSBSim boundary (initial conditions).
__all__ = ["FT_PER_M", "KT_PER_MPS", "PROPERTY_NAME_RE", "PROPERTY_NAME_RULE", "is_property_name",
           "check_property_name", "PATCH_OPS", "PATCH_PATH_RE", "PATCH_PATH_RULE", "AIRCRAFT_SCHEMA",
           "load_aircraft", "aircraft_from_table", "describe_condition"]


FT_PER_M = 1.0 / 0.3048
KT_PER_MPS = 3600.0 / 1852.0

# A property path: components separated by '/', each starting with a letter or '_',
# then letters, digits, '_', '-', '.', and at most one trailing index [digits].
# Measured on jsbsim 1.3.3 (tests/test_jsbsim_plant.py re-measures it in subprocesses):
# reading (fdm[name], get_node) a name with a space, ':' '@' or non-ASCII character,
# a component starting with a digit, '-' or '.', or a malformed index ('[a]', '[-1]',
# '[0][1]', unterminated '[') aborts the process with SIGABRT, and hasNode does not
# catch all of them (hasNode('-abc') returns False, the read aborts).
_COMPONENT = r"[A-Za-z_][A-Za-z0-9_.\-]*(?:\[[0-9]+\])?"
PROPERTY_NAME_RE = re.compile(rf"{_COMPONENT}(?:/{_COMPONENT})*")
PROPERTY_NAME_RULE = ("a JSBSim property name: '/'-separated components, each starting with a letter or '_' "
                      "followed by letters, digits, '_', '-' or '.', with an optional index [n]; no spaces")


def is_property_name(name):
    """True when ``name`` is a JSBSim property name that is safe to pass to JSBSim (see :data:`PROPERTY_NAME_RE`)."""
    return isinstance(name, str) and PROPERTY_NAME_RE.fullmatch(name) is not None


def check_property_name(name, file=None, key=None):
    """Return ``name`` if it is a safe JSBSim property name, else raise.

    Parameters
    ----------
    name : str
        Property path, e.g. ``"fcs/aileron-cmd-norm"``.
    file, key : str, optional
        Where the name came from, for the message.

    Raises
    ------
    ScenarioError
        The name does not match :data:`PROPERTY_NAME_RE` (JSBSim would abort the
        process on reading it, or it is not a path JSBSim can hold).
    """
    if not is_property_name(name):
        raise ScenarioError(file, key, PROPERTY_NAME_RULE, name, has_got=True)
    return name


def _trim_schema():
    return {
        "altitude_m": Field("float", doc="altitude above mean sea level (m)"),
        "mach": Field("float", 0.0, low=0.0, doc="Mach number; give exactly one of mach, vcas_mps, vtas_mps"),
        "vcas_mps": Field("float", 0.0, low=0.0, doc="calibrated airspeed (m/s)"),
        "vtas_mps": Field("float", 0.0, low=0.0, doc="true airspeed (m/s)"),
        "heading_rad": Field("float", 0.0, doc="true heading (rad)"),
        "gamma_rad": Field("float", 0.0, doc="flight-path angle (rad)"),
        "gear_up": Field("bool", True, doc="retract the gear before trimming (air start)"),
    }


# [[jsbsim.patch]]: edits of the model's XML, as data.  Two kinds suffice: 'remove' (the <input>/<output>
# directives that open sockets or write files; a component) and 'insert' (a switch: a <property> declaring it
# and a <gain> naming it in the component to switch off).  A path is a subset of ElementTree's: tags (and
# [@attr='value'] predicates, values without '/', quotes or brackets) from the root <fdm_config>.
PATCH_OPS = ("remove", "insert")
_PATCH_STEP = r"[A-Za-z_][A-Za-z0-9_.\-]*(?:\[@[A-Za-z_][A-Za-z0-9_.\-]*='[^'/\[\]]*'\])*"
PATCH_PATH_RE = re.compile(rf"\.|{_PATCH_STEP}(?:/{_PATCH_STEP})*")
PATCH_PATH_RULE = ("an element path from the root <fdm_config>: tags joined by '/', each with optional "
                   "[@attr='value'] predicates (value without '/', quotes or brackets), or '.' for the root; "
                   "e.g. \"flight_control/channel[@name='Yaw']/scheduled_gain[@name='Yaw Damper Final']\"")


AIRCRAFT_SCHEMA = {
    "model": Field("str", doc="JSBSim model name: a folder of jsbsim.get_default_root_dir()/aircraft"),
    "description": Field("str", "", doc="one-line description"),
    "source": Field("str", "", doc="where the model and the numbers come from"),
    "notes": Field("str", "", doc="free text"),
    "trim": _trim_schema(),
    "set": ListOf({"property": Field("str", doc="JSBSim property set after loading, before trimming"),
                   "value": Field("float", doc="value, in the property's own unit"),
                   "doc": Field("str", "", doc="why")},
                  doc="properties written after load (augmentation switched off, ...)"),
    "patch": ListOf({"op": Field("str", choices=PATCH_OPS, doc="'remove' every element at path, or 'insert' "
                                 "xml as the last child of the one element at path"),
                     "path": Field("str", doc="element path from the root <fdm_config>: tags joined by '/', each "
                                   "with optional [@attr='value'] predicates ('.' is the root)"),
                     "xml": Field("str", "", doc="insert: one XML element (empty for remove)"),
                     "doc": Field("str", "", doc="why")},
                    doc="edits of the model's XML: JSBSim then loads a derived copy made in the plant's output "
                        "directory (a temporary one, or plant.jsbsim_output_dir; never in the installed "
                        "package); an edit matching nothing is an error"),
    "inputs": MapOf({"cmd_property": Field("str", doc="JSBSim command property (normalized -1..1)"),
                     "sign": Field("float", 1.0, choices=(1.0, -1.0),
                                   doc="JSBSim command = trim + sign * plant input"),
                     "cmd_min": Field("float", -1.0, doc="lower clip of the total JSBSim command"),
                     "cmd_max": Field("float", 1.0, doc="upper clip of the total JSBSim command"),
                     "doc": Field("str", "", doc="what the input is, its sign convention")},
                    doc="plant inputs by name (name with unit, e.g. 'da_nd')"),
    "outputs": MapOf({"property": Field("str", doc="JSBSim property read after each step"),
                      "scale": Field("float", 1.0, doc="SI units per JSBSim unit (0.3048 for ft -> m)"),
                      "doc": Field("str", "", doc="what the output is")},
                     doc="plant outputs by name (name with unit, e.g. 'p_radps'), in this order"),
    "limits": {
        "altitude_floor_m": Field("float", -math.inf, allow_inf=True,
                                  doc="the run stops below this altitude above sea level (m)"),
        "max_load_factor": Field("float", math.inf, allow_inf=True, doc="the run stops above this load factor (g)"),
        "min_load_factor": Field("float", -math.inf, allow_inf=True, doc="the run stops below this load factor (g)"),
        "max_bank_rad": Field("float", math.inf, low=0.0, low_open=True, allow_inf=True,
                              doc="the run stops when |phi| exceeds this (rad)"),
        "altitude_property": Field("str", "position/h-sl-meters", doc="altitude (m) for the floor"),
        "load_factor_property": Field("str", "accelerations/Nz", doc="normal load factor (g, +1 in level flight)"),
        "bank_property": Field("str", "attitude/phi-rad", doc="bank angle (rad)"),
    },
}


def load_aircraft(path):
    """Read and validate a JSBSim aircraft file.

    Parameters
    ----------
    path : str or Path
        TOML file with one ``[jsbsim]`` table (see ``aircraft/global5000.toml``).

    Returns
    -------
    dict
        The validated ``[jsbsim]`` table with defaults filled, plus ``path`` (str).

    Raises
    ------
    ScenarioError
        Missing file, TOML error, unknown or bad key, bad property name, not
        exactly one airspeed, bad input/output name; the message names the file
        and the key.
    """
    path = Path(path)
    doc = read_toml_file(path, "JSBSim aircraft file")
    if set(doc) != {"jsbsim"}:
        raise ScenarioError(path, None, "exactly one table [jsbsim] (a JSBSim aircraft file)", sorted(doc))
    return aircraft_from_table(doc["jsbsim"], path)


def aircraft_from_table(table, path=None):
    """Validate a ``[jsbsim]`` table (from a file, or built in memory); ``path`` names it in errors.

    Returns
    -------
    dict
        As :func:`load_aircraft`; ``path`` is ``None`` for a table with no file.
    """
    ac = validate(table, AIRCRAFT_SCHEMA, path, "jsbsim")
    ac["path"] = str(path) if path is not None else None
    _check_aircraft(ac, path)
    return ac


def _check_aircraft(ac, file):
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*", ac["model"]):
        raise ScenarioError(file, "jsbsim.model", "a JSBSim model name (letters, digits, '_', '-', '.')",
                            ac["model"])
    _check_speed(ac["trim"], file, "jsbsim.trim")
    if not ac["inputs"]:
        raise ScenarioError(file, "jsbsim.inputs", "at least one [jsbsim.inputs.<name>] table")
    if not ac["outputs"]:
        raise ScenarioError(file, "jsbsim.outputs", "at least one [jsbsim.outputs.<name>] table")
    for group in ("inputs", "outputs"):
        for name in ac[group]:
            if not (name.isidentifier() and "_" in name.strip("_")):
                raise ScenarioError(file, f"jsbsim.{group}.{name}", "a signal name with its unit, e.g. 'p_radps'",
                                    name)
    both = sorted(set(ac["inputs"]) & set(ac["outputs"]))
    if both:
        raise ScenarioError(file, f"jsbsim.outputs.{both[0]}", "an output name that is not also an input name "
                            "(the controller measures both)", both[0])
    for name, inp in ac["inputs"].items():
        key = f"jsbsim.inputs.{name}"
        check_property_name(inp["cmd_property"], file, f"{key}.cmd_property")
        if not inp["cmd_min"] < inp["cmd_max"]:
            raise ScenarioError(file, f"{key}.cmd_max", f"a number > cmd_min = {inp['cmd_min']:g}", inp["cmd_max"])
    for name, out in ac["outputs"].items():
        check_property_name(out["property"], file, f"jsbsim.outputs.{name}.property")
        if not (math.isfinite(out["scale"]) and out["scale"] != 0.0):
            raise ScenarioError(file, f"jsbsim.outputs.{name}.scale", "a finite non-zero number", out["scale"])
    for i, s in enumerate(ac["set"]):
        check_property_name(s["property"], file, f"jsbsim.set[{i}].property")
    for k in ("altitude_property", "load_factor_property", "bank_property"):
        check_property_name(ac["limits"][k], file, f"jsbsim.limits.{k}")
    _check_patches(ac["patch"], file)


def _check_patches(patches, file):
    """Static checks of ``[[jsbsim.patch]]`` (that each edit matches the model is checked when deriving it)."""
    import xml.etree.ElementTree as ET

    for i, pt in enumerate(patches):
        key = f"jsbsim.patch[{i}]"
        if not PATCH_PATH_RE.fullmatch(pt["path"]):
            raise ScenarioError(file, f"{key}.path", PATCH_PATH_RULE, pt["path"], has_got=True)
        if pt["op"] == "remove":
            if pt["path"] == ".":
                raise ScenarioError(file, f"{key}.path", "a path below the root (remove cannot remove <fdm_config>)",
                                    pt["path"])
            if pt["xml"]:
                raise ScenarioError(file, f"{key}.xml", "no xml for op = 'remove' (only 'insert' takes one)",
                                    pt["xml"])
            continue
        if not pt["xml"].strip():
            raise ScenarioError(file, f"{key}.xml", "one XML element to insert (op = 'insert')", pt["xml"],
                                has_got=True)
        try:
            el = ET.fromstring(pt["xml"])
        except ET.ParseError as exc:
            raise ScenarioError(file, f"{key}.xml", f"one well-formed XML element ({exc})", pt["xml"]) from None
        for sub in el.iter("property"):   # a JSBSim property the derived model declares
            check_property_name((sub.text or "").strip(), file, f"{key}.xml")


def _check_speed(trim, file, key):
    given = [k for k in ("mach", "vcas_mps", "vtas_mps") if trim[k] > 0.0]
    if len(given) != 1:
        raise ScenarioError(file, key, "exactly one airspeed > 0: mach, vcas_mps or vtas_mps", given, has_got=True)


def describe_condition(ac):
    """The trim condition in words, e.g. ``"global5000 at 9144 m (30000 ft), Mach 0.78, heading 0 rad"``."""
    t = ac["trim"]
    if t["mach"] > 0:
        speed = f"Mach {t['mach']:g}"
    elif t["vcas_mps"] > 0:
        speed = f"{t['vcas_mps']:g} m/s CAS ({t['vcas_mps'] * KT_PER_MPS:.0f} KCAS)"
    else:
        speed = f"{t['vtas_mps']:g} m/s TAS ({t['vtas_mps'] * KT_PER_MPS:.0f} KTAS)"
    return (f"{ac['model']} at {t['altitude_m']:g} m ({t['altitude_m'] * FT_PER_M:.0f} ft), {speed}, "
            f"heading {t['heading_rad']:g} rad, gamma {t['gamma_rad']:g} rad, gear {'up' if t['gear_up'] else 'down'}")
