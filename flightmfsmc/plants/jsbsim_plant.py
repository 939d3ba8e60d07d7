"""The JSBSim nonlinear aircraft as a plant, and the JSBSim calls behind its linearization.

Owns everything that touches the ``jsbsim`` package (the only module of the
package allowed to import it, lazily, so ``import flightmfsmc`` neither needs
nor loads it): the JSBSim aircraft files (``[jsbsim]`` table, see
``aircraft/global5000.toml``), the validation of JSBSim property names before
they reach JSBSim, building a fresh trimmed ``FGFDMExec`` for every reset (gear
up, engines running, full trim, augmentation switched off), :class:`JSBSimPlant`
(controller increments on top of the trim commands, sign flips at the
boundary, outputs in SI units read through cached property nodes, safety
limits raised as :class:`~flightmfsmc.errors.PlantLimit`) and
:func:`jsbsim_linearization` (``jsbsim.FGLinearization`` at the trim point).
It must not know about controllers, command filters or scenario files beyond
its ``[plant]`` table, and it never writes into the installed jsbsim package
(JSBSim output goes to a temporary or user-given directory).
"""
from __future__ import annotations

import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from ..errors import PlantLimit, ScenarioError
from ..textfiles import read_toml_file
from ..schema import Field, ListOf, MapOf, validate

# Units: inside, SI and radians.  JSBSim commands are normalized (-1..1), so the plant inputs
# are dimensionless increments on the trim commands (da_nd, dr_nd): a surface angle in radians
# would not be honest, as a model's command-to-angle map may have kinks (c172p aileron:
# +15/-20 deg).  Feet and knots appear only at the JSBSim boundary (initial conditions).
__all__ = ["FT_PER_M", "KT_PER_MPS", "PROPERTY_NAME_RE", "PROPERTY_NAME_RULE", "is_property_name",
           "check_property_name", "PATCH_OPS", "PATCH_PATH_RE", "PATCH_PATH_RULE", "DERIVED_MANIFEST",
           "DERIVE_FORMAT", "AIRCRAFT_SCHEMA", "load_aircraft", "aircraft_from_table", "describe_condition",
           "derive_model", "new_trimmed_fdm", "trim_values", "jsbsim_linearization", "LINEARIZATION_TIMEOUT_S",
           "guarded_linearization", "linearization_worker_main", "lateral_model", "JSBSimPlant", "SCHEMA",
           "from_config", "plant_for"]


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

# JSBSim's linearization names the command inputs and states; these map them to properties.
_LIN_INPUT_OF = {"fcs/throttle-cmd-norm": "ThtlCmd", "fcs/aileron-cmd-norm": "DaCmd",
                 "fcs/elevator-cmd-norm": "DeCmd", "fcs/rudder-cmd-norm": "DrCmd"}
_LIN_STATE_OF = {"aero/beta-rad": "Beta", "velocities/p-rad_sec": "P", "velocities/r-rad_sec": "R",
                 "attitude/phi-rad": "Phi"}
_LIN_RATE_OF = {"accelerations/pdot-rad_sec2": "P", "accelerations/rdot-rad_sec2": "R"}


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


# ---------------------------------------------------------------- aircraft files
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
DERIVED_MANIFEST = "DERIVED.json"
DERIVE_FORMAT = 2   # part of a derived copy's hash: bump when derive_model writes copies differently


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


# ---------------------------------------------------------------- JSBSim boundary
def _jsbsim():
    """Import jsbsim (lazily), with its console output silenced before the first instance."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    return jsbsim


_LOGGER_CLASS = None


def _capture_logger():
    """A ``jsbsim.FGLogger`` that keeps JSBSim's messages (errors, warnings) instead of printing them."""
    global _LOGGER_CLASS
    jsbsim = _jsbsim()
    if _LOGGER_CLASS is None:
        class CaptureLogger(jsbsim.FGLogger):
            def __init__(self):
                super().__init__()
                self.records, self._cur = [], []

            def set_level(self, level):
                self._cur = []

            def file_location(self, filename, line):
                self._cur.append(f"[{Path(filename).name}:{line}] ")

            def message(self, message):
                self._cur.append(message)

            def format(self, format):
                pass

            def flush(self):
                text = "".join(self._cur).strip()
                self._cur = []
                if text:
                    self.records.append(" ".join(text.split()))

        _LOGGER_CLASS = CaptureLogger
    return _LOGGER_CLASS()


class _Captured:
    """Context manager: JSBSim messages go to a list (``.records``) while inside."""

    def __enter__(self):
        jsbsim = _jsbsim()
        self._previous = jsbsim.get_logger()
        self.logger = _capture_logger()
        jsbsim.set_logger(self.logger)
        return self

    def __exit__(self, *exc):
        _jsbsim().set_logger(self._previous)
        return False

    @property
    def records(self):
        return self.logger.records

    def said(self, default="nothing"):
        return "; ".join(self.records[-6:]) or default


def _has(fdm, name):
    """``hasNode`` for a name already checked by :func:`check_property_name`."""
    return bool(fdm.get_property_manager().hasNode(name))


def derive_model(ac, work_dir):
    """Derive the patched copy of ``ac``'s model (``[[jsbsim.patch]]``) in ``work_dir``; return its record.

    The model's folder ``jsbsim.get_default_root_dir()/aircraft/<model>/`` is
    copied to ``work_dir/jsbsim-derived-<hash>/<model>/`` (its own files, e.g. a
    ``Systems/`` folder, keep working; engines and shared systems still come
    from the installed package, as JSBSim's engine and systems paths are left
    alone) and the edits are applied to ``<model>.xml`` with
    ``xml.etree.ElementTree`` (comments are dropped).  Point JSBSim at the copy
    with ``fdm.set_aircraft_path(record["aircraft_path"])`` before
    ``load_model``.  Nothing is written into the installed package.  The hash
    covers every file of the model folder, the edits, the jsbsim version and
    :data:`DERIVE_FORMAT`, so a later reset with the same directory reuses the
    copy (the record is kept in ``DERIVED.json`` beside the derived XML; its
    paths are those of where the copy is now, and a copy whose XML no longer
    has the recorded SHA-256 is derived again).

    Parameters
    ----------
    ac : dict
        Validated aircraft (:func:`load_aircraft`) with a non-empty ``patch`` list.
    work_dir : str or Path
        The plant's output (working) directory (made absolute: JSBSim resolves
        relative paths against its own root, inside the package).

    Returns
    -------
    dict
        ``model``, ``source`` (installed XML), ``source_sha256``, ``derived``
        (derived XML), ``derived_sha256``, ``aircraft_path`` (for ``set_aircraft_path``),
        ``patches`` (each edit with ``matched``, the number of elements it
        removed or 1 for an insert), ``jsbsim_version``.

    Raises
    ------
    ScenarioError
        The model has no XML in the package, or an edit matches no element
        (an upstream change of the model must not leave the augmentation on
        silently), or an insert matches more than one.
    """
    import hashlib
    import json
    import shutil
    import xml.etree.ElementTree as ET

    jsbsim = _jsbsim()
    file, model = ac.get("path"), ac["model"]
    src_dir = Path(jsbsim.get_default_root_dir()) / "aircraft" / model
    src_xml = src_dir / f"{model}.xml"
    if not src_xml.is_file():
        raise ScenarioError(file, "jsbsim.model", f"a JSBSim model with an XML file {src_xml} to derive the "
                            "patched copy from ([[jsbsim.patch]])", model)
    source = src_xml.read_bytes()
    patches = [{k: pt[k] for k in ("op", "path", "xml", "doc")} for pt in ac["patch"]]
    version = getattr(jsbsim, "__version__", "")
    # the copy's name hashes everything it is made of: every file of the model folder, the edits, the
    # jsbsim version and this function's format; a cached copy whose XML no longer hashes as recorded
    # is made again
    h = hashlib.sha256(json.dumps({"format": DERIVE_FORMAT, "jsbsim": version, "patches": patches},
                                  sort_keys=True).encode())
    for f in sorted(q for q in src_dir.rglob("*") if q.is_file()):
        h.update(f.relative_to(src_dir).as_posix().encode() + b"\0" + f.read_bytes())
    digest = h.hexdigest()[:16]
    work_dir = Path(work_dir).resolve()   # JSBSim resolves relative paths against its own root
    final = work_dir / f"jsbsim-derived-{digest}"
    manifest = final / model / DERIVED_MANIFEST
    if manifest.is_file():   # derived by an earlier reset into the same directory (it may have moved since)
        record = json.loads(manifest.read_text())
        record.update(derived=str(final / model / src_xml.name), aircraft_path=str(final))
        xml_now = final / model / src_xml.name
        if xml_now.is_file() and hashlib.sha256(xml_now.read_bytes()).hexdigest() == record.get("derived_sha256"):
            return record
        shutil.rmtree(final, ignore_errors=True)   # edited or damaged since: derive it again

    root = ET.fromstring(source)
    name = src_xml.name
    done = []
    for i, pt in enumerate(patches):
        key = f"jsbsim.patch[{i}]"
        steps = pt["path"].split("/")
        if pt["op"] == "remove":
            parent_path = "/".join(steps[:-1]) or "."
            hits = [(par, el) for par in root.findall(parent_path) for el in par.findall(steps[-1])]
            for par, el in hits:
                par.remove(el)
        else:
            hits = [root] if pt["path"] == "." else root.findall(pt["path"])
            if len(hits) > 1:
                raise ScenarioError(file, f"{key}.path", f"a path matching exactly one element of {name} for an "
                                    f"insert (patch {key} matched {len(hits)}: add an [@name='...'] predicate)",
                                    pt["path"])
            if hits:
                hits[0].append(ET.fromstring(pt["xml"]))
        if not hits:
            raise ScenarioError(file, f"{key}.path", f"a path matching an element of {name}: patch {key} "
                                f"({pt['op']} {pt['path']!r}) matched no element in {name} (installed {src_xml}); "
                                "has the model changed upstream? Its edit would silently not happen", pt["path"])
        done.append({**pt, "matched": len(hits)})
    ET.register_namespace("xsi", "http://www.w3.org/2001/XMLSchema-instance")
    derived_xml = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    record = {"model": model, "source": str(src_xml), "source_sha256": hashlib.sha256(source).hexdigest(),
              "derived": str(final / model / name), "derived_sha256": hashlib.sha256(derived_xml).hexdigest(),
              "aircraft_path": str(final), "patches": done, "jsbsim_version": version}
    # build beside the final folder and rename it into place: a reader never sees a half-written copy
    work_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".derive-", dir=work_dir))
    try:
        shutil.copytree(src_dir, tmp / model)
        (tmp / model / name).write_bytes(derived_xml)
        (tmp / model / DERIVED_MANIFEST).write_text(json.dumps(record, indent=2) + "\n")
        try:
            os.rename(tmp, final)
        except OSError:
            if not manifest.is_file():   # not a concurrent derivation of the same copy
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return record


def new_trimmed_fdm(ac, dt, output_dir, jsbsim_output=False):
    """Build a fresh ``FGFDMExec`` for aircraft ``ac``, set up and trimmed.

    The recipe measured on jsbsim 1.3.3: debug off, ``set_dt`` before
    ``load_model``, output directed to ``output_dir`` (and disabled unless
    ``jsbsim_output``), the model loaded from its derived copy in
    ``output_dir`` when the aircraft has ``[[jsbsim.patch]]`` edits
    (:func:`derive_model`; the record goes to ``ac["derived"]``, ``None``
    for the model as shipped), every configured property checked to exist, the
    ``[[jsbsim.set]]`` properties written, the initial conditions set in the
    order altitude, airspeed, beta/gamma/phi, heading, then ``run_ic``, gear up,
    engines running and ``do_trim(1)``.

    Parameters
    ----------
    ac : dict
        Validated aircraft (:func:`load_aircraft`).
    dt : float
        JSBSim step (s).
    output_dir : str or Path
        Where JSBSim may write its output files.
    jsbsim_output : bool
        Keep the model's own ``<output>`` directives enabled.

    Returns
    -------
    jsbsim.FGFDMExec

    Raises
    ------
    ScenarioError
        Unknown model, a configured property the model does not have, or a
        trim failure (the message names the aircraft, the condition and what
        JSBSim said).
    """
    jsbsim = _jsbsim()
    file = ac.get("path")
    with _Captured() as log:
        derived = derive_model(ac, output_dir) if ac.get("patch") else None
        ac["derived"] = derived   # what was derived and how (None: the installed model as shipped)
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.set_output_path(str(output_dir))
        fdm.set_dt(float(dt))
        blame, copy_note = "jsbsim.trim", ""
        if derived is not None:
            fdm.set_aircraft_path(derived["aircraft_path"])
            blame = "jsbsim.patch"
            copy_note = (f" (the model is the derived copy {derived['derived']} made by jsbsim.patch[0.."
                         f"{len(derived['patches']) - 1}]: check those edits)")
        try:
            loaded, raised = fdm.load_model(ac["model"]), ""
        except Exception as exc:  # noqa: BLE001  (jsbsim's own exception types, e.g. on a bad inserted element)
            loaded, raised = False, f"load_model raised {type(exc).__name__}: {exc}; "
        if not loaded:
            if derived is not None:
                raise ScenarioError(file, "jsbsim.patch", f"edits after which JSBSim still loads the model"
                                    f"{copy_note}; {raised}JSBSim said: {log.said()}", ac["model"])
            raise ScenarioError(file, "jsbsim.model", "a JSBSim model shipped with the jsbsim package "
                                f"(a folder of {Path(jsbsim.get_default_root_dir()) / 'aircraft'}); {raised}"
                                f"JSBSim said: {log.said()}", ac["model"])
        if not jsbsim_output:
            fdm.disable_output()
        _check_properties_exist(fdm, ac, file)
        for s in ac["set"]:
            fdm[s["property"]] = s["value"]
        t = ac["trim"]
        fdm["ic/h-sl-ft"] = t["altitude_m"] * FT_PER_M
        if t["mach"] > 0:
            fdm["ic/mach"] = t["mach"]
        elif t["vcas_mps"] > 0:
            fdm["ic/vc-kts"] = t["vcas_mps"] * KT_PER_MPS
        else:
            fdm["ic/vt-fps"] = t["vtas_mps"] * FT_PER_M
        fdm["ic/beta-rad"] = 0.0
        fdm["ic/gamma-rad"] = t["gamma_rad"]
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/psi-true-rad"] = t["heading_rad"]  # last: setting beta with IC airspeed 0 resets the heading
        try:
            ic_ok, said = fdm.run_ic(), ""
        except Exception as exc:  # noqa: BLE001  (e.g. a property an inserted element names does not exist)
            ic_ok, said = False, f"{type(exc).__name__}: {exc}; "
        if not ic_ok:
            raise ScenarioError(file, blame, f"initial conditions JSBSim accepts ({describe_condition(ac)})"
                                f"{copy_note}; JSBSim said: {said}{log.said()}")
        if t["gear_up"]:
            fdm["gear/gear-cmd-norm"] = 0.0
        fdm["propulsion/set-running"] = -1
        try:
            fdm.do_trim(1)
        except jsbsim.TrimFailureError as exc:
            raise ScenarioError(file, "jsbsim.trim", f"a condition JSBSim can trim (full trim, do_trim(1)): "
                                f"{describe_condition(ac)} failed with '{exc}'{copy_note}; JSBSim said: "
                                f"{log.said()}") from None
        except Exception as exc:  # noqa: BLE001  (jsbsim's other exception types)
            raise ScenarioError(file, blame, f"a model JSBSim can trim ({describe_condition(ac)}){copy_note}; "
                                f"do_trim(1) raised {type(exc).__name__}: {exc}; JSBSim said: {log.said()}") from None
    return fdm


def _check_properties_exist(fdm, ac, file):
    """Every configured property must exist on the loaded model: writing a mistyped one would create it."""
    wanted = [(f"jsbsim.inputs.{n}.cmd_property", i["cmd_property"]) for n, i in ac["inputs"].items()]
    wanted += [(f"jsbsim.outputs.{n}.property", o["property"]) for n, o in ac["outputs"].items()]
    wanted += [(f"jsbsim.set[{i}].property", s["property"]) for i, s in enumerate(ac["set"])]
    wanted += [(f"jsbsim.limits.{k}", ac["limits"][k])
               for k in ("altitude_property", "load_factor_property", "bank_property")]
    for key, name in wanted:
        check_property_name(name, file, key)  # never pass an unchecked name to JSBSim
        if not _has(fdm, name):
            raise ScenarioError(file, key, f"a property of JSBSim model '{ac['model']}' (it has none of this name; "
                                "writing it would silently create it)", name)


def trim_values(fdm, ac):
    """Trim point of a trimmed instance, in SI units and normalized commands.

    Returns
    -------
    dict
        ``commands`` (command property -> trim value, normalized), and
        ``alpha_rad``, ``theta_rad``, ``vtas_mps``, ``mach``, ``altitude_m``,
        ``pitch_trim_nd``, ``throttle_nd`` (first engine).
    """
    out = {"commands": {i["cmd_property"]: float(fdm[i["cmd_property"]]) for i in ac["inputs"].values()}}
    for key, prop, scale in (("alpha_rad", "aero/alpha-rad", 1.0), ("theta_rad", "attitude/theta-rad", 1.0),
                             ("vtas_mps", "velocities/vt-fps", 0.3048), ("mach", "velocities/mach", 1.0),
                             ("altitude_m", "position/h-sl-meters", 1.0),
                             ("pitch_trim_nd", "fcs/pitch-trim-cmd-norm", 1.0),
                             ("throttle_nd", "fcs/throttle-cmd-norm[0]", 1.0)):
        out[key] = float(fdm[prop]) * scale if _has(fdm, prop) else math.nan
    return out


def jsbsim_linearization(ac, dt=1.0 / 120.0):
    """JSBSim's own linearization (``jsbsim.FGLinearization``) at the trim point of ``ac``.

    Built on a throw-away trimmed instance (the linearization leaves its dt at
    0; it is set back all the same).  Matrices are in JSBSim's units and sign
    conventions (commands normalized, no sign flips).

    Parameters
    ----------
    ac : dict or str or Path
        Validated aircraft, or the path of its file.
    dt : float
        JSBSim step (s) used while trimming.

    Returns
    -------
    dict
        ``A, B, C, D`` (ndarrays), ``x_names, x_units, u_names, u_units,
        y_names, y_units`` (lists of str), ``x0, u0`` (ndarrays), ``trim``
        (:func:`trim_values`), ``condition`` (str), ``aircraft`` (the
        validated aircraft dict) and ``derived`` (:func:`derive_model`'s record
        of the throw-away copy, already removed; ``None`` without patches).
    """
    if not isinstance(ac, dict):
        ac = load_aircraft(ac)
    jsbsim = _jsbsim()
    with tempfile.TemporaryDirectory(prefix="flightmfsmc-jsbsim-") as tmp:
        work = dict(ac)   # its "derived" record points into tmp: keep it off the caller's aircraft (a plant's)
        fdm = new_trimmed_fdm(work, dt, tmp)
        trim = trim_values(fdm, ac)
        with _Captured():
            lin = jsbsim.FGLinearization(fdm)
        fdm.set_dt(float(dt))
        out = {"A": np.array(lin.system_matrix, dtype=float), "B": np.array(lin.input_matrix, dtype=float),
               "C": np.array(lin.output_matrix, dtype=float), "D": np.array(lin.feedforward_matrix, dtype=float),
               "x_names": list(lin.x_names), "x_units": list(lin.x_units), "u_names": list(lin.u_names),
               "u_units": list(lin.u_units), "y_names": list(lin.y_names), "y_units": list(lin.y_units),
               "x0": np.array(lin.x0, dtype=float), "u0": np.array(lin.u0, dtype=float), "trim": trim,
               "condition": describe_condition(ac), "aircraft": ac, "derived": work.get("derived")}
        del lin, fdm
    return out


#: seconds a linearization may take in its child process before it is given up (FGLinearization can hang,
#: e.g. at a trim point that is not an equilibrium, and it holds the GIL, so it cannot be interrupted in-process)
LINEARIZATION_TIMEOUT_S = 30.0
_LINEARIZATIONS = {}     # (aircraft, dt) -> linearization dict, per process


def _linearization_key(ac, dt):
    import json

    return json.dumps({k: v for k, v in ac.items() if k != "derived"}, sort_keys=True, default=str), float(dt)


def guarded_linearization(ac, dt=1.0 / 120.0, timeout_s=None):
    """:func:`jsbsim_linearization` in a child process with a time limit, cached per process.

    Raises
    ------
    ValueError
        The linearization failed or did not finish in ``timeout_s`` (default
        :data:`LINEARIZATION_TIMEOUT_S`); the message says which.
    """
    import json
    import subprocess
    import sys

    key = _linearization_key(ac, dt)
    if key in _LINEARIZATIONS:
        hit = _LINEARIZATIONS[key]
        if isinstance(hit, ValueError):
            raise ValueError(str(hit))    # a failure is remembered too: it would take as long again
        return hit
    timeout = LINEARIZATION_TIMEOUT_S if timeout_s is None else timeout_s
    job = json.dumps({"aircraft": {k: v for k, v in ac.items() if k != "derived"}, "dt": float(dt)}, default=str)
    code = "from flightmfsmc.plants.jsbsim_plant import linearization_worker_main as m; m()"
    try:
        r = subprocess.run([sys.executable, "-c", code], input=job, capture_output=True, text=True, timeout=timeout,
                           env=dict(os.environ, JSBSIM_DEBUG="0"))
    except subprocess.TimeoutExpired:
        err = ValueError(f"JSBSim's linearization of {ac['model']} did not finish in {timeout:g} s (FGLinearization "
                         "can hang at a trim point that is not an equilibrium)")
        _LINEARIZATIONS[key] = err
        raise err from None
    if r.returncode != 0 or not r.stdout.strip():
        last = (r.stderr.strip().splitlines() or ["no message"])[-1]
        err = ValueError(f"JSBSim's linearization of {ac['model']} failed (exit code {r.returncode}): {last}")
        _LINEARIZATIONS[key] = err
        raise err
    d = json.loads(r.stdout)
    for k in ("A", "B", "C", "D", "x0", "u0"):
        d[k] = np.array(d[k], dtype=float)
    d["aircraft"] = ac
    _LINEARIZATIONS[key] = d
    return d


def linearization_worker_main():
    """Child-process side of :func:`guarded_linearization`: a JSON job on stdin, the matrices on stdout."""
    import json
    import sys

    job = json.loads(sys.stdin.read())
    d = jsbsim_linearization(job["aircraft"], job["dt"])
    out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items() if k not in ("aircraft",)}
    sys.stdout.write(json.dumps(out, default=str))


def lateral_model(lin, ac=None):
    """Lateral-directional model (beta, p, r, phi; the aircraft's lateral inputs) from :func:`jsbsim_linearization`.

    Inputs and outputs are in the plant's conventions: each input column of
    ``B`` is multiplied by the input's ``sign``, so the model and
    :class:`JSBSimPlant` see the same sign; output names are the aircraft's
    names for the properties (standard names where it has none).

    Returns
    -------
    dict
        ``A`` (4 x 4), ``B`` (4 x m), ``C`` (6 x 4), ``D`` (6 x m), ``states``,
        ``inputs``, ``outputs`` (names with units), ``signs`` (per input).
    """
    ac = ac or lin["aircraft"]
    names = {o["property"]: n for n, o in ac["outputs"].items() if o["scale"] == 1.0}
    std = {"aero/beta-rad": "beta_rad", "velocities/p-rad_sec": "p_radps", "velocities/r-rad_sec": "r_radps",
           "attitude/phi-rad": "phi_rad", "accelerations/pdot-rad_sec2": "pdot_radps2",
           "accelerations/rdot-rad_sec2": "rdot_radps2"}
    props = ["aero/beta-rad", "velocities/p-rad_sec", "velocities/r-rad_sec", "attitude/phi-rad"]
    xi = [lin["x_names"].index(_LIN_STATE_OF[p]) for p in props]
    inputs, ui, signs = [], [], []
    for name, inp in ac["inputs"].items():
        u = _LIN_INPUT_OF.get(inp["cmd_property"])
        if u in ("DaCmd", "DrCmd"):
            inputs.append(name)
            ui.append(lin["u_names"].index(u))
            signs.append(inp["sign"])
    if not inputs:
        raise ValueError(f"aircraft {ac['model']} has no aileron or rudder input to linearize")
    A = lin["A"][np.ix_(xi, xi)]
    B = lin["B"][np.ix_(xi, ui)] * np.array(signs)
    C = np.vstack([np.eye(4), A[1:3]])
    D = np.vstack([np.zeros((4, len(ui))), B[1:3]])
    outputs = [names.get(p, std[p]) for p in props + ["accelerations/pdot-rad_sec2", "accelerations/rdot-rad_sec2"]]
    return {"A": A, "B": B, "C": C, "D": D, "states": [names.get(p, std[p]) for p in props], "inputs": inputs,
            "outputs": outputs, "signs": signs}


# ---------------------------------------------------------------- the plant
class JSBSimPlant:
    """A trimmed JSBSim aircraft on the Plant protocol.

    ``step(d)`` writes ``trim + sign * d`` (clipped to ``[cmd_min, cmd_max]``)
    to each input's JSBSim command property, runs JSBSim ``substeps`` times at
    ``dt / substeps`` and returns the configured outputs (SI units) read through
    cached property nodes.  An input held over the step shows in the
    accelerations (``pdot``) at the end of that step and in the rates (``p``)
    one step later (JSBSim integrates the rates rectangularly:
    ``p[k+1] = p[k] + dt pdot[k]`` with one substep).  Every ``reset`` builds a
    fresh ``FGFDMExec`` (``reset_to_initial_conditions`` is not deterministic,
    a second ``load_model`` crashes), so two runs are bit-identical.

    Parameters
    ----------
    aircraft : dict or str or Path
        Validated aircraft (:func:`load_aircraft`) or its file.
    dt : float
        Plant step (s).
    substeps : int
        JSBSim steps per plant step (JSBSim runs at ``substeps / dt`` Hz).
    output_dir : str or Path, optional
        Directory for JSBSim's own output files; when given, the model's
        ``<output>`` directives stay enabled.  Default: a temporary directory
        removed with the plant, output disabled.

    Attributes
    ----------
    trim : dict
        Trim point of the last reset (:func:`trim_values`).
    gains_time_varying : bool
        ``False``: :meth:`input_gain` is the effectiveness at the trim point.
    """

    def __init__(self, aircraft, dt, substeps=1, output_dir=None):
        if not (isinstance(substeps, int) and not isinstance(substeps, bool) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.aircraft = aircraft if isinstance(aircraft, dict) else load_aircraft(aircraft)
        ac = self.aircraft
        self.name = f"jsbsim:{ac['model']}"
        self.source = ac["source"]
        self.model_file = ac.get("path")
        self.dt = float(dt)
        self.substeps = substeps
        self.jsbsim_dt = self.dt / substeps
        self.input_names = tuple(ac["inputs"])
        self.output_names = tuple(ac["outputs"])
        # JSBSim's own rigid-body state (the names of its linearization, in SI)
        self.state_names = ("vt_mps", "alpha_rad", "theta_rad", "q_radps", "beta_rad", "phi_rad", "p_radps",
                            "psi_rad", "r_radps", "lat_rad", "lon_rad", "h_m")
        self.gains_time_varying = False
        self.condition = describe_condition(ac)
        if output_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="flightmfsmc-jsbsim-")
            self.output_dir, self.jsbsim_output = self._tmp.name, False
        else:
            self._tmp = None
            # absolute: JSBSim resolves a relative output path against its own root (inside the package)
            self.output_dir, self.jsbsim_output = str(Path(output_dir).resolve()), True
            Path(self.output_dir).mkdir(parents=True, exist_ok=True)
        self._gains = None
        lim = ac["limits"]
        self._floor, self._nmax, self._nmin = lim["altitude_floor_m"], lim["max_load_factor"], lim["min_load_factor"]
        self._bank = lim["max_bank_rad"]
        self.fdm = None
        self.turbulence = None
        self.reset()  # builds and trims once: a bad aircraft fails when the scenario is built

    #: JSBSim properties of the built-in turbulence (checked with hasNode on jsbsim 1.3.3)
    TURBULENCE_PROPERTIES = ("atmosphere/turb-type", "atmosphere/turbulence/milspec/severity",
                             "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps")
    #: the model's random seeds: FGFDMExec's generator and the turbulence's own (FGWinds)
    SEED_PROPERTIES = ("simulation/randomseed", "atmosphere/randomseed")
    #: gust outputs added with turbulence (the NED east component is the body lateral gust at heading 0, wings level)
    TURBULENCE_OUTPUTS = {"vgust_mps": {"property": "atmosphere/turb-east-fps", "scale": 0.3048,
                                        "doc": "turbulence velocity, NED east component"},
                          "pgust_radps": {"property": "atmosphere/p-turb-rad_sec", "scale": 1.0,
                                          "doc": "turbulence roll rate (body axes)"}}

    def set_turbulence(self, severity_index, windspeed_20ft_fps, turb_type=3, name=""):
        """Fly every run from the next ``reset`` on in JSBSim's own MIL-spec turbulence.

        After trimming (in calm air), ``reset(seed)`` writes ``seed`` to the
        model's random-seed properties (:data:`SEED_PROPERTIES`), then
        ``atmosphere/turb-type = turb_type`` (3: MIL-HDBK-1797 Dryden, 4: its
        Tustin form), the wind at 20 ft and the severity (probability-of-
        exceedance curve of MIL-F-8785C figure 7, 0 off .. 7).  The gusts are
        logged as the outputs ``vgust_mps`` and ``pgust_radps``.

        Parameters
        ----------
        severity_index : int
            ``atmosphere/turbulence/milspec/severity`` (3 light, 4 moderate, 6 severe).
        windspeed_20ft_fps : float
            Wind at 20 ft above ground (ft/s), for the low-altitude intensities.
        turb_type : int
            ``atmosphere/turb-type``.
        name : str
            Severity name, for logs.
        """
        if not (isinstance(severity_index, int) and 0 <= severity_index <= 7):
            raise ValueError(f"severity_index must be an integer 0..7, got {severity_index!r}")
        if turb_type not in (3, 4):
            raise ValueError(f"turb_type must be 3 (milspec) or 4 (tustin), got {turb_type!r}")
        for prop in self.TURBULENCE_PROPERTIES + tuple(o["property"] for o in self.TURBULENCE_OUTPUTS.values()):
            if not _has(self.fdm, prop):
                raise ValueError(f"{self.name}: JSBSim has no property {prop} (turbulence needs it)")
        self.turbulence = {"severity_index": severity_index, "windspeed_20ft_fps": float(windspeed_20ft_fps),
                           "turb_type": turb_type, "name": name}
        for out, spec in self.TURBULENCE_OUTPUTS.items():
            self.aircraft["outputs"].setdefault(out, dict(spec))
        self.output_names = tuple(self.aircraft["outputs"])
        self.reset()

    def reset(self, seed=None):
        """Build a fresh trimmed JSBSim instance; return the outputs at the trim point (``t = 0``).

        With :meth:`set_turbulence`, ``seed`` (``None``: 0) seeds the model's
        random generators and the turbulence starts after the trim.
        """
        ac = self.aircraft
        # release the previous instance first (its bound methods would keep it alive during the new build)
        self.fdm = self._run = self._setters = self._read_nodes = None
        self._in_nodes = self._out_nodes = self._h_node = self._n_node = self._phi_node = None
        fdm = new_trimmed_fdm(ac, self.jsbsim_dt, self.output_dir, self.jsbsim_output)
        self.fdm = fdm
        self.trim = trim_values(fdm, ac)
        turb = self.turbulence
        if turb is not None:   # after the trim, which is flown in calm air
            seed = 0 if seed is None else int(seed) % 2 ** 31
            for prop in self.SEED_PROPERTIES:
                if _has(fdm, prop):
                    fdm[prop] = seed
            fdm["atmosphere/turb-type"] = turb["turb_type"]
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = turb["windspeed_20ft_fps"]
            fdm["atmosphere/turbulence/milspec/severity"] = turb["severity_index"]
        pm = fdm.get_property_manager()
        self._in_nodes = [pm.get_node(i["cmd_property"]) for i in ac["inputs"].values()]
        self._in_trim = [self.trim["commands"][i["cmd_property"]] for i in ac["inputs"].values()]
        self._in_sign = [i["sign"] for i in ac["inputs"].values()]
        self._in_lo = [i["cmd_min"] for i in ac["inputs"].values()]
        self._in_hi = [i["cmd_max"] for i in ac["inputs"].values()]
        self._out_nodes = [pm.get_node(o["property"]) for o in ac["outputs"].values()]
        self._out_scale = [o["scale"] for o in ac["outputs"].values()]
        lim = ac["limits"]
        self._h_node = pm.get_node(lim["altitude_property"])
        self._n_node = pm.get_node(lim["load_factor_property"])
        self._phi_node = pm.get_node(lim["bank_property"])
        # looked up once: step() runs at every plant step.  The outputs and the three limit
        # properties are read in one C-level map of the unbound getter over their nodes (measured
        # 0.4 us for 11 nodes against 1.1 us for a list comprehension of bound methods); only the
        # outputs with a scale other than 1 are multiplied afterwards.
        self._setters = tuple(zip([n.set_double_value for n in self._in_nodes], self._in_trim, self._in_sign,
                                  self._in_lo, self._in_hi, self.input_names))
        self._get = type(self._h_node).get_double_value
        self._read_nodes = tuple(self._out_nodes) + (self._h_node, self._n_node, self._phi_node)
        self._scaled = tuple((i, s) for i, s in enumerate(self._out_scale) if s != 1.0)
        self._run = fdm.run
        self.k = 0
        self.t = 0.0
        return self._read()

    def _read(self):
        y = list(map(self._get, self._out_nodes))
        for i, s in self._scaled:
            y[i] *= s
        return y

    def step(self, d):
        """Hold the input increments ``d`` over one step; return the outputs at its end.

        Raises
        ------
        PlantLimit
            A non-finite input or output, JSBSim refusing to run, or the
            altitude floor, a load-factor or the bank limit crossed.
        """
        for (put, trim, sign, lo, hi, name), v in zip(self._setters, d):
            c = trim + sign * v
            if not lo <= c <= hi:
                if not math.isfinite(c):
                    raise PlantLimit(f"{self.name}: input {name} = {v!r} is not finite", self.t)
                c = lo if c < lo else hi
            put(c)
        run = self._run
        for _ in range(self.substeps):
            if not run():
                raise PlantLimit(f"{self.name}: JSBSim stopped running (run() returned False)", self.t)
        self.k += 1
        self.t = t = self.k * self.dt
        y = list(map(self._get, self._read_nodes))
        phi = y.pop()
        n = y.pop()
        h = y.pop()
        for i, s in self._scaled:
            y[i] *= s
        if not (math.isfinite(sum(y)) and h >= self._floor and self._nmin <= n <= self._nmax
                and abs(phi) <= self._bank):
            self._limit(y, h, n, phi, t)
        return y

    def _limit(self, y, h, n, phi, t):
        when = f"(end of the step, plant time {t:.4f} s)"
        for name, v in zip(self.output_names, y):
            if not math.isfinite(v):
                raise PlantLimit(f"{self.name}: output {name} = {v!r} is not finite {when}", t)
        for what, v in (("altitude", h), ("load factor", n), ("bank angle", phi)):
            if not math.isfinite(v):
                raise PlantLimit(f"{self.name}: {what} = {v!r} is not finite {when}", t)
        if h < self._floor:
            raise PlantLimit(f"{self.name}: altitude {h:.3f} m below the floor {self._floor:g} m {when}", t)
        if n > self._nmax:
            raise PlantLimit(f"{self.name}: load factor {n:.4f} g above the limit {self._nmax:g} g {when}", t)
        if n < self._nmin:
            raise PlantLimit(f"{self.name}: load factor {n:.4f} g below the limit {self._nmin:g} g {when}", t)
        if abs(phi) > self._bank:
            raise PlantLimit(f"{self.name}: bank angle |phi| = {abs(phi):.4f} rad above the limit {self._bank:g} rad "
                             f"{when}", t)
        # otherwise only the sum of the outputs overflowed: no limit is crossed

    def input_travel(self):
        """Travel of each input from the trim point: ``min(cmd_max - trim, trim - cmd_min)`` (normalized).

        The symmetric range of increments that JSBSim accepts without
        clipping at this trim point (the surface limits of the aircraft, in
        the plant's input units).
        """
        return {name: float(min(hi - trim, trim - lo))
                for name, trim, lo, hi in zip(self.input_names, self._in_trim, self._in_lo, self._in_hi)}

    def provenance(self):
        """What this plant was built from, for a run's ``meta.json``.

        Returns
        -------
        dict
            ``model``, ``aircraft_file``, ``source``, ``condition``, ``trim``
            (:func:`trim_values` of the last reset) and ``derived`` (the
            :func:`derive_model` record of the patched XML copy, ``None`` for
            the model as shipped).
        """
        ac = self.aircraft
        return {"model": ac["model"], "aircraft_file": ac.get("path"), "source": ac["source"],
                "condition": self.condition, "trim": self.trim, "derived": ac.get("derived"),
                "linearization_error": getattr(self, "linearization_error", None)}

    def linear_model(self):
        """The lateral linearization at the trim point in the plant's conventions (:func:`lateral_model`), cached."""
        if self._gains is None:
            self._gains = lateral_model(guarded_linearization(self.aircraft, self.jsbsim_dt), self.aircraft)
        return self._gains

    def input_gain(self, output, input, t=0.0):
        """Effectiveness ``d output / d input`` at the trim point, from JSBSim's linearization.

        Nonzero only for an acceleration output (``pdot``, ``rdot``) and an
        aileron or rudder input: ``B[state, input]`` in the plant's sign
        convention (rad/s^2 per unit normalized command).  Rates and angles have
        no direct feedthrough (0).  For logging the true ``b`` only: the true
        effectiveness varies with the state, this is its value at trim.
        """
        ac = self.aircraft
        out, inp = ac["outputs"][output], ac["inputs"][input]
        state = _LIN_RATE_OF.get(out["property"])
        if state is None:
            return 0.0
        try:
            lat = self.linear_model()
        except ValueError:
            return math.nan      # no linearization (it failed or hung): the true gain is unknown
        if input not in lat["inputs"]:
            return math.nan
        row = {"P": 1, "R": 2}[state]
        return float(lat["B"][row, lat["inputs"].index(input)]) * out["scale"]


# ---------------------------------------------------------------- scenario hook
SCHEMA = {
    "type": Field("str", doc="'jsbsim'"),
    "aircraft": Field("str", doc="JSBSim aircraft file ([jsbsim] table), relative to the scenario, or a shipped "
                                 "aircraft name such as 'global5000'"),
    "substeps": Field("int", 1, low=1, high=1000, doc="JSBSim steps per plant step (JSBSim dt = run.dt_s / "
                                                       "substeps)"),
    "jsbsim_output_dir": Field("str", "", doc="directory for JSBSim's own output files, relative to the scenario "
                                              "(empty: output disabled)"),
    "altitude_m": Field("float", None, doc="override of the aircraft's trim altitude (m)"),
    "mach": Field("float", None, low=0.0, low_open=True, doc="override of the trim airspeed as a Mach number"),
    "vcas_mps": Field("float", None, low=0.0, low_open=True, doc="override of the trim calibrated airspeed (m/s)"),
    "vtas_mps": Field("float", None, low=0.0, low_open=True, doc="override of the trim true airspeed (m/s)"),
    "heading_rad": Field("float", None, doc="override of the trim heading (rad)"),
}


def from_config(cfg, dt, ctx):
    """Build a :class:`JSBSimPlant` from a validated ``[plant]`` table."""
    path = ctx.resolve_aircraft(cfg["aircraft"], "plant.aircraft")
    return plant_for(load_aircraft(path), cfg, dt, ctx)


def plant_for(ac, cfg, dt, ctx):
    """A :class:`JSBSimPlant` of the validated aircraft ``ac`` with the ``[plant]`` table's overrides applied."""
    speeds = [k for k in ("mach", "vcas_mps", "vtas_mps") if cfg[k] is not None]
    if len(speeds) > 1:
        raise ScenarioError(ctx.file, f"plant.{speeds[1]}", "at most one airspeed override", speeds)
    if speeds:
        for k in ("mach", "vcas_mps", "vtas_mps"):
            ac["trim"][k] = 0.0
        ac["trim"][speeds[0]] = cfg[speeds[0]]
    for k in ("altitude_m", "heading_rad"):
        if cfg[k] is not None:
            ac["trim"][k] = cfg[k]
    out_dir = ctx.resolve(cfg["jsbsim_output_dir"]) if cfg["jsbsim_output_dir"] else None
    if out_dir is not None and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise ScenarioError(ctx.file, "plant.jsbsim_output_dir", "a directory, or a path where one can be made "
                            "(this is a file)", cfg["jsbsim_output_dir"])
    plant = JSBSimPlant(ac, dt, substeps=cfg["substeps"], output_dir=out_dir)
    try:
        plant.linear_model()  # the effectiveness for b_true, computed now rather than inside the timed run
    except ValueError as exc:
        plant.linearization_error = str(exc)   # b_true is logged as nan; model-based controllers refuse the plant
    return plant
