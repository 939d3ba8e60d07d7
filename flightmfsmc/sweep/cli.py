"""The ``flightmfsmc sweep`` subcommand: its arguments and what it prints.

Owns :func:`add_sweep_parser` (called by :mod:`flightmfsmc.cli`) and :func:`main_sweep`, a thin
layer over :func:`flightmfsmc.sweep.run.run_sweep`.  It is the top of :mod:`flightmfsmc.sweep`:
nothing in the package imports it, and it must not run a sweep other than through ``run_sweep``.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import ScenarioError
from .backends import BACKENDS
from .run import run_sweep

__all__ = ["add_sweep_parser", "main_sweep"]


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
