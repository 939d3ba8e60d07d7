"""Monte Carlo and grid sweeps over scenario keys, behind ``flightmfsmc sweep``.

Owns the sweep file format (a ``[sweep]`` table naming a base scenario, the seed, the number of
runs, the metrics kept, and ``[[sweep.params]]`` varied as lists, grids or random distributions,
optionally scaling the base value), the deterministic generation of every run's parameters and seed,
the execution backends (``local``, ``processes``, ``dask``) that send scenario paths and
``key=value`` overrides (never plants) to the workers (the ``processes`` pool itself is
:mod:`flightmfsmc.workerpool`; what becomes of a job whose worker dies is decided here), the choice
between the batched linear engine (:mod:`flightmfsmc.batched`) and single runs
(:func:`flightmfsmc.runner.run_scenario`), the rows of runs whose worker process dies (``failed``;
the sweep goes on), the incremental, resumable results table, the decimated and kept histories, and
the aggregation (percentiles, failure rate, worst cases with the command that re-runs them,
histograms and envelopes as CSV; the figures come from :mod:`flightmfsmc.plotting`).  It must not
change scenario files, plants or controllers, nor import matplotlib.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import batched
from . import scenario as scn
from . import workerpool
from .errors import ScenarioError
from .logio import write_log
from .schema import Field, ListOf, validate

__all__ = ["MAX_RUNS", "MAX_SHAPE_VALUES", "DISTRIBUTIONS", "BACKENDS", "ENGINES", "DEFAULT_METRICS",
           "FIXED_COLUMNS", "PARAM_SCHEMA", "SWEEP_SCHEMA", "toml_value", "load_sweep", "Plan", "KNOWN_TABLES",
           "choose_engine", "run_job", "WORKER_DIED", "RUN_ATTEMPTS", "Table", "run_sweep", "rerun_command",
           "aggregate", "envelopes", "add_sweep_parser", "main_sweep"]


DISTRIBUTIONS = ("uniform", "normal", "loguniform")
BACKENDS = ("local", "processes", "dask")
ENGINES = ("auto", "batched", "single")
DEFAULT_METRICS = ("max_error_pct", "rms_error", "max_abs_u", "max_abs_u_rate", "total_variation_u",
                   "chatter_index", "sliding_condition_pct", "phi_min", "phi_max", "overshoot_pct",
                   "rise_time_s", "settling_time_s")
FIXED_COLUMNS = ("run", "seed", "status", "reason", "t_stop_s", "engine")

MAX_RUNS = 10_000_000          # runs of one sweep (its table and plan stay in memory)
MAX_SHAPE_VALUES = 10_000      # values of one drawn list or matrix


PARAM_SCHEMA = {
    "key": Field("str", doc="scenario key path, e.g. 'controller.aileron.eta' or "
                            "'channels.aileron.command.signals.0.amplitude'"),
    "values": Field("any", None, doc="list: run j of a grid point takes values[j % len]"),
    "grid": Field("any", None, doc="list: one grid axis (cartesian product with the other grid params)"),
    "dist": Field("str", "", choices=("",) + DISTRIBUTIONS, doc="random distribution"),
    "low": Field("float", None, doc="uniform / loguniform lower bound; optional truncation of normal"),
    "high": Field("float", None, doc="uniform / loguniform upper bound; optional truncation of normal"),
    "mean": Field("float", None, doc="normal: mean"),
    "sd": Field("float", None, doc="normal: standard deviation (> 0)"),
    "shape": Field("any", None, doc="draw a list or matrix of independent values, e.g. [4, 2]"),
    "scale": Field("bool", False, doc="multiply the base scenario's value (number or matrix) instead of replacing it"),
}
SWEEP_SCHEMA = {
    "title": Field("str", "", doc="title of the tables and figures"),
    "base": Field("str", doc="base scenario, relative to the sweep file"),
    "seed": Field("int", 0, low=0, doc="sweep seed: every run's parameters and run.seed derive from it"),
    "runs": Field("int", 1, low=1, doc="runs per grid point (total = grid size x runs)"),
    "metrics": Field("strs", list(DEFAULT_METRICS), doc="per-channel summary metrics kept in the table"),
    "set": Field("strs", [], doc="key.path=value overrides applied to every run, before the parameters"),
    "engine": Field("str", "auto", choices=ENGINES,
                    doc="auto: the batched linear engine when it can run the base and every varied key"),
    "batch_size": Field("int", 1000, low=1, doc="runs per job (batched engine) and per incremental write"),
    "vary_seed": Field("bool", True, doc="give each run its own run.seed drawn from the sweep seed"),
    "keep_histories": Field("any", [], doc="run indices whose full log is written to histories/"),
    "history_samples": Field("int", 101, low=0, doc="decimated samples per run for the envelopes (0: none)"),
    "format": Field("str", "csv", choices=("csv", "parquet"), doc="results table format (parquet needs pyarrow)"),
    "worst": Field("int", 5, low=0, doc="worst cases listed"),
    "worst_metric": Field("str", "", doc="column ranking the worst cases (default: first channel's max_error_pct)"),
    "params": ListOf(PARAM_SCHEMA, doc="the varied keys"),
}


# ---------------------------------------------------------------- TOML values for overrides
def toml_value(v):
    """``v`` as a TOML value for a ``key=value`` override (numbers round-trip exactly)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)) + "]"
    raise ValueError(f"cannot write {v!r} as a TOML value")


def _cell(v):
    """A parameter value as JSON-friendly data (lists as JSON text), for ``aggregate.json`` and ``worst.csv``."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return json.dumps(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _is_number(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _param_kind(p, base=None):
    """How the results table holds the column of parameter ``p``: ``"float"``, ``"bool"`` or ``"text"``.

    Fixed from the sweep file alone (every value the parameter can take), never from the runs of a
    batch, so a row's cells do not depend on the batching, the backend or the table format.

    Parameters
    ----------
    p : dict
        A validated ``[[sweep.params]]`` entry.
    base : object, optional
        The base scenario's value of the key (``scale = true``).

    Returns
    -------
    str
        ``"float"`` when every possible value is a number (a draw without ``shape``; lists and grids
        of numbers; a scaled number), ``"bool"`` for lists of booleans only, else ``"text"`` (strings,
        matrices, numbers mixed with strings: every cell through :func:`_param_text`).
    """
    listed = p["values"] if p["values"] is not None else p["grid"]
    if p["scale"]:
        factors_are_numbers = all(_is_number(v) for v in listed) if listed is not None else not p["shape"]
        return "float" if _is_number(base) and factors_are_numbers else "text"
    if listed is None:
        return "text" if p["shape"] else "float"
    if all(_is_number(v) for v in listed):
        return "float"
    if all(isinstance(v, bool) for v in listed):
        return "bool"
    return "text"


def _param_text(v):
    """A parameter value as the text of a ``"text"`` column (lists and matrices as JSON; ``2.0`` as ``"2.0"``)."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return json.dumps(v)
    if isinstance(v, np.generic):
        v = v.item()
    return str(v)


def _param_cell(v, kind):
    """A parameter value as the cell of a column of ``kind`` (see :func:`_param_kind`)."""
    if kind == "float":
        return float(v)
    if kind == "bool":
        return bool(v)
    return _param_text(v)


# ---------------------------------------------------------------- the sweep file
def load_sweep(path):
    """Read and validate a sweep file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    cfg : dict
        The validated ``[sweep]`` table (defaults filled; ``base`` an absolute path).
    path : Path

    Raises
    ------
    ScenarioError
        Unknown or bad keys (named with the file and the dotted key), a missing base scenario, a
        parameter with not exactly one of ``values``, ``grid``, ``dist``, bad bounds.
    """
    path = Path(path)
    doc = scn.read_toml(path)
    if set(doc) != {"sweep"}:
        raise ScenarioError(path, None, "exactly one table [sweep] with [[sweep.params]]", sorted(doc))
    cfg = validate(doc["sweep"], SWEEP_SCHEMA, path, "sweep")
    base = (path.resolve().parent / cfg["base"]).resolve()
    if not base.is_file():
        raise ScenarioError(path, "sweep.base", "an existing scenario file (relative to the sweep file)", cfg["base"])
    cfg["base"] = str(base)
    keep = cfg["keep_histories"]
    if not (isinstance(keep, list) and all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in keep)):
        raise ScenarioError(path, "sweep.keep_histories", "a list of run indices (integers >= 0)", keep)
    keys = [p["key"] for p in cfg["params"]]
    if len(set(keys)) != len(keys):
        raise ScenarioError(path, "sweep.params", "distinct keys", keys)
    unknown = [m for m in cfg["metrics"] if not m or not m.replace("_", "").isalnum()]
    if unknown:
        raise ScenarioError(path, "sweep.metrics", "metric names of summary.json, e.g. 'max_error_pct'", unknown[0])
    for i, p in enumerate(cfg["params"]):
        _check_param(p, path, f"sweep.params[{i}]")
    return cfg, path


def _check_param(p, file, key):
    kinds = [k for k in ("values", "grid") if p[k] is not None] + (["dist"] if p["dist"] else [])
    if len(kinds) != 1:
        raise ScenarioError(file, key, "exactly one of values = [...], grid = [...] or dist = "
                            + "|".join(repr(d) for d in DISTRIBUTIONS), kinds, has_got=True)
    for k in ("values", "grid"):
        if p[k] is not None and not (isinstance(p[k], list) and p[k]):
            raise ScenarioError(file, f"{key}.{k}", "a non-empty list", p[k], has_got=True)
    if p["shape"] is not None:
        sh = p["shape"]
        if not (isinstance(sh, list) and sh and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                                                     for n in sh)):
            raise ScenarioError(file, f"{key}.shape", "a list of positive integers, e.g. [4, 2]", sh, has_got=True)
        if math.prod(sh) > MAX_SHAPE_VALUES:
            raise ScenarioError(file, f"{key}.shape", f"at most {MAX_SHAPE_VALUES} values per draw", sh, has_got=True)
        if not p["dist"]:
            raise ScenarioError(file, f"{key}.shape", "shape only with dist (values and grid list their values)",
                                sh, has_got=True)
    d = p["dist"]
    lo, hi = p["low"], p["high"]
    if d in ("uniform", "loguniform"):
        if lo is None or hi is None or not lo < hi:
            raise ScenarioError(file, f"{key}.high", f"{d}: low and high with low < high", (lo, hi), has_got=True)
        if d == "loguniform" and not lo > 0:
            raise ScenarioError(file, f"{key}.low", "loguniform: low > 0", lo)
        if p["mean"] is not None or p["sd"] is not None:
            raise ScenarioError(file, f"{key}.mean", f"no mean/sd with dist = {d!r}", (p["mean"], p["sd"]),
                                has_got=True)
    elif d == "normal":
        if p["mean"] is None or p["sd"] is None or not p["sd"] > 0:
            raise ScenarioError(file, f"{key}.sd", "normal: mean and sd > 0", (p["mean"], p["sd"]), has_got=True)
        if lo is not None and hi is not None and not lo < hi:
            raise ScenarioError(file, f"{key}.high", "normal truncation: low < high", (lo, hi), has_got=True)
    else:
        for k in ("low", "high", "mean", "sd"):
            if p[k] is not None:
                raise ScenarioError(file, f"{key}.{k}", "bounds and moments only with dist", p[k])


def _get(doc, key):
    """The value at a dotted key path (list indices allowed), or raise KeyError."""
    node = doc
    for part in key.split("."):
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(key)
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise KeyError(key)
    return node


def _scaled(base, factor, file, key):
    if isinstance(base, bool) or base is None:
        raise ScenarioError(file, key, "scale = true on a number or a matrix of numbers", base, has_got=True)
    try:
        b = np.asarray(base, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(file, key, "scale = true on a number or a matrix of numbers", base, has_got=True) from None
    try:
        f = np.asarray(factor, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(file, key, "a numeric factor (scale = true)", factor, has_got=True) from None
    if f.ndim and f.shape != b.shape:
        raise ScenarioError(file, key, f"a factor of the base value's shape {b.shape}", f.shape, has_got=True)
    out = b * f
    return float(out) if out.ndim == 0 else out.tolist()


class Plan:
    """The runs of a sweep: indices, parameter values, seeds and override lists.

    Attributes
    ----------
    cfg : dict
        Validated ``[sweep]`` table.
    path : Path
        The sweep file.
    base : Path
        The base scenario.
    base_doc : dict
        The base scenario document with the ``set`` overrides applied.
    base_cfg : dict
        Its resolved configuration.
    total : int
        Number of runs (grid size x ``runs``).
    grid_size : int
    column_kinds : dict
        ``{"param.<key>": "float" | "bool" | "text"}``: how the table holds each parameter (see
        :func:`_param_kind`); :meth:`cells` writes a run's parameters that way.
    """

    def __init__(self, cfg, path):
        self.cfg, self.path = cfg, Path(path)
        self.base = Path(cfg["base"])
        self.params = cfg["params"]
        doc = scn.read_scenario(self.base)
        self.base_doc = scn.apply_overrides(doc, cfg["set"], self.base)
        self.base_cfg = scn.resolve(self.base_doc, self.base)
        self.grid = [p for p in self.params if p["grid"] is not None]
        self.grid_size = int(np.prod([len(p["grid"]) for p in self.grid])) if self.grid else 1
        self.total = self.grid_size * cfg["runs"]
        if self.total > MAX_RUNS:      # a table of that many rows would not fit: refused before any work
            raise ScenarioError(self.path, "sweep.runs", f"at most {MAX_RUNS:.0e} runs in all (grid size "
                                f"{self.grid_size} x runs)", cfg["runs"])
        self._base_values = {}
        for i, p in enumerate(self.params):
            if p["scale"]:
                self._base_values[p["key"]] = self._base_value(p["key"], i)
        self.outputs = [ch["y"] for ch in self.base_cfg["channels"].values()]
        self.column_kinds = {f"param.{p['key']}": _param_kind(p, self._base_values.get(p["key"]))
                             for p in self.params}
        self._check_keys()

    def cells(self, params):
        """The table cells ``{"param.<key>": cell}`` of a run's parameter values (``run(i)["params"]``)."""
        return {f"param.{k}": _param_cell(v, self.column_kinds[f"param.{k}"]) for k, v in params.items()}

    def _base_value(self, key, i):
        for doc in (self.base_doc, self.base_cfg):
            try:
                return _get(doc, key)
            except KeyError:
                pass
        raise ScenarioError(self.path, f"sweep.params[{i}].key", "a key the base scenario has (scale = true "
                            "multiplies its value)", key)

    def _check_keys(self):
        """A key the base scenario rejects as unknown is an error of the sweep file, not of a run."""
        if self.total == 0:
            return
        first = self.run(0)
        for i, p in enumerate(self.params):
            ovr = f"{p['key']}={toml_value(first['params'][p['key']])}"
            try:
                scn.resolve(scn.apply_overrides(self.base_doc, [ovr], self.base), self.base)
            except ScenarioError as exc:
                if "unknown key" in str(exc) or "an index below" in str(exc) or "a table to set keys in" in str(exc):
                    raise ScenarioError(self.path, f"sweep.params[{i}].key", "a key of the base scenario "
                                        f"({exc})", p["key"]) from None

    def run(self, index):
        """Run ``index``: ``{"index", "seed", "params": {key: value}, "overrides": [...]}``."""
        if not 0 <= index < self.total:
            raise IndexError(index)
        cfg = self.cfg
        g, j = divmod(index, cfg["runs"])
        pos = {}
        rem = g
        for p in reversed(self.grid):        # the last grid parameter varies fastest
            rem, pos[p["key"]] = divmod(rem, len(p["grid"]))
        seed = int(np.random.SeedSequence(cfg["seed"], spawn_key=(index, 0)).generate_state(1)[0] >> 1)
        rng = np.random.default_rng(np.random.SeedSequence(cfg["seed"], spawn_key=(index, 1)))
        values = {}
        for p in self.params:
            if p["grid"] is not None:
                v = p["grid"][pos[p["key"]]]
            elif p["values"] is not None:
                v = p["values"][j % len(p["values"])]
            else:
                v = _draw(rng, p)
            if p["scale"]:
                v = _scaled(self._base_values[p["key"]], v, self.path, p["key"])
            values[p["key"]] = v
        ovr = list(cfg["set"])
        keys = [p["key"] for p in self.params]
        if cfg["vary_seed"] and "run.seed" not in keys:
            ovr.append(f"run.seed={seed}")
        else:
            seed = values.get("run.seed", self.base_cfg["run"]["seed"])
        ovr += [f"{k}={toml_value(v)}" for k, v in values.items()]
        return {"index": index, "seed": int(seed), "params": values, "overrides": ovr}


def _draw(rng, p):
    shape = tuple(p["shape"]) if p["shape"] else None
    d = p["dist"]
    if d == "uniform":
        v = rng.uniform(p["low"], p["high"], size=shape)
    elif d == "loguniform":
        v = np.exp(rng.uniform(math.log(p["low"]), math.log(p["high"]), size=shape))
        v = np.clip(v, p["low"], p["high"])   # exp(log(x)) may round just outside
    else:
        lo = -math.inf if p["low"] is None else p["low"]
        hi = math.inf if p["high"] is None else p["high"]
        n = 1 if shape is None else int(np.prod(shape))
        out = np.empty(n)
        for i in range(n):
            for _ in range(10000):
                x = rng.normal(p["mean"], p["sd"])
                if lo <= x <= hi:
                    break
            else:
                raise ScenarioError(None, p["key"], "a normal truncation [low, high] with a usable probability",
                                    (lo, hi), has_got=True)
            out[i] = x
        v = out[0] if shape is None else out.reshape(shape)
    return float(v) if shape is None else v.tolist()


# ---------------------------------------------------------------- engine choice
KNOWN_TABLES = ("meta", "run", "plant", "actuator", "channels", "controller")


def choose_engine(plan):
    """``(engine, reason)``: the engine a sweep uses and why, in words."""
    want = plan.cfg["engine"]
    why = batched.unsupported(plan.base_cfg)
    if why is None:
        for p in plan.params:
            top = p["key"].split(".", 1)[0]
            if top not in KNOWN_TABLES:
                why = f"varied key {p['key']!r} (not modelled by the batched engine)"
                break
            if p["key"].endswith(("estimator.enabled", "identification.enabled")):
                why = f"varied key {p['key']!r} (estimator / identification are not batched)"
                break
    if why is None:
        extra = [m for m in plan.cfg["metrics"] if m not in batched.METRICS]
        if extra:
            why = f"metric {extra[0]!r} (not computed by the batched engine)"
    if want == "single":
        return "single", "engine = 'single' in the sweep file"
    if why is None:
        return "batched", "linear plant and mfsmc_siso, every varied key and metric supported"
    if want == "batched":
        raise ScenarioError(plan.path, "sweep.engine", "a base scenario and parameters the batched engine can "
                            f"run ({why})", "batched")
    return "single", f"single runs: the batched engine cannot run this sweep ({why})"


# ---------------------------------------------------------------- workers
_BASE_DOCS = {}


def _base_doc(base, set_overrides):
    key = (str(base), tuple(set_overrides))
    doc = _BASE_DOCS.get(key)
    if doc is None:
        doc = scn.apply_overrides(scn.read_scenario(base), set_overrides, base)
        _BASE_DOCS[key] = doc
    return doc


def _metric_row(i, seed, summary, engine, plan_info):
    row = {"run": i, "seed": seed, "status": summary["status"], "reason": summary["reason"],
           "t_stop_s": summary["t_stop_s"] if summary["status"] != "ok" else None, "engine": engine}
    for y in plan_info["outputs"]:
        m = summary.get("channels", {}).get(y, {})
        for name in plan_info["metrics"]:
            row[f"{y}.{name}"] = m.get(name)
    return row


def _error_row(i, seed, exc, engine, plan_info):
    return _metric_row(i, seed, {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "t_stop_s": None,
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
                    singles.append((i, seed, ovr))
                    continue
                specs.append(batched.run_spec(cfg, base))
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
                    rows.append(_metric_row(i, seed, res.summary, "batched", info))
                    if res.decimated is not None:
                        S = info["history_len"]
                        dec[i] = {k: _fit(v, S) for k, v in res.decimated.items() if k != "t_s"}
                    if res.log is not None:
                        logs[i] = res.log
    else:
        singles = list(job["runs"])
    if singles:
        from .runner import run_scenario
    for i, seed, ovr in singles:
        try:
            out = run_scenario(base, ovr, figures=False)
        except Exception as exc:  # noqa: BLE001
            rows.append(_error_row(i, seed, exc, "single", info))
            continue
        rows.append(_metric_row(i, seed, out.summary, "single", info))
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


# ---------------------------------------------------------------- backends
WORKER_DIED = "worker process died"
RUN_ATTEMPTS = 2
"""Worker deaths a one-run job may cause before its row is ``failed``: it runs once more, on another worker
process (Dask too retries a task whose worker died, ``distributed.scheduler.allowed-failures`` times)."""


def _death_reason(exitcode):
    """The ``reason`` of a run whose worker process died with ``exitcode`` (negative: killed by a signal)."""
    return f"{WORKER_DIED} ({workerpool.exit_text(exitcode)}) while running this run"


def _failed_result(job, reason):
    """The result of a one-run job whose worker died: a ``failed`` row, no histories."""
    (i, seed, _), = job["runs"]
    row = _metric_row(i, seed, {"status": "failed", "reason": reason, "t_stop_s": None, "channels": {}},
                      job["engine"], job["info"])
    return {"rows": [row], "dec": {}, "logs": {}, "wall_s": 0.0}


def _split_job(job):
    """One job per run of ``job`` (to find the run that kills its worker)."""
    return [dict(job, runs=[r]) for r in job["runs"]]


def _runs_text(job):
    idx = [r[0] for r in job["runs"]]
    return f"run {idx[0]}" if len(idx) == 1 else f"{len(idx)} runs ({idx[0]}..{idx[-1]})"


def _respawn_error(deaths):
    """The message of the ``processes`` backend giving up on workers that keep dying without running a job."""
    codes = "; ".join(f"{workerpool.exit_text(code)} {when}" for when, code in deaths)
    text = (f"the sweep's worker processes keep dying without running a job ({len(deaths)} in a row: {codes}). ")
    if any(when == workerpool.BEFORE_READY for when, _ in deaths):
        text += ("A worker that dies before it is ready could not start: check its traceback on stderr, that "
                 "`python -c 'import flightmfsmc.sweep'` works with this interpreter, and that a script calling "
                 "run_sweep keeps its code under `if __name__ == '__main__':` (the workers are spawned and "
                 "import the main module). ")
    if any(when != workerpool.BEFORE_READY for when, _ in deaths):
        text += ("Workers killed while idle are killed from outside the sweep: check the OOM killer (dmesg), "
                 "memory and process limits (ulimit, cgroups) and other programs sending signals. ")
    return text + "The rows already written are kept: run again with --resume."


def _run_processes(jobs, n, on_result, say):
    """The ``processes`` backend: ``n`` spawned workers, one job each at a time (:mod:`flightmfsmc.workerpool`).

    A worker that dies (a segfault in JSBSim, ``os._exit``, the OOM killer) takes only its own job with
    it, and the parent knows which job and the exit code.  Each worker acknowledges a job (``start``)
    before it runs it; a worker that dies before that (or that cannot be sent the job) ran nothing, so
    its job goes back to the front of the queue unblamed.  A worker that dies while running a job of
    several runs has them run again one per job, so the run that kills its worker is the only one
    blamed; a one-run job that kills its worker runs once more on another worker process
    (:data:`RUN_ATTEMPTS`) and becomes a ``failed`` row if it kills that one too.  Every dead worker is
    replaced and the sweep goes on; only workers that keep dying without starting a job (more than ``n``
    + :data:`flightmfsmc.workerpool.SPARE_RESPAWNS` in a row, e.g. a worker that cannot import the
    package, or the OOM killer) end it with a ``RuntimeError`` naming their exit codes and what to check.

    When a worker reports an exception (``run_job`` itself failed, not a run), the results already
    received in that round are written (``on_result``) before it is raised.
    """
    kills = {}      # run index -> worker deaths it caused as a one-run job

    def on_death(job, code):
        """The worker died while running ``job``: split it, retry it, or record its run ``failed``."""
        reason = _death_reason(code)
        if len(job["runs"]) > 1:
            say(f"{reason}: {_runs_text(job)}; running them again one per job to find the run")
            return _split_job(job)
        i = job["runs"][0][0]
        kills[i] = kills.get(i, 0) + 1
        if kills[i] < RUN_ATTEMPTS:
            say(f"{reason}: {_runs_text(job)}; retrying it once on another worker process")
            return [job]
        say(f"{reason}: {_runs_text(job)} recorded as failed (it took {kills[i]} worker processes with it)")
        return _failed_result(job, reason)

    workerpool.run_pool(jobs, run_job, n, on_result, on_death, describe=_runs_text, say=say,
                        name="sweep worker process", give_up=lambda deaths: RuntimeError(_respawn_error(deaths)))


def _dask_death_reason(exc):
    """The ``reason`` of a run whose Dask task raised ``KilledWorker`` ``exc``: a fixed text with Dask's
    retry count (``allowed-failures``), never the message (it names the task key and a worker address)."""
    retries = getattr(exc, "allowed_failures", None)
    how = f" after {retries} retries" if isinstance(retries, int) else ""
    return f"{WORKER_DIED} while running this run (dask KilledWorker{how})"


def _run_dask(jobs, workers, scheduler, on_result, say):
    """The ``dask`` backend.

    A task whose workers die raises ``KilledWorker`` once Dask has retried it on other workers
    (``distributed.scheduler.allowed-failures`` times, default 3): a one-run job becomes a ``failed`` row
    whose reason is a fixed text (:func:`_dask_death_reason`; Dask's own message, with the task key and
    the last worker's address, goes to ``say`` only, so the table is deterministic), the runs of a larger
    job run again one per task.
    """
    try:
        import dask
        from dask.distributed import Client, KilledWorker, LocalCluster, as_completed
    except ImportError:
        raise ScenarioError(None, "--backend", "dask installed (pip install 'flightmfsmc[sweep]')", "dask") \
            from None
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # a worker holds only the task it runs, so a worker's death counts against that task alone
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(run_job, jobs, pure=False)
        job_of = {f.key: job for f, job in zip(futures, jobs)}
        pending = as_completed(futures)
        try:
            for fut in pending:
                try:
                    res = fut.result()
                except KilledWorker as exc:
                    job = job_of.pop(fut.key)
                    reason = _dask_death_reason(exc)
                    say(f"{WORKER_DIED} (dask KilledWorker: {exc})")
                    if len(job["runs"]) > 1:
                        say(f"{WORKER_DIED} (dask KilledWorker): {_runs_text(job)}; running them again one per "
                            "task to find the run")
                        parts = _split_job(job)
                        more = client.map(run_job, parts, pure=False)
                        job_of.update({f.key: j for f, j in zip(more, parts)})
                        futures += more
                        pending.update(more)
                        continue
                    say(f"{WORKER_DIED} (dask KilledWorker): {_runs_text(job)} recorded as failed")
                    res = _failed_result(job, reason)
                on_result(res)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _execute(jobs, backend, workers, scheduler, on_result, log=None):
    """Run ``jobs`` on a backend, calling ``on_result(result)`` in the calling process as each finishes."""
    say = log or (lambda msg: print(msg, file=sys.stderr))
    if backend == "local":
        for job in jobs:
            on_result(run_job(job))
        return
    if backend == "processes":
        _run_processes(jobs, workers or os.cpu_count() or 1, on_result, say)
        return
    if backend == "dask":
        _run_dask(jobs, workers, scheduler, on_result, say)
        return
    raise ScenarioError(None, "--backend", "one of " + ", ".join(BACKENDS), backend)


# ---------------------------------------------------------------- the results table
class Table:
    """The incremental results table of a sweep directory (CSV, or Parquet part files with pyarrow).

    Parameters
    ----------
    out_dir : str or Path
    columns : list of str
    fmt : {"csv", "parquet"}
    kinds : dict, optional
        ``{column: "float" | "bool" | "text"}`` (the parameter columns, :attr:`Plan.column_kinds`):
        :meth:`read` returns those columns with that type whatever the file holds, so a CSV table
        (where ``2.0`` is written ``2``) and a Parquet table read back the same.
    """

    def __init__(self, out_dir, columns, fmt, kinds=None):
        self.dir = Path(out_dir)
        self.columns = list(columns)
        self.fmt = fmt
        self.kinds = dict(kinds or {})
        if fmt == "parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ScenarioError(None, "sweep.format", "pyarrow installed for 'parquet' (or format = 'csv')",
                                    fmt) from None
        self.csv = self.dir / "runs.csv"
        self.parts = self.dir / "runs_parts"

    def clear(self):
        if self.csv.exists():
            self.csv.unlink()
        if self.parts.is_dir():
            for p in [*self.parts.glob("*.parquet"), *self.parts.glob(".part-*.tmp")]:
                p.unlink()

    def repair(self):
        """Drop a partial last line (CSV) or the temporary part file (Parquet) left by an interrupted write."""
        if self.csv.exists():
            data = self.csv.read_bytes()
            if data and not data.endswith(b"\n"):
                self.csv.write_bytes(data[:data.rfind(b"\n") + 1])
        if self.parts.is_dir():
            for p in self.parts.glob(".part-*.tmp"):
                p.unlink()

    def append(self, rows):
        if not rows:
            return
        df = pd.DataFrame(rows).reindex(columns=self.columns)
        if self.fmt == "parquet":
            self.parts.mkdir(parents=True, exist_ok=True)
            first = int(df["run"].min())
            tmp = self.parts / f".part-{first:08d}-{os.getpid()}.tmp"
            for c in df.columns:
                if df[c].dtype == object and pd.api.types.infer_dtype(df[c], skipna=True) in ("mixed", "mixed-integer"):
                    df[c] = df[c].map(_text_cell)   # e.g. values = [2.0, "bad"]: text, as the CSV holds it
            df.to_parquet(tmp, index=False)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            tmp.replace(self.parts / f"part-{first:08d}-{len(df):06d}-{time.time_ns()}.parquet")
            return
        header = not self.csv.exists() or self.csv.stat().st_size == 0
        text = df.to_csv(index=False, header=header, float_format="%.17g", lineterminator="\n")
        with open(self.csv, "a", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())

    def read(self):
        if self.fmt == "parquet":
            parts = sorted(self.parts.glob("part-*.parquet")) if self.parts.is_dir() else []
            if not parts:
                return pd.DataFrame(columns=self.columns)
            frames = []
            for p in parts:
                f = pd.read_parquet(p)
                # a column without a value in this part (pyarrow's null type, read as object) must not make the
                # whole column object: it takes its type from the other parts (float NaN if none, as in a CSV)
                frames.append(f[[c for c in f.columns if not (f[c].dtype == object and f[c].isna().all())]])
            df = pd.concat(frames, ignore_index=True).reindex(columns=self.columns)
        else:
            if not self.csv.exists() or self.csv.stat().st_size == 0:
                return pd.DataFrame(columns=self.columns)
            # only an empty cell is missing: a text parameter "nan" or "NA" stays text, as in Parquet, and in a
            # text parameter's column an empty cell is the empty string (Parquet keeps "" too)
            try:
                df = self._read_csv(self.csv)
            except (ValueError, UnicodeDecodeError, pd.errors.ParserError):
                df = self._salvage()
        for c, k in self.kinds.items():
            if c in df and len(df):
                df[c] = df[c].astype(_READ_TYPES[k])
        df = df.drop_duplicates(subset="run", keep="first")
        return df.sort_values("run", kind="stable").reset_index(drop=True)

    def _read_csv(self, source):
        header = pd.read_csv(source, nrows=0).columns
        if hasattr(source, "seek"):
            source.seek(0)
        na = {c: [""] for c in header if self.kinds.get(c) != "text"}
        return pd.read_csv(source, dtype={c: _READ_TYPES[k] for c, k in self.kinds.items()},
                           keep_default_na=False, na_values=na)

    def _salvage(self):
        """``runs.csv`` with damaged lines: keep every line that reads alone, set the file aside, say how many.

        The damaged file is kept as ``runs.csv.damaged``; ``runs.csv`` is rewritten with the good lines, so
        the runs of the dropped lines are run again (a resume is exact: the same seed, the same row).
        """
        import io

        raw = self.csv.read_bytes().split(b"\n")
        head, lines = raw[0], [ln for ln in raw[1:] if ln]
        good, bad = [], []
        for i, ln in enumerate(lines, start=2):
            try:
                one = self._read_csv(io.BytesIO(head + b"\n" + ln + b"\n"))
                if len(one) != 1 or list(one.columns) != list(self.columns):
                    raise ValueError("not one row of the table's columns")
                int(one["run"].iloc[0])          # the run number: what a resume keys on
                good.append(ln)
            except (ValueError, UnicodeDecodeError, pd.errors.ParserError):
                bad.append(i)
        if bad and not good:
            raise ScenarioError(self.csv, None, "a sweep table written by 'flightmfsmc sweep' (no line reads); "
                                "remove it or run without --resume")
        damaged = self.csv.with_name(self.csv.name + ".damaged")
        self.csv.replace(damaged)
        self.csv.write_bytes(head + b"\n" + b"".join(ln + b"\n" for ln in good))
        print(f"flightmfsmc: warning: {self.csv}: {len(bad)} damaged line(s) left out (line "
              + ", ".join(map(str, bad[:10])) + (", ..." if len(bad) > 10 else "") + f"; the file as it was is "
              f"{damaged.name}); their runs are run again", file=sys.stderr)
        return self._read_csv(self.csv)

    def done(self):
        df = self.read()
        return set(int(r) for r in df["run"]) if len(df) else set()


_READ_TYPES = {"float": "float64", "bool": "bool", "text": str}


def _text_cell(v):
    """A cell of a column of mixed types as the text a CSV table holds (missing values stay missing)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    return str(v)


def _fingerprint(plan):
    text = json.dumps({"sweep": plan.cfg, "base": plan.base_doc}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _history_setup(plan):
    run = plan.base_cfg["run"]
    n_steps = int(round(run["t_final_s"] / run["dt_s"]))
    samples = plan.cfg["history_samples"]
    if samples <= 0:
        return 0, 0, run["dt_s"]
    every = max(1, int(math.ceil(n_steps / max(1, samples - 1))))
    return every, n_steps // every + 1, run["dt_s"]


# ---------------------------------------------------------------- the sweep
def run_sweep(path, out_dir, backend="local", workers=None, scheduler=None, resume=False, progress=True,
              figures=True, callback=None, log=None):
    """Run a sweep file; write its table, histories and aggregates; return the table.

    Parameters
    ----------
    path : str or Path
        Sweep file (``[sweep]`` with ``[[sweep.params]]``).
    out_dir : str or Path
        Output directory: ``runs.csv`` (rows appended as jobs finish), ``table.csv`` (sorted by run),
        ``sweep.json``, ``aggregate.json``, ``aggregate.md``, ``percentiles.csv``, ``worst.csv``,
        ``histograms.csv``, ``envelopes.csv``, ``histories/`` (kept runs' logs), ``decimated/``,
        figures.
    backend : {"local", "processes", "dask"}
    workers : int, optional
        Worker processes (``processes``; ``dask`` local cluster); default the CPU count.
    scheduler : str, optional
        Dask scheduler address (default: a local cluster).
    resume : bool
        Keep the rows already in ``runs.csv`` (same sweep file and base) and run only the others.
    progress : bool
        Show a progress bar (runs done, failures, time left) on stderr.
    figures : bool
        Draw the histogram and envelope figures.
    callback : callable, optional
        ``callback(n_done)`` after each job's rows are written (tests interrupt a sweep with it).
    log : callable, optional
        Where notes go (default: ``print`` to stderr).

    Returns
    -------
    pandas.DataFrame
        One row per run, sorted by ``run``: ``run, seed, status, reason, t_stop_s, engine``, the
        parameters (``param.<key>``) and the metrics (``<output>.<metric>``).

    Raises
    ------
    ScenarioError
        Bad sweep file or base scenario, a resume of another sweep, an unknown backend.
    """
    say = log or (lambda msg: print(msg, file=sys.stderr))
    if backend not in BACKENDS:
        raise ScenarioError(None, "--backend", "one of " + ", ".join(BACKENDS), backend)
    cfg, path = load_sweep(path)
    plan = Plan(cfg, path)
    engine, why = choose_engine(plan)
    say(f"sweep {path.name}: {plan.total} runs, engine {engine} ({why}), backend {backend}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = list(cfg["metrics"])
    param_cols = [f"param.{p['key']}" for p in plan.params]
    metric_cols = [f"{y}.{m}" for y in plan.outputs for m in metrics]
    table = Table(out, list(FIXED_COLUMNS) + param_cols + metric_cols, cfg["format"], kinds=plan.column_kinds)
    every, S, dt = _history_setup(plan)
    signals = []
    for ch in plan.base_cfg["channels"].values():
        signals += [ch["y"], f"{ch['y']}_ref", f"{ch['input']}_cmd"]
    fp = _fingerprint(plan)
    meta_path = out / "sweep.json"
    dec_dir, hist_dir = out / "decimated", out / "histories"
    if resume and meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("fingerprint") != fp:
            raise ScenarioError(path, None, f"the sweep that wrote {out} (resume=True needs the same sweep file and "
                                "base scenario; run without resume to start again)")
        table.repair()
        done = table.done()
    else:
        table.clear()
        for d in (dec_dir, hist_dir):
            if d.is_dir():
                for p in d.iterdir():
                    p.unlink()
        done = set()
    meta = {"sweep_file": str(path), "base": str(plan.base), "title": cfg["title"], "total_runs": plan.total,
            "grid_size": plan.grid_size, "engine": engine, "engine_reason": why, "backend": backend,
            "fingerprint": fp, "history_every": every, "history_len": S, "dt_s": dt}
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    todo = [i for i in range(plan.total) if i not in done]
    if done:
        say(f"resume: {len(done)} runs already recorded, {len(todo)} to run")
    info = {"metrics": metrics, "outputs": plan.outputs, "history_every": every, "history_len": S,
            "history_signals": signals, "keep": [i for i in cfg["keep_histories"] if i < plan.total]}
    n_workers = 1 if backend == "local" else (workers or os.cpu_count() or 1)
    if engine == "batched":
        size = max(1, min(cfg["batch_size"], math.ceil(len(todo) / n_workers) if todo else 1))
    else:
        size = 1
    jobs, cells = [], {}
    for a in range(0, len(todo), size):
        runs = []
        for i in todo[a:a + size]:
            r = plan.run(i)
            runs.append((i, r["seed"], r["overrides"]))
            cells[i] = plan.cells(r["params"])
        jobs.append({"base": str(plan.base), "set": list(cfg["set"]), "engine": engine, "runs": runs, "info": info})
    bar = _progress(plan.total, len(done), progress)
    failures = [0]
    if len(done):
        prev = table.read()
        failures[0] = int((prev["status"] != "ok").sum())
    n_done = [len(done)]
    dec_dir.mkdir(exist_ok=True)
    hist_dir.mkdir(exist_ok=True)
    walls = []

    def on_result(res):
        rows = res["rows"]
        for row in rows:
            row.update(cells.pop(int(row["run"]), {}))
        if res["dec"]:
            ids = sorted(res["dec"])
            arrays = {s: np.array([res["dec"][i][s] for i in ids]) for s in signals}
            first = ids[0]
            np.savez(dec_dir / f"part-{first:08d}-{time.time_ns()}.npz", runs=np.array(ids), **arrays)
        for i, lg in res["logs"].items():
            write_log(lg, hist_dir / f"run_{i:06d}.csv")
        table.append(rows)
        walls.append(res["wall_s"])
        n_done[0] += len(rows)
        failures[0] += sum(1 for r in rows if r["status"] != "ok")
        if bar is not None:
            bar.update(len(rows))
            bar.set_postfix(failures=failures[0])
        if callback is not None:
            callback(n_done[0])

    t0 = time.perf_counter()
    try:
        _execute(jobs, backend, workers, scheduler, on_result, log=say)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    df = table.read()
    df.to_csv(out / "table.csv", index=False, float_format="%.17g")
    meta.update({"wall_s_last_session": wall, "runs_this_session": len(todo), "job_wall_s_sum": float(sum(walls))})
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    aggregate(df, plan, out, metric_cols, signals, figures=figures)
    return df


def _progress(total, initial, enabled):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True)


# ---------------------------------------------------------------- aggregation
def _numeric(s):
    v = pd.to_numeric(s, errors="coerce").to_numpy(dtype=float)
    return v[np.isfinite(v)]


def rerun_command(plan, row):
    """The ``flightmfsmc run`` command line that re-runs one row of the table as a single scenario."""
    r = plan.run(int(row["run"]))
    base = plan.base
    try:
        base_txt = str(base.relative_to(Path.cwd()))
    except ValueError:
        base_txt = str(base)
    return "flightmfsmc run " + shlex.quote(base_txt) + "".join(f" --set {shlex.quote(o)}" for o in r["overrides"])


def aggregate(df, plan, out_dir, metric_cols, signals=(), figures=True):
    """Percentiles, failure rate, worst cases, histograms and envelopes of a sweep table; written to ``out_dir``.

    Returns
    -------
    dict
        What ``aggregate.json`` holds.
    """
    out = Path(out_dir)
    n = len(df)
    status = df["status"].astype(str) if n else pd.Series([], dtype=str)
    fail = int((status != "ok").sum())
    pct = []
    for c in metric_cols:
        v = _numeric(df[c]) if c in df else np.array([])
        if v.size:
            p5, p50, p95 = np.percentile(v, [5, 50, 95])
            pct.append({"metric": c, "n": int(v.size), "p5": p5, "p50": p50, "p95": p95, "min": float(v.min()),
                        "max": float(v.max())})
        else:
            pct.append({"metric": c, "n": 0, "p5": None, "p50": None, "p95": None, "min": None, "max": None})
    pd.DataFrame(pct).to_csv(out / "percentiles.csv", index=False, float_format="%.10g")
    worst_metric = plan.cfg["worst_metric"] or (f"{plan.outputs[0]}.max_error_pct" if plan.outputs else "")
    worst = []
    if n and plan.cfg["worst"] > 0:
        score = pd.to_numeric(df[worst_metric], errors="coerce") if worst_metric in df else pd.Series(np.nan, df.index)
        failed = status != "ok"
        order = sorted(range(n), key=lambda i: (0 if failed.iloc[i] else 1,
                                                -(score.iloc[i] if np.isfinite(score.iloc[i]) else -np.inf),
                                                int(df["run"].iloc[i])))
        for i in order[:plan.cfg["worst"]]:
            row = df.iloc[i]
            worst.append({"run": int(row["run"]), "status": row["status"],
                          "reason": None if pd.isna(row["reason"]) else row["reason"],
                          worst_metric: None if not np.isfinite(score.iloc[i]) else float(score.iloc[i]),
                          "params": {p["key"]: _cell(plan.run(int(row["run"]))["params"][p["key"]])
                                     for p in plan.params},
                          "command": rerun_command(plan, row)})
    pd.DataFrame([{**{k: v for k, v in w.items() if k != "params"}, **{f"param.{k}": v for k, v in w["params"].items()}}
                  for w in worst]).to_csv(out / "worst.csv", index=False)
    hist_rows = []
    for c in metric_cols:
        v = _numeric(df[c]) if c in df else np.array([])
        if v.size:
            try:
                counts, edges = np.histogram(v, bins=20)
            except ValueError:      # a range too wide for 20 finite bins (values near +-1e308): one bin
                counts, edges = np.array([v.size]), np.array([v.min(), v.max()])
            hist_rows += [{"metric": c, "bin_low": edges[j], "bin_high": edges[j + 1], "count": int(counts[j])}
                          for j in range(len(counts))]
    hist = pd.DataFrame(hist_rows, columns=["metric", "bin_low", "bin_high", "count"])
    hist.to_csv(out / "histograms.csv", index=False, float_format="%.10g")
    env = envelopes(out, signals)
    if env is not None:
        env.to_csv(out / "envelopes.csv", index=False, float_format="%.10g")
    agg = {"title": plan.cfg["title"], "runs": n, "failures": fail, "failure_rate": fail / n if n else None,
           "stopped": int((status == "stopped").sum()), "errors": int((status == "error").sum()),
           "worker_deaths": int((status == "failed").sum()),
           "engines": {k: int(v) for k, v in df["engine"].value_counts().items()} if n else {},
           "percentiles": pct, "worst_metric": worst_metric, "worst": worst}
    (out / "aggregate.json").write_text(json.dumps(agg, indent=2, default=_json_default) + "\n")
    (out / "aggregate.md").write_text(_markdown(agg))
    if figures:
        from .plotting import sweep_envelope_figure, sweep_histogram_figure

        for c in metric_cols:
            if c.endswith(".max_error_pct") and (hist["metric"] == c).any():
                sweep_histogram_figure(hist[hist["metric"] == c], c, out / f"hist_{c}.png", plan.cfg["title"])
        if env is not None:
            for s in signals:
                if f"{s}_p50" in env and not s.endswith("_ref"):
                    sweep_envelope_figure(env, s, out / f"envelope_{s}.png", plan.cfg["title"])
    return agg


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)


def envelopes(out_dir, signals):
    """Median and 5-95 % band of the decimated histories in ``out_dir/decimated`` (``None`` without any)."""
    d = Path(out_dir) / "decimated"
    parts = sorted(d.glob("part-*.npz")) if d.is_dir() else []
    meta = json.loads((Path(out_dir) / "sweep.json").read_text())
    if not parts or not meta.get("history_len"):
        return None
    seen, data = set(), {s: [] for s in signals}
    for p in parts:
        z = np.load(p)
        runs = z["runs"]
        fresh = np.array([int(r) not in seen for r in runs])
        seen.update(int(r) for r in runs)
        for s in signals:
            if s in z.files:
                data[s].append(z[s][fresh])
    t = np.arange(meta["history_len"]) * meta["history_every"] * meta["dt_s"]
    env = {"t_s": t}
    for s, blocks in data.items():
        if not blocks:
            continue
        a = np.vstack(blocks)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                q = np.nanpercentile(a, [5, 50, 95], axis=0)
        env[f"{s}_p5"], env[f"{s}_p50"], env[f"{s}_p95"] = q
        env[f"{s}_n"] = np.sum(np.isfinite(a), axis=0)
    return pd.DataFrame(env)


def _fmt(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _markdown(agg):
    lines = [f"# Sweep: {agg['title'] or ''}".rstrip(), "",
             f"{agg['runs']} runs, {agg['failures']} failed ({_fmt(agg['failure_rate'])}: "
             f"{agg['stopped']} stopped, {agg['errors']} errors"
             + (f", {agg['worker_deaths']} worker deaths" if agg["worker_deaths"] else "")
             + f"); engines {agg['engines']}", "",
             "| metric | n | p5 | p50 | p95 | min | max |", "|---|---|---|---|---|---|---|"]
    for p in agg["percentiles"]:
        lines.append(f"| {p['metric']} | {p['n']} | {_fmt(p['p5'])} | {_fmt(p['p50'])} | {_fmt(p['p95'])} | "
                     f"{_fmt(p['min'])} | {_fmt(p['max'])} |")
    if agg["worst"]:
        lines += ["", f"## Worst cases by {agg['worst_metric']} (failures first)", ""]
        for w in agg["worst"]:
            lines.append(f"- run {w['run']}: {w['status']}" + (f" ({w['reason']})" if w["reason"] else "")
                         + f", {agg['worst_metric']} = {_fmt(w.get(agg['worst_metric']))}, params "
                         + json.dumps(w["params"]))
            lines.append(f"  `{w['command']}`")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- command line
def add_sweep_parser(subparsers):
    """Add the ``sweep`` subcommand to an ``argparse`` subparsers object; it calls :func:`main_sweep`."""
    sw = subparsers.add_parser("sweep", help="run a sweep file (grids, lists, random parameters) and aggregate it")
    sw.add_argument("sweep", help="sweep TOML file ([sweep] with [[sweep.params]])")
    sw.add_argument("--backend", default="local", choices=BACKENDS, help="local (default), processes or dask")
    sw.add_argument("--workers", type=int, help="worker processes (processes, local dask cluster)")
    sw.add_argument("--scheduler", help="dask scheduler address (default: a local cluster)")
    sw.add_argument("--resume", action="store_true", help="keep the runs already in OUT/runs.csv")
    sw.add_argument("--out", help="output directory (default runs/sweep_<file name>)")
    sw.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sw.set_defaults(func=main_sweep)
    return sw


def main_sweep(args):
    """``flightmfsmc sweep``: run :func:`run_sweep` from parsed arguments; print the aggregate; return 0.

    ``args`` has ``sweep``, ``backend``, ``workers``, ``scheduler``, ``resume``, ``out`` and optionally
    ``no_figures``.  Returns 0 when the sweep finished (failed runs are results, not errors); bad
    input raises :class:`ScenarioError` (exit 2 in the CLI).
    """
    out = args.out or str(Path("runs") / f"sweep_{Path(args.sweep).stem}")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(None, "--workers", "an integer >= 1", args.workers)
    run_sweep(args.sweep, out, backend=args.backend, workers=args.workers, scheduler=args.scheduler,
              resume=args.resume, progress=sys.stderr.isatty(), figures=not getattr(args, "no_figures", False))
    print((Path(out) / "aggregate.md").read_text())
    print(f"wrote {out}/table.csv, runs.csv, aggregate.md, aggregate.json, percentiles.csv, worst.csv, "
          "histograms.csv, envelopes.csv")
    return 0
