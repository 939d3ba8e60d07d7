"""Run one scenario and write its outputs: the Python API behind ``flightmfsmc run``.

Owns :func:`run_scenario` (scenario file or parsed dict in; log DataFrame and
summary out; optionally the run directory with the log, ``meta.json``,
``summary.json`` and figures) and :func:`write_run`.  It must not parse
command lines or know how reports aggregate runs.
"""
from __future__ import annotations

import functools
import json
import math
import platform
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from . import scenario as scn
from .errors import ScenarioError
from .interrupts import deferred_interrupts, take_interrupt
from .logio import LogWriter, read_log, write_log
from .textfiles import read_utf8
from .metrics import GivenStats, RunStats, summarize
from . import simulation
from .simulation import RunResult, log_columns, simulate, stop_reason

__all__ = ["VERSIONED", "ENGINES", "figure_channels", "RUN_FILES", "RUN_FIGURES", "RUN_FIGURE_FORMATS", "RunOutput",
           "versions", "run_scenario", "BYTES_PER_VALUE_CSV", "BYTES_PER_VALUE_PARQUET", "write_run", "read_run",
           "log_completeness"]

#: the files a run writes into its directory besides its figures (error.txt: the traceback of an error of the
#: plant's or controller's code that stopped it)
RUN_FILES = ("log.csv", "log.parquet", "meta.json", "summary.json", "error.txt")
#: the stems of the figures a run may write (:func:`flightmfsmc.plotting.write_run_figures`), in any format
RUN_FIGURES = ("tracking", "control", "attitude", "sliding", "estimator", "bmatrix")
#: their formats (:data:`flightmfsmc.plotting.FIGURE_FORMATS`; not imported from there, which loads matplotlib)
RUN_FIGURE_FORMATS = ("png", "svg", "pdf")


VERSIONED = ("flightmfsmc", "numpy", "scipy", "control", "pandas", "matplotlib", "jsbsim")


@dataclass
class RunOutput:
    """What a run returns."""

    log: pd.DataFrame | None    # None when it streamed to the run directory (``keep_log=False``)
    summary: dict
    setup: scn.Setup
    out_dir: Path | None
    wall_s: float
    log_path: Path | None = None     # the log file, once written
    figure_data: object = None       # flightmfsmc.plotting.FigureData gathered while the log streamed
    engine: str = "python"           # which loop ran it: "compiled" or "python" (ENGINES)
    error: BaseException | None = None   # an error of the plant's or controller's code that stopped the run


def versions():
    """Installed versions of the packages a result depends on (read once per process: 30 ms each time)."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions():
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


def run_scenario(scenario, overrides=(), out_dir=None, figures=True, source=None, figure_options=None,
                 keep_log=True):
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
        Write the figures into ``out_dir``.
    figure_options : dict, optional
        ``formats`` (sequence of ``"png"``, ``"svg"``, ``"pdf"``; default PNG), ``dpi`` and ``deg`` of
        :func:`flightmfsmc.plotting.write_run_figures`.
    source : str or Path, optional
        For a parsed document: the file it came from, named in error messages
        and used to resolve its remaining relative paths.
    keep_log : bool
        Return the log as a DataFrame.  ``False`` (with ``out_dir``) streams it
        to the run directory a chunk at a time, with the summary metrics and
        the figures' series gathered on the way, so the run's memory does not
        grow with its length; the returned ``log`` is then ``None`` (read it
        back with :func:`read_run`).  This is what ``flightmfsmc run`` does.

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
    the loop takes them at the end of its current chunk (the compiled loop's
    chunks are ``flightmfsmc.simulation.CHUNK_STEPS`` controller steps, the per-step loop's 1024
    steps) and ends the run with status ``"interrupted"``, whose log, summary
    and figures are then written like those of any stopped run.
    """
    with deferred_interrupts():      # Ctrl-C stops the loop at a step; never half a log on disk
        return _run_scenario(scenario, overrides, out_dir, figures, source, figure_options, keep_log)


def _run_scenario(scenario, overrides, out_dir, figures, source, figure_options=None, keep_log=True):
    if isinstance(scenario, dict):
        path = Path(source) if source else None
        cfg = scn.resolve(scn.apply_overrides(scenario, overrides, path), path)
    else:
        cfg, path = scn.load(scenario, overrides)
    setup = scn.build(cfg, path)
    run = cfg["run"]
    stream = bool(out_dir) and not keep_log
    if out_dir:
        _check_out_dir(Path(out_dir))
    _check_fits(setup, run, out_dir, path, in_memory=not stream)
    if not stream:
        t0 = time.perf_counter()
        result, stats, engine = _simulate(cfg, path, setup, None)
        wall = time.perf_counter() - t0
        out = RunOutput(result.log, summarize(result, setup, stats), setup, Path(out_dir) if out_dir else None, wall,
                        engine=engine, error=result.error)
        if out_dir:
            write_run(out, overrides, figures, figure_options)
        return out
    d = Path(out_dir)
    _clear_run_dir(d)
    log_path = d / ("log.parquet" if run["log_format"] == "parquet" else "log.csv")
    data = None
    if figures:
        from .plotting import FigureData

        data = FigureData(figure_channels(setup.config), int(round(run["t_final_s"] / setup.plant.dt)) + 1)
    t0 = time.perf_counter()
    with LogWriter(log_path) as writer:
        def sink(chunk):
            writer.write(chunk)
            if data is not None:
                data.feed(chunk)

        result, stats, engine = _simulate(cfg, path, setup, sink)
    wall = time.perf_counter() - t0
    out = RunOutput(None, summarize(result, setup, stats), setup, d, wall, log_path, data, engine, result.error)
    write_run(out, overrides, figures, figure_options)
    return out


def _clear_run_dir(d):
    """Make the run directory ``d`` and remove what an earlier run wrote there (:data:`RUN_FILES`, the
    figures of :data:`RUN_FIGURES` in every format), so that no file of another run is left beside this
    one's; other files are left alone."""
    d.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES + tuple(f"{s}.{f}" for s in RUN_FIGURES for f in RUN_FIGURE_FORMATS):
        p = d / name
        if p.is_file() or p.is_symlink():
            p.unlink()


ENGINES = ("compiled", "python")


def _simulate(cfg, path, setup, sink):
    """Run the built scenario on the compiled closed loop when it can (a linear plant, a controller of
    :data:`flightmfsmc.batched.LAW_KINDS`, faults and sensors allowed, no turbulence; or another plant, stepped through
    Python, and the SISO MFSMC laws: :func:`flightmfsmc.batched.unsupported_external`), else on
    :func:`flightmfsmc.simulation.simulate`; ``(RunResult, RunStats, engine name)``.  Both give the same
    log, bit for bit; the per-step loop's metrics are :class:`RunStats`' over the log's chunks as they
    come, the compiled loop's its own on-the-fly accumulators (:class:`GivenStats`; the same metrics to
    1e-12 relative, the sums taken in another order), with ``|beta|`` max from the chunks (a ``sink``
    sees every chunk after them)."""
    from . import batched

    run = cfg["run"]
    stats = RunStats(setup)
    chunks = []

    def take(chunk):
        stats.feed(chunk)
        (sink or chunks.append)(chunk)

    linear = batched.unsupported(cfg) is None            # run.engine = "python" included
    external = not linear and batched.unsupported_external(cfg, setup.plant, setup.controller) is None
    compiled = linear or external
    if compiled and take_interrupt():
        # a Ctrl-C that arrived while building: taken at step 0, as the per-step loop takes it (no row)
        cols = log_columns(setup.plant, setup.controller, setup.channels)
        empty = pd.DataFrame(np.zeros((0, len(cols))), columns=cols)
        empty["k"] = np.zeros(0, dtype=np.int64)
        take(empty)
        result = RunResult(None, *stop_reason(KeyboardInterrupt(), 0.0))
        engine = "compiled"
    elif compiled:
        spec = batched.run_spec(cfg, path, controller=setup.controller) if linear else \
            batched.external_spec(cfg, setup, path)
        # the channel metrics from the loop's own accumulators (the chunks stream |beta| max only)
        stats = GivenStats(setup)

        def on_chunk(engine, k_end):
            take(engine.take_history(0))
            return take_interrupt()

        res = batched.simulate_spec(spec, keep_log=True, on_chunk=on_chunk,
                                    chunk_steps=simulation.CHUNK_STEPS * run["controller_every"])
        if res.log is not None:     # on_chunk runs after every chunk (the first included) and takes them all
            raise RuntimeError("the compiled loop left log rows that no chunk took")
        s = res.summary
        stats.use(s["channels"])
        result = RunResult(None, s["status"], s["reason"], s["t_stop_s"], error=res.error)
        engine = "compiled"
    else:
        result = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, run["t_final_s"],
                          controller_every=run["controller_every"], max_abs_output=run["max_abs_output"],
                          max_abs_command=run["max_abs_command"], seed=run["seed"], sink=take)
        engine = "python"
    if sink is None:
        result.log = chunks[0] if len(chunks) == 1 else pd.concat(chunks, ignore_index=True)
    return result, stats, engine


def figure_channels(cfg):
    """The channels of a resolved scenario as :func:`flightmfsmc.plotting.write_run_figures` takes them: ``name``,
    ``y``, ``ydot`` and ``estimator`` (whether the thesis estimator of b_hat ran on it: its ``lambda_f`` and
    ``P`` are drawn only then)."""
    ctrl = cfg.get("controller", {})

    def estimator_on(name):
        law = ctrl.get(name)
        return bool(isinstance(law, dict) and isinstance(law.get("estimator"), dict)
                    and law["estimator"].get("enabled"))

    return [{"name": n, "y": c["y"], "ydot": c["ydot"], "estimator": estimator_on(n)}
            for n, c in cfg["channels"].items()]


# measured on the 3.3.4 roll case: 17-20 bytes per value in the CSV; the estimates round it up
BYTES_PER_VALUE_CSV, BYTES_PER_VALUE_PARQUET = 24, 10


def _check_out_dir(d):
    """Refuse, before the run, an output directory that is a file or that cannot be made or written: a file is
    made and removed in ``d``, or in the nearest directory above it that exists (``d`` itself is made later)."""
    import tempfile

    a = d.resolve()
    while not a.exists() and a != a.parent:
        a = a.parent
    if not a.is_dir():
        raise ScenarioError(None, "out_dir (--out)", "a directory for the run's files",
                            f"{d}" + (", an existing file" if a == d.resolve() else f" (below the file {a})"))
    try:
        with tempfile.TemporaryFile(dir=a):
            pass
    except OSError as exc:
        raise ScenarioError(None, "out_dir (--out)", "a directory the run's files can be written to",
                            f"{d} ({exc.strerror or exc})") from None


def _check_fits(setup, run, out_dir, file, in_memory=True):
    """Refuse, before it starts, a run whose log would not fit the output disk or (when it is kept in
    memory) this machine's memory."""
    import shutil

    n = int(round(run["t_final_s"] / run["dt_s"])) + 1
    cols = len(log_columns(setup.plant, setup.controller, setup.channels,
                           getattr(setup.plant, "instrumentation", None)))
    if in_memory:
        scn.check_log_fits(n, cols, run["t_final_s"], file)
    if out_dir:
        d = Path(out_dir).resolve()
        while not d.exists() and d != d.parent:
            d = d.parent
        per = BYTES_PER_VALUE_PARQUET if run["log_format"] == "parquet" else BYTES_PER_VALUE_CSV
        disk = n * cols * per
        try:
            free = shutil.disk_usage(d).free
        except OSError:
            free = None
        if free is not None and disk > free:
            raise ScenarioError(file, "run.t_final_s", f"a log that fits the disk of {d}: about "
                                    f"{disk / 2**20:.0f} MiB for {n} steps, {free / 2**20:.0f} MiB free",
                                    run["t_final_s"])


def write_run(out, overrides=(), figures=True, figure_options=None):
    """Write the log (unless it streamed there already), ``meta.json``, ``summary.json`` and figures of a
    run into ``out.out_dir``."""
    d = out.out_dir
    cfg = out.setup.config
    if out.log is None:         # it streamed into d already (which _run_scenario cleared first)
        d.mkdir(parents=True, exist_ok=True)
    else:
        _clear_run_dir(d)
        out.log_path = write_log(out.log, d / ("log.parquet" if cfg["run"]["log_format"] == "parquet"
                                               else "log.csv"))
    columns = (list(out.log.columns) if out.log is not None
               else log_columns(out.setup.plant, out.setup.controller, out.setup.channels,
                                getattr(out.setup.plant, "instrumentation", None)))
    meta = {"scenario_file": str(out.setup.path) if out.setup.path else None, "overrides": list(overrides),
            "scenario_resolved": _jsonable(cfg), "seed": cfg["run"]["seed"], "versions": versions(),
            "plant": getattr(out.setup.plant, "name", type(out.setup.plant).__name__),
            "plant_provenance": _jsonable(out.setup.plant.provenance()) if hasattr(out.setup.plant, "provenance")
            else None,
            "log_file": out.log_path.name, "wall_time_s": out.wall_s, "engine": out.engine,
            "columns": columns}
    if out.summary.get("zero_tuning") is not None:
        # the law's gains and bounds zero tuning derived at the engagement, which scenario_resolved cannot hold
        # (its controller table keeps the keys' defaults: zero tuning refuses them as input)
        meta["flown_controller"] = {"derived_by": "zero tuning", **_jsonable(out.summary["zero_tuning"])}
    (d / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    (d / "summary.json").write_text(json.dumps(_jsonable(out.summary), indent=2) + "\n")
    if out.error is not None:
        import traceback

        (d / "error.txt").write_text("".join(traceback.format_exception(out.error)))
    if figures:
        from .plotting import write_run_figures

        source = out.figure_data if out.figure_data is not None else out.log
        if source is None:
            source = read_log(out.log_path)
        title = cfg["meta"]["title"] or (out.setup.path.stem if out.setup.path else "")
        write_run_figures(source, figure_channels(out.setup.config), list(out.setup.plant.input_names), d, out.summary,
                          title, **(figure_options or {}))
    return d


def _read_json(path, keys):
    try:
        doc = json.loads(read_utf8(path, "JSON file"))
    except json.JSONDecodeError as exc:
        raise ScenarioError(path, None, f"valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ScenarioError(path, None, "a JSON object", type(doc).__name__)
    for k in keys:
        if k not in doc:
            raise ScenarioError(path, k, "present (the file was written by 'flightmfsmc run')")
    return doc


def read_run(run_dir):
    """Read a run directory back: ``(log DataFrame, meta dict, summary dict)``.

    Raises
    ------
    flightmfsmc.errors.ScenarioError
        A missing, damaged or inconsistent file, named with what was expected:
        ``meta.json`` or ``summary.json`` that is not JSON or lacks its keys, a
        log that is empty, has no header, cannot be parsed, whose columns
        are not those ``meta.json`` lists, holds a value that is not a number or
        whose step counter ``k`` does not run 0, 1, 2, ... (rows lost or garbled
        in the middle).  A log shorter than its summary says is read;
        :func:`log_completeness` says so.
    """
    d = Path(run_dir)
    meta = _read_json(d / "meta.json", ("log_file", "scenario_resolved", "columns"))
    cfg = meta["scenario_resolved"]
    if not (isinstance(cfg, dict) and isinstance(cfg.get("channels"), dict) and isinstance(cfg.get("run"), dict)):
        raise ScenarioError(d / "meta.json", "scenario_resolved", "the resolved scenario, with its run and channels")
    summary = _read_json(d / "summary.json", ("status", "t_stop_s", "channels"))
    p = d / str(meta["log_file"])
    if not p.is_file():
        raise ScenarioError(p, None, "the run's log file (named by meta.json's log_file)")
    try:
        log = read_log(p)
    except (ValueError, OSError) as exc:      # pyarrow's ArrowInvalid is a ValueError
        why = "".join(ch if " " <= ch <= "~" else "?" for ch in str(exc).splitlines()[0])[:160]
        raise ScenarioError(p, None, f"a log written by 'flightmfsmc run' ({why})") from None
    if list(log.columns) != list(meta["columns"]):
        raise ScenarioError(p, None, f"the columns meta.json lists ({len(meta['columns'])} columns)",
                            f"{len(log.columns)} columns" + (f", first {list(log.columns)[:3]}" if len(log.columns) else ""))
    _check_rows(log, p)
    return log, meta, summary


def _check_rows(log, p):
    """Refuse a log whose values are not all numbers or whose step counter skips or repeats a step."""
    bad = [c for c in log.columns if not pd.api.types.is_numeric_dtype(log[c])]
    if bad:
        raise ScenarioError(p, None, "a log of numbers, as 'flightmfsmc run' writes it",
                            f"column {bad[0]!r} holding text (a garbled line)")
    if "k" in log.columns and len(log):
        k = log["k"].to_numpy()
        gap = np.flatnonzero(k != np.arange(len(k)))
        if gap.size:
            i = int(gap[0])
            where = f"row {i} has k = {k[i]:g}" + (f" after k = {k[i - 1]:g}" if i else "")
            raise ScenarioError(p, None, "a log whose step counter k runs 0, 1, 2, ... (one row per plant step)",
                                f"{where} (rows lost or garbled)")


def log_completeness(log, meta, summary):
    """``None`` when the log holds every row its summary implies, else a sentence saying what is missing."""
    try:
        dt = float(meta["scenario_resolved"]["run"]["dt_s"])
        t_stop = float(summary["t_stop_s"])
    except (KeyError, TypeError, ValueError):
        return "the run's dt_s or t_stop_s is not recorded: the log's length cannot be checked"
    want = int(round(t_stop / dt))          # rows 0..want; a stop inside step want may leave it out
    have = len(log)
    if have < want:
        last = float(log["t_s"].iloc[-1]) if have and "t_s" in log else None
        return (f"the log holds {have} rows, the run logged {want} or {want + 1} (t_stop_s = {t_stop:g} s at "
                f"dt_s = {dt:g} s): it is truncated" + (f" after t = {last:g} s" if last is not None else ""))
    return None
