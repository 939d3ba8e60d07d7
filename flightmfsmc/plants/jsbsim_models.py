"""The aircraft models shipped inside the installed jsbsim package, named by their folder.

Owns what lets a researcher name a JSBSim model and nothing else: the list of
model folders, the facts read from a model's XML (wing area, weight, engine
kinds, whether it has a rolling-moment model or buoyancy), the decision
whether it is a fixed-wing aircraft this testbed can fly (with the reason
when not), the cruise conditions derived from those facts (jets at altitude
by Mach number, propeller aircraft low and slow at an airspeed from their
wing loading, gliders in a shallow descent), and the ``[jsbsim]`` aircraft
table built from them (standard command properties and outputs, limits
relative to the condition), which :mod:`flightmfsmc.plants.jsbsim_plant`
validates and flies and which :func:`aircraft_toml` writes as a file a user
can adopt.  It reads XML files only; it never imports or runs JSBSim.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ModelFacts", "aircraft_table", "aircraft_toml", "cruise_conditions", "installed_models", "jsbsim_root",
           "model_facts", "model_xml"]

LB_TO_KG = 0.45359237
FT2_TO_M2 = 0.09290304
G = 9.80665
RHO0 = 1.225          # ISA sea-level density (kg/m^3)

#: engine kinds by the root tag of an engine file
ENGINE_TAGS = {"piston_engine": "piston", "turbine_engine": "turbine", "turboprop_engine": "turboprop",
               "electric_engine": "electric", "rocket_engine": "rocket"}


def jsbsim_root():
    """The jsbsim package's data root (its ``aircraft/`` and ``engine/`` folders), or ``None`` if not installed."""
    import importlib.util

    spec = importlib.util.find_spec("jsbsim")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def model_xml(name, root=None):
    """The main XML file of model ``name`` (``aircraft/<name>/<name>.xml``), or ``None``."""
    root = root or jsbsim_root()
    if root is None or not name or "/" in name or name.startswith("."):
        return None
    p = root / "aircraft" / name / f"{name}.xml"
    return p if p.is_file() else None


def installed_models(root=None):
    """Sorted names of the model folders of the installed jsbsim package that have a main XML file."""
    root = root or jsbsim_root()
    if root is None:
        return []
    return sorted(p.name for p in (root / "aircraft").iterdir() if p.is_dir() and model_xml(p.name, root))


def _num(el, default=0.0):
    try:
        return float((el.text or "").strip())
    except (AttributeError, ValueError):
        return default


def _mass_kg(el):
    """A weight element in kilograms (``unit`` LBS by default, KG allowed)."""
    if el is None:
        return 0.0
    v = _num(el)
    return v if (el.get("unit") or "LBS").upper() == "KG" else v * LB_TO_KG


#: models that are spacecraft, known by name (their XML looks like an aircraft's)
SPACECRAFT = {"Shuttle": "a spacecraft (the Space Shuttle orbiter): re-entry glider with no cruise condition"}


@dataclass
class ModelFacts:
    """What a model's XML says about it (SI units)."""

    name: str
    wing_area_m2: float = 0.0
    wingspan_m: float = 0.0
    mass_kg: float = 0.0
    engines: list = field(default_factory=list)   # engine kinds (ENGINE_TAGS values, or 'unknown')
    has_roll_axis: bool = False
    buoyant: bool = False
    fixed_gear: bool = True
    description: str = ""

    @property
    def kind(self):
        """``"jet"``, ``"propeller"``, ``"glider"`` or ``"rocket"``."""
        if "rocket" in self.engines:
            return "rocket"
        if "turbine" in self.engines:
            return "jet"
        return "propeller" if self.engines else "glider"

    def flyable(self):
        """``(True, "")`` for a fixed-wing aircraft the testbed can trim and fly, else ``(False, reason)``."""
        if self.name in SPACECRAFT:
            return False, SPACECRAFT[self.name]
        if self.buoyant:
            return False, "lighter-than-air (buoyant forces): not a fixed-wing aircraft"
        if not self.has_roll_axis:
            return False, "no rolling-moment model (aerodynamics has no ROLL axis): not a fixed-wing aircraft"
        if self.kind == "rocket":
            return False, "rocket propulsion: no steady cruise condition"
        if not (self.wing_area_m2 > 0 and self.mass_kg > 0):
            return False, "no wing area or weight in its XML"
        return True, ""

    @property
    def wing_loading_npm2(self):
        return self.mass_kg * G / self.wing_area_m2


def _engine_kind(root, model_dir, file):
    for p in (model_dir / "Engines" / f"{file}.xml", root / "engine" / f"{file}.xml"):
        if p.is_file():
            try:
                tag = ET.parse(p).getroot().tag
            except ET.ParseError:
                return "unknown"
            return ENGINE_TAGS.get(tag, "unknown")
    return "unknown"


def model_facts(name, root=None):
    """Read :class:`ModelFacts` of model ``name``.

    Raises
    ------
    ValueError
        No such model, or its XML does not parse (the message names the file).
    """
    root = root or jsbsim_root()
    p = model_xml(name, root)
    if p is None:
        raise ValueError(f"no JSBSim model named {name!r} in the installed jsbsim package"
                         + (f" ({root / 'aircraft'})" if root else " (jsbsim is not installed)"))
    try:
        x = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{p}: not well-formed XML ({exc})") from None
    f = ModelFacts(name, description=(x.get("name") or name))
    wa = x.find("metrics/wingarea")
    if wa is not None:
        f.wing_area_m2 = _num(wa) * (1.0 if (wa.get("unit") or "FT2").upper() == "M2" else FT2_TO_M2)
    ws = x.find("metrics/wingspan")
    if ws is not None:
        f.wingspan_m = _num(ws) * (1.0 if (ws.get("unit") or "FT").upper() == "M" else 0.3048)
    mb = x.find("mass_balance")
    if mb is not None:
        f.mass_kg = _mass_kg(mb.find("emptywt")) + sum(_mass_kg(pm.find("weight")) for pm in mb.iter("pointmass"))
    prop = x.find("propulsion")
    if prop is not None:
        f.mass_kg += sum(_mass_kg(t.find("contents")) for t in prop.iter("tank"))
        f.engines = [_engine_kind(root, p.parent, e.get("file", "")) for e in prop.iter("engine")]
    f.has_roll_axis = any(a.get("name", "").upper() == "ROLL" for a in x.iter("axis"))
    f.buoyant = x.find("buoyant_forces") is not None
    f.fixed_gear = not any(c.get("retractable", "0").strip() in ("1", "RETRACT")
                           or (c.findtext("retractable") or "0").strip() == "1"     # <retractable>0</...>: fixed
                           for c in x.iter("contact"))
    return f


def _eas_from_wing_loading(facts, cl):
    return math.sqrt(2.0 * facts.wing_loading_npm2 / (RHO0 * cl))


def cruise_conditions(facts):
    """Trim conditions to try, in order, derived from the model's own data.

    Jets: Mach 0.6 at 6096 m (20 kft), then Mach 0.78 at 9144 m, then the
    wing-loading airspeed low down.  Propeller aircraft: the calibrated
    airspeed at which the weight needs a lift coefficient of 0.4 at sea-level
    density (clipped to 25-120 m/s) at 1219 m (4000 ft), then 1.25x that, then
    at 3048 m.  Gliders: the same at lift coefficient 0.6 in a 3 deg descent.

    Returns
    -------
    list of dict
        ``[jsbsim.trim]`` tables (altitude_m, one airspeed, gamma_rad, gear_up).
    """
    def trim(alt, gamma=0.0, **speed):
        t = {"altitude_m": alt, "heading_rad": 0.0, "gamma_rad": gamma, "gear_up": not facts.fixed_gear}
        t.update(speed)
        return t

    clip = lambda v: min(120.0, max(25.0, v))  # noqa: E731
    if facts.kind == "jet":
        v = clip(1.3 * _eas_from_wing_loading(facts, 0.4))
        return [trim(6096.0, mach=0.6), trim(9144.0, mach=0.78), trim(1219.2, vcas_mps=round(v, 2))]
    if facts.kind == "glider":
        v = clip(_eas_from_wing_loading(facts, 0.6))
        return [trim(1219.2, gamma=-0.0524, vcas_mps=round(v, 2)), trim(1219.2, gamma=-0.0873, vcas_mps=round(1.2 * v, 2))]
    v = clip(_eas_from_wing_loading(facts, 0.4))
    return [trim(1219.2, vcas_mps=round(v, 2)), trim(1219.2, vcas_mps=round(clip(1.25 * v), 2)),
            trim(3048.0, vcas_mps=round(v, 2))]


#: outputs every derived aircraft table logs (JSBSim property, SI scale)
STANDARD_OUTPUTS = {
    "beta_rad": ("aero/beta-rad", 1.0), "p_radps": ("velocities/p-rad_sec", 1.0),
    "r_radps": ("velocities/r-rad_sec", 1.0), "phi_rad": ("attitude/phi-rad", 1.0),
    "theta_rad": ("attitude/theta-rad", 1.0), "q_radps": ("velocities/q-rad_sec", 1.0),
    "pdot_radps2": ("accelerations/pdot-rad_sec2", 1.0), "rdot_radps2": ("accelerations/rdot-rad_sec2", 1.0),
    "betadot_radps": ("aero/betadot-rad_sec", 1.0), "h_m": ("position/h-sl-meters", 1.0),
    "nz_g": ("accelerations/Nz", 1.0), "vt_mps": ("velocities/vt-fps", 0.3048),
}


def aircraft_table(name, condition=0, root=None):
    """The ``[jsbsim]`` aircraft table of model ``name`` at its ``condition``-th derived cruise condition.

    Inputs ``da_nd`` (``fcs/aileron-cmd-norm``, +da gives +p on stock models)
    and ``dr_nd`` (``fcs/rudder-cmd-norm`` with the sign flipped so +dr gives
    +r on stock models; a model that differs is identified online by the
    zero-tuning law); outputs :data:`STANDARD_OUTPUTS`; limits: an altitude
    floor 1000 m below the condition (at least 100 m), load factor -1.5..3.5 g,
    bank 1.3 rad.

    Raises
    ------
    ValueError
        Unknown model, a model the testbed cannot fly (with the reason), or no
        such condition.
    """
    facts = model_facts(name, root)
    ok, why = facts.flyable()
    if not ok:
        raise ValueError(f"JSBSim model {name!r}: {why}")
    conds = cruise_conditions(facts)
    if not 0 <= condition < len(conds):
        raise ValueError(f"JSBSim model {name!r} has {len(conds)} derived conditions, not {condition}")
    t = dict(conds[condition])
    for k in ("mach", "vcas_mps", "vtas_mps"):
        t.setdefault(k, 0.0)
    return {
        "model": name,
        "description": f"{facts.description} (JSBSim model '{name}'), derived cruise condition {condition}",
        "source": f"JSBSim model '{name}' shipped with the jsbsim package; condition derived by flightmfsmc from "
                  f"its XML ({facts.kind}, wing loading {facts.wing_loading_npm2:.0f} N/m^2)",
        "notes": "Written by flightmfsmc from the model's own data; no number copied from a linearization.",
        "trim": t,
        "inputs": {"da_nd": {"cmd_property": "fcs/aileron-cmd-norm", "sign": 1.0,
                             "doc": "aileron command increment (normalized)"},
                   "dr_nd": {"cmd_property": "fcs/rudder-cmd-norm", "sign": -1.0,
                             "doc": "rudder command increment (normalized), sign flipped: +dr_nd gives +r on "
                                    "stock models"}},
        "outputs": {n: ({"property": p} if s == 1.0 else {"property": p, "scale": s})
                    for n, (p, s) in STANDARD_OUTPUTS.items()},
        "limits": {"altitude_floor_m": max(100.0, t["altitude_m"] - 1000.0), "max_load_factor": 3.5,
                   "min_load_factor": -1.5, "max_bank_rad": 1.3},
    }


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v))
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def aircraft_toml(table):
    """An aircraft file (TOML text with one ``[jsbsim]`` table) for ``table``."""
    lines = [f"# JSBSim aircraft file written by flightmfsmc for model '{table['model']}'.", "[jsbsim]"]
    for k in ("model", "description", "source", "notes"):
        lines.append(f"{k} = {_toml_value(table[k])}")
    lines += ["", "[jsbsim.trim]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in table["trim"].items() if not (k in ("mach", "vcas_mps", "vtas_mps")
                                                                                  and v == 0.0)]
    for name, spec in table["inputs"].items():
        lines += ["", f"[jsbsim.inputs.{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in spec.items()]
    lines += ["", "[jsbsim.outputs]"]
    for name, spec in table["outputs"].items():
        lines.append(f"{name} = {{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in spec.items()) + " }")
    lines += ["", "[jsbsim.limits]"] + [f"{k} = {_toml_value(v)}" for k, v in table["limits"].items()]
    return "\n".join(lines) + "\n"
