"""The engines of a sweep and the job a worker runs: one job's runs in, their table rows and histories out.

Owns the choice between the batched engine (:mod:`flightmfsmc.batched`: linear plants, and the compiled
example systems with each run's own plant) and single runs
(:func:`flightmfsmc.runner.run_scenario`) (:func:`choose_engine`), :func:`run_job` (the function
every backend sends to its workers, pickled by reference: it must stay importable as
``flightmfsmc.sweep.jobs.run_job``), the rows of a run (:func:`metric_row`) and the decimated
histories.  It runs one job in the calling process and must not know about backends, worker
processes, the results table or the aggregation; it imports no other sweep module.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import batched
from .. import scenario as scn
from ..errors import ScenarioError

__all__ = ["KNOWN_TABLES", "choose_engine", "compiled_plant_spec", "metric_row", "run_job"]


KNOWN_TABLES = ("meta", "run", "plant", "actuator", "channels", "controller")
#: plant types not built to look for a compiled form: linear plants (batched as such, or refused for a reason of
#: their own) and JSBSim aircraft (a trim and linearization per build, and stepped through Python)
NOT_COMPILED = ("linear", "jsbsim", "aircraft")


def compiled_plant_spec(cfg, file):
    """``(spec, None)`` for a run whose plant is compiled but not linear (the thesis's example systems,
    ``compiled_form()``), which the batched engine steps in its loop with the run's own plant
    (:func:`flightmfsmc.batched.external_spec`); else ``(None, why)``.  A plant stepped through Python
    (a JSBSim aircraft) is not batched: its runs would share one thread."""
    setup = scn.build(cfg, file)
    form = getattr(setup.plant, "compiled_form", None)
    if not callable(form) or form() is None:
        return None, f"plant type {cfg['plant'].get('type')!r} (neither linear nor compiled)"
    why = batched.unsupported_external(cfg, setup.plant, setup.controller)
    if why is not None:
        return None, why
    return batched.external_spec(cfg, setup, file), None


def choose_engine(plan):
    """``(engine, reason)``: the engine a sweep uses and why, in words."""
    want = plan.cfg["engine"]
    why = batched.unsupported(plan.base_cfg)
    compiled_plant = False
    if why is not None and plan.base_cfg.get("plant", {}).get("type") not in NOT_COMPILED:
        try:
            spec, why_not = compiled_plant_spec(plan.base_cfg, plan.base)
        except Exception:       # noqa: BLE001  (a base that does not build: single runs report it per run)
            spec, why_not = None, None
        if spec is not None:
            why, compiled_plant = None, True
        elif why_not is not None:       # what keeps a compiled plant's runs off the batched engine
            why = why_not
    if why is None:
        for p in plan.params:
            top = p["key"].split(".", 1)[0]
            if top not in KNOWN_TABLES:
                why = f"varied key {p['key']!r} (not modelled by the batched engine)"
                break
            if p["key"].endswith(("identification.enabled", "zero_tuning.enabled")) or \
                    p["key"] == "controller.adaptive":
                why = f"varied key {p['key']!r} (online identification is not batched)"
                break
    if why is None:
        extra = [m for m in plan.cfg["metrics"] if m not in batched.METRICS]
        if extra:
            why = f"metric {extra[0]!r} (not computed by the batched engine)"
    if want == "single":
        return "single", "engine = 'single' in the sweep file"
    if why is None:
        plant = "compiled example plant" if compiled_plant else "linear plant"
        return "batched", (f"{plant} and {plan.base_cfg['controller']['type']}, every varied key and metric "
                           "supported")
    if want == "batched":
        raise ScenarioError(plan.path, "sweep.engine", "a base scenario and parameters the batched engine can "
                            f"run ({why})", "batched")
    return "single", f"single runs: the batched engine cannot run this sweep ({why})"

_BASE_DOCS = {}


def _base_doc(base, set_overrides):
    key = (str(base), tuple(set_overrides))
    doc = _BASE_DOCS.get(key)
    if doc is None:
        doc = scn.apply_overrides(scn.read_scenario(base), set_overrides, base)
        _BASE_DOCS[key] = doc
    return doc


def metric_row(i, seed, summary, engine, plan_info):
    """The table row of run ``i``: the fixed columns and the kept metrics of ``summary`` for each output."""
    row = {"run": i, "seed": seed, "status": summary["status"], "reason": summary["reason"],
           "t_stop_s": summary["t_stop_s"] if summary["status"] != "ok" else None, "engine": engine}
    for y in plan_info["outputs"]:
        m = summary.get("channels", {}).get(y, {})
        for name in plan_info["metrics"]:
            row[f"{y}.{name}"] = m.get(name)
    return row


def _error_row(i, seed, exc, engine, plan_info):
    return metric_row(i, seed, {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "t_stop_s": None,
                                 "channels": {}}, engine, plan_info)


def _decimate(log, info):
    every, S = info["history_every"], info["history_len"]
    out = {}
    k = log["k"].to_numpy() if "k" in log else np.arange(len(log))
    sel = (k % every == 0) & (k // every < S)
    for name in info["history_signals"]:
        v = np.full(S, np.nan)
        if name in log:
            v[k[sel] // every] = log[name].to_numpy(float)[sel]
        out[name] = v
    return out


def run_job(job):
    """Run one job of a sweep (a worker's unit of work); return its rows and histories.

    Parameters
    ----------
    job : dict
        ``base`` (scenario path), ``set`` (the sweep's fixed overrides), ``engine``, ``runs`` (list of
        ``(index, seed, overrides)``), ``info`` (metrics, outputs, history settings, kept runs).

    Returns
    -------
    dict
        ``rows`` (one per run), ``dec`` (``{index: {signal: array}}``), ``logs`` (``{index:
        DataFrame}`` of the kept runs), ``wall_s``.
    """
    t0 = time.perf_counter()
    info = job["info"]
    base = Path(job["base"])
    keep = set(info["keep"])
    rows, dec, logs = [], {}, {}
    singles = []
    if job["engine"] == "batched":
        doc0 = _base_doc(base, job["set"])
        specs, who = [], []
        for i, seed, ovr in job["runs"]:
            try:
                cfg = scn.resolve(scn.apply_overrides(doc0, ovr[len(job["set"]):], base), base)
                if batched.unsupported(cfg):
                    spec = None
                    if cfg.get("plant", {}).get("type") not in NOT_COMPILED:
                        spec, _ = compiled_plant_spec(cfg, base)       # an example system: its own plant
                    if spec is None:
                        singles.append((i, seed, ovr))
                        continue
                else:
                    spec = batched.run_spec(cfg, base)
                specs.append(spec)
                who.append((i, seed))
            except Exception as exc:  # a bad run is a row, not the end of the sweep
                rows.append(_error_row(i, seed, exc, "batched", info))
        if specs:
            keep_pos = [p for p, (i, _) in enumerate(who) if i in keep]
            every = info["history_every"] if info["history_len"] else 0
            try:
                results = batched.simulate_batched(specs, keep=keep_pos, history_every=every)
            except Exception as exc:  # noqa: BLE001  (an engine failure: every run of the batch is a row)
                results = None
                for i, seed in who:
                    rows.append(_error_row(i, seed, exc, "batched", info))
            if results is not None:
                for (i, seed), res in zip(who, results):
                    rows.append(metric_row(i, seed, res.summary, "batched", info))
                    if res.decimated is not None:
                        S = info["history_len"]
                        dec[i] = {k: _fit(v, S) for k, v in res.decimated.items() if k != "t_s"}
                    if res.log is not None:
                        logs[i] = res.log
    else:
        singles = list(job["runs"])
    if singles:
        from ..runner import run_scenario
    for i, seed, ovr in singles:
        try:
            out = run_scenario(base, ovr, figures=False)
        except Exception as exc:  # noqa: BLE001
            rows.append(_error_row(i, seed, exc, "single", info))
            continue
        rows.append(metric_row(i, seed, out.summary, "single", info))
        if info["history_len"]:
            dec[i] = _decimate(out.log, info)
        if i in keep:
            logs[i] = out.log
    return {"rows": rows, "dec": dec, "logs": logs, "wall_s": time.perf_counter() - t0}


def _fit(v, S):
    v = np.asarray(v, dtype=float)
    if v.size >= S:
        return v[:S].copy()
    out = np.full(S, np.nan)
    out[:v.size] = v
    return out
