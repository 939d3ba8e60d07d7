"""Monte Carlo and grid sweeps over scenario keys, behind ``flightmfsmc sweep``.

Owns the sweep file format (a ``[sweep]`` table naming a base scenario, the seed, the number of
runs, the metrics kept, and ``[[sweep.params]]`` varied as lists, grids or random distributions,
optionally scaling the base value), the deterministic generation of every run's parameters and seed,
the execution backends (``local``, ``processes``, ``dask``) that send scenario paths and
``key=value`` overrides (never plants) to the workers (the ``processes`` pool itself is
:mod:`flightmfsmc.workerpool`; what becomes of a job whose worker dies is decided here), the choice
between the batched engine (:mod:`flightmfsmc.batched`) and single runs
(:func:`flightmfsmc.runner.run_scenario`), the rows of runs whose worker process dies (``failed``;
the sweep goes on), the incremental, resumable results table, the decimated and kept histories, and
the aggregation (percentiles, failure rate, worst cases with the command that re-runs them,
histograms and envelopes as CSV; the figures come from :mod:`flightmfsmc.plotting`).  It must not
change scenario files, plants or controllers, nor import matplotlib.

One module per concept, each importing only modules before it in this list:
:mod:`~flightmfsmc.sweep.spec` (the sweep file), :mod:`~flightmfsmc.sweep.plan` (its runs),
:mod:`~flightmfsmc.sweep.jobs` (engine choice and the job a worker runs),
:mod:`~flightmfsmc.sweep.backends` (local, processes, dask), :mod:`~flightmfsmc.sweep.table` (the
results table), :mod:`~flightmfsmc.sweep.aggregation` (summaries across runs),
:mod:`~flightmfsmc.sweep.run` (:func:`run_sweep`) and :mod:`~flightmfsmc.sweep.cli` (the
subcommand).  This package re-exports their public names.
"""
from __future__ import annotations

from .spec import (DEFAULT_METRICS, DISTRIBUTIONS, ENGINES, MAX_RUNS, MAX_SHAPE_VALUES, PARAM_SCHEMA, SWEEP_SCHEMA,
                   load_sweep)
from .plan import Plan, toml_value
from .jobs import KNOWN_TABLES, choose_engine, run_job
from .backends import BACKENDS, RUN_ATTEMPTS, WORKER_DIED
from .table import FIXED_COLUMNS, Table
from .aggregation import aggregate, envelopes, rerun_command
from .run import run_sweep
from .cli import add_sweep_parser, main_sweep

__all__ = ["MAX_RUNS", "MAX_SHAPE_VALUES", "DISTRIBUTIONS", "BACKENDS", "ENGINES", "DEFAULT_METRICS",
           "FIXED_COLUMNS", "PARAM_SCHEMA", "SWEEP_SCHEMA", "toml_value", "load_sweep", "Plan", "KNOWN_TABLES",
           "choose_engine", "run_job", "WORKER_DIED", "RUN_ATTEMPTS", "Table", "run_sweep", "rerun_command",
           "aggregate", "envelopes", "add_sweep_parser", "main_sweep"]
