"""Run one scenario and write its outputs: the Python API behind ``flightmfsmc run``.

Owns :func:`run_scenario` (scenario file or parsed dict in; log DataFrame and
summary out; optionally the run directory with the log, ``meta.json``,
``summary.json`` and figures) and :func:`write_run`.  It must not parse
command lines or know how reports aggregate runs.
"""
from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pandas as pd

from . import scenario as scn
from .interrupts import deferred_interrupts
from .logio import read_log, write_log
from .metrics import summarize
from .simulation import simulate

VERSIONED = ("flightmfsmc", "numpy", "scipy", "control", "pandas", "matplotlib", "jsbsim")


@dataclass
class RunOutput:
    """What a run returns."""

    log: pd.DataFrame
    summary: dict
    setup: scn.Setup
    out_dir: Path | None
    wall_s: float


def versions():
    """Installed versions of the packages a result depends on."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def run_scenario(scenario, overrides=(), out_dir=None, figures=True, source=None):
    """Load, build and simulate a scenario.

    Parameters
    ----------
    scenario : str, Path or dict
        Scenario file, or an already parsed scenario document (paths in it are
        then resolved relative to the working directory).
    overrides : sequence of str
        ``key.path=value`` overrides applied before validation.
    out_dir : str or Path, optional
        When given, the run directory to write (created if needed).
    figures : bool
        Write the PNG figures into ``out_dir``.
    source : str or Path, optional
        For a parsed document: the file it came from, named in error messages
        and used to resolve its remaining relative paths.

    Returns
    -------
    RunOutput

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        Bad scenario input.
    KeyboardInterrupt
        A Ctrl-C or SIGTERM that arrived while building or writing (after the
        files are complete).

    Notes
    -----
    In the main thread, Ctrl-C and SIGTERM are held back for the whole call:
    the simulation loop takes them at the next multiple of 1024 steps and ends
    the run with status ``"interrupted"``, whose log, summary and figures are
    then written like those of any stopped run.
    """
    with deferred_interrupts():      # Ctrl-C stops the loop at a step; never half a log on disk
        return _run_scenario(scenario, overrides, out_dir, figures, source)


def _run_scenario(scenario, overrides, out_dir, figures, source):
    if isinstance(scenario, dict):
        path = Path(source) if source else None
        cfg = scn.resolve(scn.apply_overrides(scenario, overrides, path), path)
    else:
        cfg, path = scn.load(scenario, overrides)
    setup = scn.build(cfg, path)
    run = cfg["run"]
    t0 = time.perf_counter()
    result = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, run["t_final_s"],
                      controller_every=run["controller_every"], max_abs_output=run["max_abs_output"],
                      max_abs_command=run["max_abs_command"], seed=run["seed"])
    wall = time.perf_counter() - t0
    summary = summarize(result, setup)
    out = RunOutput(result.log, summary, setup, Path(out_dir) if out_dir else None, wall)
    if out_dir:
        write_run(out, overrides, figures)
    return out


def write_run(out, overrides=(), figures=True):
    """Write the log, ``meta.json``, ``summary.json`` and figures of a run into ``out.out_dir``."""
    d = out.out_dir
    d.mkdir(parents=True, exist_ok=True)
    cfg = out.setup.config
    log_path = write_log(out.log, d / ("log.parquet" if cfg["run"]["log_format"] == "parquet" else "log.csv"))
    meta = {"scenario_file": str(out.setup.path) if out.setup.path else None, "overrides": list(overrides),
            "scenario_resolved": _jsonable(cfg), "seed": cfg["run"]["seed"], "versions": versions(),
            "plant": getattr(out.setup.plant, "name", type(out.setup.plant).__name__),
            "plant_provenance": _jsonable(out.setup.plant.provenance()) if hasattr(out.setup.plant, "provenance")
            else None,
            "log_file": log_path.name, "wall_time_s": out.wall_s,
            "columns": list(out.log.columns)}
    (d / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    (d / "summary.json").write_text(json.dumps(_jsonable(out.summary), indent=2) + "\n")
    if figures:
        from .plotting import write_run_figures

        chans = [{"name": c.name, "y": c.y, "ydot": c.ydot} for c in out.setup.channels]
        title = cfg["meta"]["title"] or (out.setup.path.stem if out.setup.path else "")
        write_run_figures(out.log, chans, list(out.setup.plant.input_names), d, out.summary, title)
    return d


def read_run(run_dir):
    """Read a run directory back: ``(log DataFrame, meta dict, summary dict)``."""
    d = Path(run_dir)
    meta = json.loads((d / "meta.json").read_text())
    summary = json.loads((d / "summary.json").read_text())
    p = d / meta["log_file"]
    log = read_log(p)
    return log, meta, summary
