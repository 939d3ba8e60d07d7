"""Registry of controller types.

Owns the mapping from a scenario's ``controller.type`` to its schemas and
builder: ``schema`` validates the controller-level keys of ``[controller]``,
``channel_schema`` (or ``None``) each ``[controller.<channel>]`` table, and
``build(cfg, channels, measurement_names, dt, file, plant=..., actuators=...)``
returns the controller (model-based designs may read the plant's linear model;
model-free laws ignore it); ``model_based`` says which kind an entry is.
A new controller is one new module and one line here.
"""
from __future__ import annotations

from types import SimpleNamespace

from . import indi, lqr, mfsmc, mfsmc_mimo, pid, smc

__all__ = ["CONTROLLERS"]


def _entry(module, doc, per_channel=True, model_based=False):
    return SimpleNamespace(schema=module.SCHEMA, channel_schema=module.CHANNEL_SCHEMA if per_channel else None,
                           build=module.from_config, doc=doc, model_based=model_based)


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
