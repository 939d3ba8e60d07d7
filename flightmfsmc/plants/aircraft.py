"""Any aircraft by name: the plant type that follows from what ``plant.aircraft`` names.

Owns ``type = "aircraft"``: the value of ``plant.aircraft`` is a linear-model
file (a ``[model]`` table), a JSBSim aircraft file (a ``[jsbsim]`` table), the
name of a shipped aircraft file, or the bare name of a model folder of the
installed jsbsim package (its aircraft table then derived from the model's
own data by :mod:`flightmfsmc.plants.jsbsim_models`).  The JSBSim trim
overrides (``altitude_m``, ``mach``, ``vcas_mps``, ``vtas_mps``,
``heading_rad``) and ``substeps`` apply to JSBSim aircraft only, the linear
keys (``x0``, ``positive_B``, ``B_scale``) to linear models only; a key that
does not apply to what was named is an error.  It must not know about
controllers; it builds through the linear and JSBSim plant modules.
"""
from __future__ import annotations

from ..errors import ScenarioError
from ..textfiles import read_toml_file
from ..schema import Field
from . import jsbsim_models, jsbsim_plant, linear

__all__ = ["SCHEMA", "from_config", "resolve"]

_JSBSIM_ONLY = ("substeps", "jsbsim_output_dir", "altitude_m", "mach", "vcas_mps", "vtas_mps", "heading_rad")
_LINEAR_ONLY = ("x0", "positive_B", "B_scale")

SCHEMA = {
    "type": Field("str", doc="'aircraft'"),
    "aircraft": Field("any", doc="a linear-model file, a JSBSim aircraft file (relative to the scenario), a shipped "
                                 "aircraft name (e.g. 'thesis_lateral', 'global5000') or the bare name of a model "
                                 "of the installed jsbsim package (e.g. 'c172r'); the plant type follows"),
    "condition": Field("int", -1, low=-1, doc="for a bare JSBSim model name: which derived cruise condition (0 the "
                                              "first); -1 tries them in order and flies the first that trims"),
    **{k: v for k, v in jsbsim_plant.SCHEMA.items() if k in _JSBSIM_ONLY},
    "x0": Field("floats", None, doc="linear models: initial state (default zeros)"),
    "positive_B": Field("bool", None, doc="linear models: elementwise |B| (thesis 3.3.6)"),
    "B_scale": Field("any", None, doc="linear models: multiply B elementwise (see the linear plant)"),
}


def resolve(ref, ctx, key="plant.aircraft", condition=0):
    """What ``ref`` names: ``("linear", path)``, ``("jsbsim", path)`` or ``("jsbsim_model", table)``.

    Raises
    ------
    ScenarioError
        Nothing of that name, or a file that is neither kind (the message
        names the key and what was looked for).
    """
    from ..resources import resource_dir

    p = None
    if ref.endswith(".toml") or "/" in ref:
        p = ctx.resolve(ref)
    else:
        d = resource_dir("aircraft")
        if d is not None and (d / f"{ref}.toml").is_file():
            p = d / f"{ref}.toml"
    if p is not None:
        if not p.is_file():
            raise ScenarioError(ctx.file, key, f"an existing aircraft file (relative to the scenario"
                                f"{ctx.cwd_hint(ref)})", ref)
        doc = read_toml_file(p, "aircraft file")
        if set(doc) == {"model"}:
            return "linear", p
        if set(doc) == {"jsbsim"}:
            return "jsbsim", p
        raise ScenarioError(p, None, "an aircraft file: exactly one table, [model] (linear model) or [jsbsim] "
                            "(JSBSim aircraft)", sorted(doc))
    if jsbsim_models.model_xml(ref) is not None:
        try:
            return "jsbsim_model", jsbsim_models.aircraft_table(ref, condition)
        except ValueError as exc:
            raise ScenarioError(ctx.file, key, "an aircraft the testbed can fly", f"{ref} ({exc})") from None
    shipped = sorted(q.stem for q in resource_dir("aircraft").glob("*.toml")) if resource_dir("aircraft") else []
    raise ScenarioError(ctx.file, key, "an aircraft file, a shipped aircraft (" + ", ".join(shipped)
                        + ") or a model of the installed jsbsim package (" + ", ".join(jsbsim_models.installed_models())
                        + ")", ref)


def from_config(cfg, dt, ctx):
    """Build the plant that ``plant.aircraft`` names, with the overrides that apply to it."""
    ref = cfg["aircraft"]
    if isinstance(ref, int) and not isinstance(ref, bool):
        ref = str(ref)          # --set plant.aircraft=737 parses as a number
    if not isinstance(ref, str) or not ref:
        raise ScenarioError(ctx.file, "plant.aircraft", "an aircraft file or name (a string)", ref, has_got=True)
    cfg = dict(cfg, aircraft=ref)
    if cfg["condition"] < 0 and jsbsim_models.model_xml(ref) is not None and resolve(ref, ctx, condition=0)[0] \
            == "jsbsim_model":
        return _first_that_trims(cfg, dt, ctx)
    kind, what = resolve(ref, ctx, condition=max(cfg["condition"], 0))
    given = [k for k in SCHEMA if k not in ("type", "aircraft") and cfg.get(k) is not None
             and not (k in ("substeps", "condition", "jsbsim_output_dir") and cfg[k] == SCHEMA[k].default)]
    wrong = [k for k in given if k in (_LINEAR_ONLY if kind != "linear" else _JSBSIM_ONLY + ("condition",))
             or (k == "condition" and kind == "jsbsim")]      # a JSBSim file has its own [jsbsim.trim]
    if wrong:
        what_is = ("a linear model" if kind == "linear" else "a bare JSBSim model name (an aircraft file "
                   "trims at its own [jsbsim.trim])" if wrong[0] == "condition" else "a JSBSim aircraft")
        raise ScenarioError(ctx.file, f"plant.{wrong[0]}", f"a key that applies to {what_is} ({cfg['aircraft']!r} "
                            f"is one)", cfg[wrong[0]])
    if kind == "linear":
        lcfg = {k: v for k, v in cfg.items() if k in linear.SCHEMA}
        for k in _LINEAR_ONLY:
            if lcfg.get(k) is None:
                lcfg[k] = linear.SCHEMA[k].default
        lcfg["aircraft"] = str(what)
        return linear.from_config(lcfg, dt, ctx)
    jcfg = {k: cfg[k] for k in jsbsim_plant.SCHEMA if k in cfg}
    if kind == "jsbsim":
        ac = jsbsim_plant.load_aircraft(what)
    else:
        ac = jsbsim_plant.aircraft_from_table(what, None)
    return jsbsim_plant.plant_for(ac, jcfg, dt, ctx)


def _first_that_trims(cfg, dt, ctx):
    """A bare JSBSim model name with no condition: the first derived cruise condition that trims."""
    facts = jsbsim_models.model_facts(cfg["aircraft"])
    errors = []
    for i in range(len(jsbsim_models.cruise_conditions(facts))):
        try:
            return from_config(dict(cfg, condition=i), dt, ctx)
        except ScenarioError as exc:
            if exc.key not in ("jsbsim.trim",):
                raise
            errors.append(f"condition {i}: {exc}")
    raise ScenarioError(ctx.file, "plant.aircraft", "a JSBSim model that trims at one of its derived cruise "
                        "conditions (give plant.altitude_m and plant.mach or plant.vcas_mps to choose one)",
                        f"{cfg['aircraft']}; " + "; ".join(errors))
