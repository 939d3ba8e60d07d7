"""The runs of a sweep: every run's parameter values, seed and override list, from the sweep file alone.

Owns :class:`Plan` (the deterministic expansion of grids, lists and draws into runs ``0 ..
total - 1``, each with its seed and ``key=value`` overrides), :func:`toml_value` (a value as the
text of an override) and how the results table holds each parameter (the column kinds).  It must
not run a scenario, choose an engine or write files, and imports only :mod:`flightmfsmc.sweep.spec`
of the sweep modules.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np

from .. import scenario as scn
from ..errors import ScenarioError
from .spec import MAX_RUNS

__all__ = ["toml_value", "Plan"]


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
        try:
            self.base_doc = scn.apply_overrides(copy.deepcopy(doc), cfg["set"], self.base)
            self.base_cfg = scn.resolve(self.base_doc, self.base)
        except ScenarioError as exc:
            if not cfg["set"]:
                raise
            try:            # the base scenario alone: its own error is its file's, not the sweep's
                scn.resolve(doc, self.base)
            except ScenarioError:
                raise exc from None
            raise ScenarioError(self.path, "sweep.set", f"overrides that the base scenario {self.base.name} accepts "
                                f"({exc})", cfg["set"]) from None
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
