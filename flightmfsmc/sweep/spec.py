"""The sweep file: its keys, their schemas and the validation of a ``[sweep]`` table.

Owns the format of a sweep file (a ``[sweep]`` table naming a base scenario, the seed, the number of
runs, the metrics kept, the engine, and ``[[sweep.params]]`` varied as lists, grids or random
distributions, optionally scaling the base value): :data:`SWEEP_SCHEMA`, :data:`PARAM_SCHEMA`, the
limits on its size and :func:`load_sweep`.  It is the lowest module of :mod:`flightmfsmc.sweep`: it
reads and checks a file and must not import the other sweep modules, run a scenario, nor write
anything.
"""
from __future__ import annotations

import math
from pathlib import Path

from .. import scenario as scn
from ..errors import ScenarioError
from ..schema import Field, ListOf, validate

__all__ = ["MAX_RUNS", "MAX_SHAPE_VALUES", "DISTRIBUTIONS", "ENGINES", "DEFAULT_METRICS", "PARAM_SCHEMA",
           "SWEEP_SCHEMA", "load_sweep"]


DISTRIBUTIONS = ("uniform", "normal", "loguniform")
ENGINES = ("auto", "batched", "single")
DEFAULT_METRICS = ("max_error_pct", "rms_error", "max_abs_u", "max_abs_u_rate", "total_variation_u",
                   "chatter_index", "sliding_condition_pct", "phi_min", "phi_max", "overshoot_pct",
                   "rise_time_s", "settling_time_s")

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
                    doc="auto: the batched engine when it can run the base and every varied key (a linear plant or a "
                        "compiled example system)"),
    "batch_size": Field("int", 1000, low=1, doc="runs per job (batched engine) and per incremental write"),
    "vary_seed": Field("bool", True, doc="give each run its own run.seed drawn from the sweep seed"),
    "keep_histories": Field("any", [], doc="run indices whose full log is written to histories/"),
    "history_samples": Field("int", 101, low=0, doc="decimated samples per run for the envelopes (0: none)"),
    "format": Field("str", "csv", choices=("csv", "parquet"), doc="results table format (parquet needs pyarrow)"),
    "worst": Field("int", 5, low=0, doc="worst cases listed"),
    "worst_metric": Field("str", "", doc="column ranking the worst cases (default: first channel's max_error_pct)"),
    "params": ListOf(PARAM_SCHEMA, doc="the varied keys"),
}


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
