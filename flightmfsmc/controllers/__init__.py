"""Registry of controller types.

Owns the mapping from a scenario's ``controller.type`` to its schemas and
builder: ``schema`` validates the controller-level keys of ``[controller]``,
``channel_schema`` (or ``None``) each ``[controller.<channel>]`` table, and
``build(cfg, channels, measurement_names, dt, file, plant=..., actuators=...)``
returns the controller (model-based designs may read the plant's linear model;
model-free laws ignore it); ``model_based`` says which kind an entry is.
A new controller is one new module and one line here.  A controller from
outside the package needs no line here: ``type = "package.module:Class"``
names any object with ``SCHEMA`` and ``from_config`` (:func:`controller_entry`;
the built controller must obey :class:`flightmfsmc.protocols.Controller`).
"""
from __future__ import annotations

from types import SimpleNamespace

from ..errors import ScenarioError
from ..plugins import PluginError, accepts, first_doc_line, is_external, load_object
from . import indi, lqr, mfsmc, mfsmc_mimo, pid, smc

__all__ = ["CONTROLLERS", "EXTERNAL_FORM", "controller_entry"]

EXTERNAL_FORM = ("'package.module:Class' (a class with SCHEMA and from_config(cfg, channels, measurement_names, "
                 "dt, file, plant=..., actuators=...), importable from sys.path)")


def _entry(module, doc, per_channel=True, model_based=False):
    return SimpleNamespace(schema=module.SCHEMA, channel_schema=module.CHANNEL_SCHEMA if per_channel else None,
                           build=module.from_config, doc=doc, model_based=model_based, external=False)


CONTROLLERS = {
    "mfsmc_siso": _entry(mfsmc, "one SISO MFSMC law per channel (thesis 3.3.1-3.3.4), optional online b_hat"),
    "mfsmc_mimo": _entry(mfsmc_mimo, "coupled-B MIMO MFSMC law (thesis 3.3.5-3.3.6), optional online B_hat",
                         per_channel=False),
    "indi": _entry(indi, "baseline: incremental NDI with actuator-position feedback, fixed or RLS B_hat",
                   per_channel=False, model_based=True),
    "lqr": _entry(lqr, "baseline: discrete LQR with rate-error integrators on the plant's linear model",
                  per_channel=False, model_based=True),
    "pid": _entry(pid, "baseline: PI/PID rate loop per channel, gains from a crossover rule, clamping anti-windup",
                  model_based=True),
    "smc": _entry(smc, "baseline: classical model-based SMC rate law per channel (thesis 3.1.9-3.1.10)",
                  model_based=True),
}


def controller_entry(type_name, file=None):
    """The registry entry of a scenario's ``controller.type``: a shipped name, or ``"package.module:Class"``.

    An external object must have ``SCHEMA`` (a dict schema of the
    controller-level keys of ``[controller]``, ``type`` excluded) and a
    callable ``from_config(cfg, channels, measurement_names, dt, file,
    plant=..., actuators=...)`` returning the controller; it may have
    ``CHANNEL_SCHEMA`` (a dict schema of each ``[controller.<channel>]``
    table; without it the controller takes none) and ``MODEL_BASED`` (a
    bool, default ``False``: whether it reads the plant's model).

    Parameters
    ----------
    type_name : object
        The value of ``controller.type``.
    file : str or Path, optional
        The scenario file named in errors.

    Returns
    -------
    types.SimpleNamespace
        ``schema``, ``channel_schema``, ``build``, ``doc``, ``model_based`` (as the values of
        :data:`CONTROLLERS`) and ``external``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        On key ``controller.type``: an unknown name, a module that cannot be imported, a missing attribute, or
        an object without ``SCHEMA`` or ``from_config``, or with an optional member of the wrong kind (named).
    """
    if isinstance(type_name, str) and type_name in CONTROLLERS:
        return CONTROLLERS[type_name]
    if not is_external(type_name):
        raise ScenarioError(file, "controller.type", "one of " + ", ".join(sorted(CONTROLLERS)) + ", or "
                            + EXTERNAL_FORM, type_name, has_got=True)
    try:
        obj = load_object(type_name)
    except PluginError as exc:
        raise ScenarioError(file, "controller.type", str(exc), type_name) from None
    want = "a controller class with SCHEMA and from_config(cfg, channels, measurement_names, dt, file, ...)"
    missing = [n for n in ("SCHEMA", "from_config") if not hasattr(obj, n)]
    if missing:
        raise ScenarioError(file, "controller.type", f"{want} ({type_name} has no {' and no '.join(missing)})",
                            type_name)
    channel_schema = getattr(obj, "CHANNEL_SCHEMA", None)
    model_based = getattr(obj, "MODEL_BASED", False)
    for name, ok, what in (("SCHEMA", isinstance(obj.SCHEMA, dict), "a dict of the [controller] keys"),
                           ("from_config", callable(obj.from_config)
                            and accepts(obj.from_config, 5, ("plant", "actuators")) is not False,
                            "callable as from_config(cfg, channels, measurement_names, dt, file, plant=..., "
                            "actuators=...)"),
                           ("CHANNEL_SCHEMA", channel_schema is None or isinstance(channel_schema, dict),
                            "a dict of the [controller.<channel>] keys, or None"),
                           ("MODEL_BASED", isinstance(model_based, bool), "True or False")):
        if not ok:
            raise ScenarioError(file, "controller.type", f"{want} ({name} must be {what})", type_name)
    return SimpleNamespace(schema=obj.SCHEMA, channel_schema=channel_schema or None, build=obj.from_config,
                           doc=first_doc_line(obj), model_based=model_based, external=True)
