"""Summaries across the runs of a sweep: percentiles, failure rate, worst cases, histograms and envelopes.

Owns :func:`aggregate` (``percentiles.csv``, ``worst.csv`` with the command that re-runs each worst
case, ``histograms.csv``, ``envelopes.csv``, ``aggregate.json``, ``aggregate.md`` and the figures,
drawn by :mod:`flightmfsmc.plotting`), :func:`envelopes` and :func:`rerun_command`.  It reads a
finished table and the decimated histories; it must not run scenarios, change the results table
nor import matplotlib or the other sweep modules.
"""
from __future__ import annotations

import json
import math
import shlex
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["rerun_command", "aggregate", "envelopes"]


def _cell(v):
    """A parameter value as JSON-friendly data (lists as JSON text), for ``aggregate.json`` and ``worst.csv``."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return json.dumps(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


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
        from ..plotting import sweep_envelope_figure, sweep_histogram_figure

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
