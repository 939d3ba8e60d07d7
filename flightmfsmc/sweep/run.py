"""One sweep from file to aggregates: :func:`run_sweep`, which puts the other sweep modules together.

Owns the sweep directory's life: the plan and engine of the sweep, the jobs (runs grouped by batch
size), the resume of an interrupted sweep (``sweep.json`` fingerprint of the sweep file and base
scenario), the decimated and kept histories written as results arrive, the progress bar, then the
sorted ``table.csv`` and the aggregation.  Only :mod:`flightmfsmc.sweep.cli` imports it; it must
not change scenario files, plants or controllers, nor import matplotlib.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..logio import write_log
from .aggregation import aggregate
from .backends import BACKENDS, execute
from .jobs import choose_engine
from .plan import Plan
from .spec import load_sweep
from .table import FIXED_COLUMNS, Table

__all__ = ["run_sweep"]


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
        execute(jobs, backend, workers, scheduler, on_result, log=say)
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
