"""Sweep throughput: the single-run loop against the batched linear engine, and JSBSim runs per minute.

Measures, on the thesis 3.3.4 roll case (two SISO MFSMC laws, 1 kHz, every B entry scaled by its
own log-uniform factor in 0.5..2 per run):

1. the single-run loop (:func:`flightmfsmc.simulation.simulate` on the built scenario, full log,
   plus :func:`flightmfsmc.metrics.summarize`), in simulated run-seconds per wall-second;
2. the batched engine (:func:`flightmfsmc.batched.simulate_batched`, metrics on the fly, no
   histories) at N = 1, 100, 1000, 10000 runs of 10 s (``--horizon-10k`` shortens N = 10000's),
   the same unit, set-up (per-run ZOH, laws, references) and summaries included;
3. the batched engine at N = 10000 split over 2 worker processes (what ``flightmfsmc sweep
   --backend processes --workers 2`` does with a batched sweep);
4. JSBSim runs per minute (global5000 roll step, 8 s at 200 Hz, trim and linearization included)
   through :func:`flightmfsmc.sweep.run_sweep` with the ``processes`` backend and 1 and 2 workers
   (process start-up included).

Target (issue 7): the batched engine sustains at least 10,000 simulated run-seconds per
wall-second at N = 10000.  The machine is shared (2 cores): numbers vary by about +-30 %, so each
batched row is timed ``--repeats`` times (fresh specs each time) and reported as the median, with
the slowest and fastest repeat; the single-run row is the fastest of 3 runs, as before.

Usage: ``python benchmarks/bench_sweep.py [--horizon-10k S] [--repeats R] [--jsbsim-runs N] [--skip-jsbsim]``
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from flightmfsmc import scenario as scn
from flightmfsmc.batched import run_spec, simulate_batched
from flightmfsmc.metrics import summarize
from flightmfsmc.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent
ROLL = ROOT / "scenarios" / "thesis" / "3_3_4_roll.toml"
JSBSIM = ROOT / "scenarios" / "jsbsim" / "global5000_roll_step.toml"


def specs_for(n, t_final, seed=0):
    """``n`` run specs of the roll case with B scaled per entry by loguniform(0.5, 2)."""
    cfg, path = scn.load(ROLL, [f"run.t_final_s={t_final!r}"])
    base = run_spec(cfg, path)
    rng = np.random.default_rng(seed)
    return [base.with_B(base.B * np.exp(rng.uniform(np.log(0.5), np.log(2.0), base.B.shape))) for _ in range(n)]


def single_rate(t_final=10.0, repeats=3):
    cfg, path = scn.load(ROLL, [f"run.t_final_s={t_final!r}"])
    setup = scn.build(cfg, path)
    best = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final,
                       max_abs_output=1e4, max_abs_command=1e4)
        summarize(res, setup)
        best.append(time.perf_counter() - t0)
    return t_final / min(best), min(best)


def batched_rate(n, t_final):
    specs = specs_for(n, t_final)
    t0, c0 = time.perf_counter(), time.process_time()
    out = simulate_batched(specs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ok = sum(o.summary["status"] == "ok" for o in out)
    return n * t_final / wall, wall, ok, n * t_final / cpu


def _run_part(n, t_final, seed):
    specs = specs_for(n, t_final, seed)
    t0 = time.perf_counter()
    simulate_batched(specs)
    return time.perf_counter() - t0


def repeated(fn, repeats):
    """``fn()`` (returning ``(rate, wall, ...)``) ``repeats`` times: the result of the median repeat (by
    rate; the lower of the two middle ones for an even count), and the lowest and highest rates."""
    runs = sorted((fn() for _ in range(max(1, repeats))), key=lambda r: r[0])
    return runs[(len(runs) - 1) // 2], runs[0][0], runs[-1][0]


def batched_two_processes(n, t_final):
    with ProcessPoolExecutor(max_workers=2) as ex:
        list(ex.map(_run_part, [2, 2], [0.01, 0.01], [1, 2]))    # start the workers and import first
        t0 = time.perf_counter()
        list(ex.map(_run_part, [n // 2, n - n // 2], [t_final, t_final], [1, 2]))
        wall = time.perf_counter() - t0
    return n * t_final / wall, wall


def jsbsim_rate(workers, runs):
    from flightmfsmc.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "g5000.toml"
        alts = ", ".join(repr(9144.0 + 50.0 * i) for i in range(runs))
        p.write_text(f'[sweep]\nbase = "{JSBSIM.as_posix()}"\nhistory_samples = 0\nworst = 0\n'
                     f'[[sweep.params]]\nkey = "plant.altitude_m"\ngrid = [{alts}]\n')
        t0 = time.perf_counter()
        df = run_sweep(p, Path(tmp) / "out", backend="processes", workers=workers, progress=False, figures=False,
                       log=lambda m: None)
        wall = time.perf_counter() - t0
    return 60.0 * len(df) / wall, wall, int((df["status"] == "ok").sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon-10k", type=float, default=10.0, help="run length at N = 10000 (s)")
    ap.add_argument("--repeats", type=int, default=3, help="timings of each batched row (median reported)")
    ap.add_argument("--jsbsim-runs", type=int, default=8)
    ap.add_argument("--skip-jsbsim", action="store_true")
    args = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs")
    rate, wall = single_rate()
    print(f"single-run loop (log + summarize), 10 s run: {rate:9.0f} run-s per wall-s  ({wall:.3f} s per run)")
    rep = max(1, args.repeats)
    for n, tf in ((1, 10.0), (100, 10.0), (1000, 10.0), (10000, args.horizon_10k)):
        (r, w, ok, rc), lo, hi = repeated(lambda: batched_rate(n, tf), rep)
        print(f"batched engine N = {n:5d}, {tf:4.1f} s runs:     {r:9.0f} run-s per wall-s  ({w:.2f} s wall, "
              f"{ok}/{n} ok; {rc:.0f} run-s per CPU-s; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    (r, w), lo, hi = repeated(lambda: batched_two_processes(10000, args.horizon_10k), rep)
    print(f"batched engine N = 10000 on 2 processes, {args.horizon_10k:.1f} s runs: {r:9.0f} run-s per wall-s  "
          f"({w:.2f} s wall; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    if not args.skip_jsbsim:
        for workers in (1, 2):
            r, w, ok = jsbsim_rate(workers, args.jsbsim_runs)
            print(f"JSBSim global5000 roll step (8 s at 200 Hz), {workers} worker process(es): {r:6.1f} runs per "
                  f"minute ({args.jsbsim_runs} runs in {w:.1f} s incl. start-up, {ok} ok)")


if __name__ == "__main__":
    main()
