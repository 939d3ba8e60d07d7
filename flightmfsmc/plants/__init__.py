"""Registry of plant types.

Owns the mapping from a scenario's ``plant.type`` to the module that validates
its ``[plant]`` table (``SCHEMA``) and builds it (``from_config(cfg, dt,
ctx)``).  A new plant is one new module with those two names and one line
here; nothing else changes.
"""
from __future__ import annotations

from types import SimpleNamespace

from . import aircraft, example_mimo, examples, jsbsim_plant, linear

__all__ = ["PLANTS"]


def _entry(module, doc):
    return SimpleNamespace(schema=module.SCHEMA, build=module.from_config, doc=doc)


PLANTS = {
    "linear": _entry(linear, "linear state-space model from an aircraft file (exact ZOH)"),
    "example_3_3_1": _entry(examples, "thesis 3.3.1: xddot + 3 x xdot + 5 x^2 = b u"),
    "example_3_3_2": _entry(examples, "thesis 3.3.2: two coupled second-order systems"),
    "example_3_3_3": _entry(examples, "thesis 3.3.3: xdot + 7 x + 5 x^3 = b u"),
    "jsbsim": _entry(jsbsim_plant, "JSBSim nonlinear aircraft from a [jsbsim] aircraft file, trimmed"),
    "example_3_3_5": _entry(example_mimo, "thesis 3.3.5: two coupled second-order systems, coupled B(t)"),
    "aircraft": _entry(aircraft, "any aircraft by name: a linear-model file, a JSBSim aircraft file or a model of "
                                 "the installed jsbsim package; the type follows from what it names"),
}
