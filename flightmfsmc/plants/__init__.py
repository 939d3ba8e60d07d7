"""Registry of plant types.

Owns the mapping from a scenario's ``plant.type`` to the module that validates
its ``[plant]`` table (``SCHEMA``) and builds it (``from_config(cfg, dt,
ctx)``).  A new plant is one new module with those two names and one line
here; nothing else changes.  A plant from outside the package needs no line
here: ``type = "package.module:Class"`` names any object with those two names
(:func:`plant_entry`; the built plant must obey
:class:`flightmfsmc.protocols.Plant`).
"""
from __future__ import annotations

from types import SimpleNamespace

from ..errors import ScenarioError
from ..plugins import PluginError, accepts, first_doc_line, is_external, load_object
from ..schema import Field

__all__ = ["PLANTS", "EXTERNAL_FORM", "plant_entry"]

EXTERNAL_FORM = "'package.module:Class' (a class with SCHEMA and from_config(cfg, dt, ctx), importable from sys.path)"


def _entry(module, doc):
    return SimpleNamespace(schema=module.SCHEMA, build=module.from_config, doc=doc, external=False)


def _registry():
    """The shipped entries, their modules imported on first use (a child process that imports one plant module,
    the JSBSim linearization's, does not import the linear plants' numba kernels and scipy)."""
    from . import aircraft, example_mimo, examples, jsbsim_plant, linear

    return {
        "linear": _entry(linear, "linear state-space model from an aircraft file (exact ZOH)"),
        "example_3_3_1": _entry(examples, "thesis 3.3.1: xddot + 3 x xdot + 5 x^2 = b u"),
        "example_3_3_2": _entry(examples, "thesis 3.3.2: two coupled second-order systems"),
        "example_3_3_3": _entry(examples, "thesis 3.3.3: xdot + 7 x + 5 x^3 = b u"),
        "jsbsim": _entry(jsbsim_plant, "JSBSim nonlinear aircraft from a [jsbsim] aircraft file, trimmed"),
        "example_3_3_5": _entry(example_mimo, "thesis 3.3.5: two coupled second-order systems, coupled B(t)"),
        "aircraft": _entry(aircraft, "any aircraft by name: a linear-model file, a JSBSim aircraft file or a model of "
                                     "the installed jsbsim package; the type follows from what it names"),
    }


def __getattr__(name):
    """:data:`PLANTS`, the registry of shipped plant types (``{type name: entry}``), built on first use."""
    if name == "PLANTS":
        plants = globals()["PLANTS"] = _registry()
        return plants
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def plant_entry(type_name, file=None):
    """The registry entry of a scenario's ``plant.type``: a shipped name, or ``"package.module:Class"``.

    An external object must have ``SCHEMA`` (a dict of
    :class:`~flightmfsmc.schema.Field` and friends for the keys of its
    ``[plant]`` table; ``type`` is added when it lacks one) and a callable
    ``from_config(cfg, dt, ctx)`` returning the plant, as a shipped plant
    module has.

    Parameters
    ----------
    type_name : object
        The value of ``plant.type``.
    file : str or Path, optional
        The scenario file named in errors.

    Returns
    -------
    types.SimpleNamespace
        ``schema``, ``build``, ``doc`` (as the values of :data:`PLANTS`) and ``external``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        On key ``plant.type``: an unknown name, a module that cannot be imported, a missing attribute, or an
        object without ``SCHEMA`` or ``from_config`` (named).
    """
    plants = globals().get("PLANTS") or __getattr__("PLANTS")
    if isinstance(type_name, str) and type_name in plants:
        return plants[type_name]
    if not is_external(type_name):
        raise ScenarioError(file, "plant.type", "one of " + ", ".join(sorted(plants)) + ", or " + EXTERNAL_FORM,
                            type_name, has_got=True)
    try:
        obj = load_object(type_name)
    except PluginError as exc:
        raise ScenarioError(file, "plant.type", str(exc), type_name) from None
    missing = [n for n in ("SCHEMA", "from_config") if not hasattr(obj, n)]
    if missing:
        raise ScenarioError(file, "plant.type", f"a plant class with SCHEMA and from_config(cfg, dt, ctx) "
                            f"({type_name} has no {' and no '.join(missing)})", type_name)
    what = None
    if not isinstance(obj.SCHEMA, dict):
        what = "SCHEMA must be a dict of the [plant] keys"
    elif not callable(obj.from_config) or accepts(obj.from_config, 3) is False:
        what = "from_config must accept (cfg, dt, ctx)"
    if what:
        raise ScenarioError(file, "plant.type", f"a plant class with SCHEMA and from_config(cfg, dt, ctx) ({what})",
                            type_name)
    schema = {"type": Field("str", doc=f"'{type_name}'"), **obj.SCHEMA}
    return SimpleNamespace(schema=schema, build=obj.from_config, doc=first_doc_line(obj), external=True)
