"""Sweep throughput: the single-run loop against the batched linear engine, and JSBSim runs per minute.

Measures, on the thesis 3.3.4 roll case (two SISO MFSMC laws, 1 kHz, every B entry scaled by its
own log-uniform factor in 0.5..2 per run; rows 2c the same case flown by the PID baseline,
``scenarios/baselines/3_3_4_roll_pid.toml``, by the coupled MIMO law,
``scenarios/thesis/3_3_6_roll_true_sign_preserving.toml`` with the actuator lag 0.08 s, and by the same
law with B identified online, ``scenarios/thesis/3_3_6_roll_online_B.toml``, each on the single-run loop
and on the batched engine at N = 1000):

1. the single-run loop (:func:`flightmfsmc.simulation.simulate` on the built scenario, full log,
   plus :func:`flightmfsmc.metrics.summarize`), in simulated run-seconds per wall-second;
2. the batched engine (:func:`flightmfsmc.batched.simulate_batched`, metrics on the fly, no
   histories) at N = 1, 100, 1000, 10000 runs of 10 s (``--horizon-10k`` shortens N = 10000's),
   the same unit, set-up (per-run ZOH, laws, references) and summaries included;
2d. degraded cases of the robustness study on the batched engine, 1000 runs of 8 s with B scaled as
   above: the noise-free case, an aileron effectiveness loss and a 20 ms delay (faults), moderate
   Dryden turbulence, and a Monte
   Carlo of the gyro-noise case over 1000 seeds (sensors; the engine's sensor set-up timed with it);
3. the batched engine at N = 10000 split over 2 worker processes (what ``flightmfsmc sweep
   --backend processes --workers 2`` does with a batched sweep);
4. the peak memory (RSS, in a fresh process) of the shipped B sweep grown to 10,000 runs of 10 s
   at 1 kHz, against what full time histories of those runs would hold (bounded memory);
5. JSBSim runs per minute (global5000 roll step, 8 s at 200 Hz, trim and linearization included)
   through :func:`flightmfsmc.sweep.run_sweep` with the ``processes`` backend and 1 and 2 workers
   (process start-up included).

The batched engine runs on the compiled closed loop (:mod:`flightmfsmc.kernels.closed_loop`), its
runs spread over numba's threads (``--threads``, default 2); row 2b times it on one thread, so
the two print the parallel speed-up side by side.

Targets: the batched engine sustains at least 50,000 simulated run-seconds per wall-second at
N = 10000 on 2 cores (11,177 with the numpy engine it replaced).  The machine is shared (2 cores): numbers vary by about +-30 %, so each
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
PID = ROOT / "scenarios" / "baselines" / "3_3_4_roll_pid.toml"
# the coupled MIMO law on the same plant (true signs, the SISO case's actuator lag)
MIMO = ROOT / "scenarios" / "thesis" / "3_3_6_roll_true_sign_preserving.toml"
# the same law with B identified online (RLS; its own actuator lag, 0.05 s)
MIMO_RLS = ROOT / "scenarios" / "thesis" / "3_3_6_roll_online_B.toml"


def _overrides(scenario, t_final):
    return [f"run.t_final_s={t_final!r}"] + (["actuator.tau_s=0.08"] if scenario == MIMO else [])


def specs_for(n, t_final, seed=0, scenario=ROLL):
    """``n`` run specs of the roll case with B scaled per entry by loguniform(0.5, 2)."""
    cfg, path = scn.load(scenario, _overrides(scenario, t_final))
    base = run_spec(cfg, path)
    rng = np.random.default_rng(seed)
    return [base.with_B(base.B * np.exp(rng.uniform(np.log(0.5), np.log(2.0), base.B.shape))) for _ in range(n)]


def single_rate(t_final=10.0, repeats=3, scenario=ROLL):
    cfg, path = scn.load(scenario, _overrides(scenario, t_final))
    setup = scn.build(cfg, path)
    best = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final,
                       max_abs_output=1e4, max_abs_command=1e4)
        summarize(res, setup)
        best.append(time.perf_counter() - t0)
    return t_final / min(best), min(best)


def batched_rate(n, t_final, parallel=None, scenario=ROLL):
    specs = specs_for(n, t_final, scenario=scenario)
    t0, c0 = time.perf_counter(), time.process_time()
    out = simulate_batched(specs, parallel=parallel)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ok = sum(o.summary["status"] == "ok" for o in out)
    return n * t_final / wall, wall, ok, n * t_final / cpu


ROBUST = ROOT / "scenarios" / "robustness"
DEGRADED = (("noise-free robustness case", ROBUST / "thesis_roll.toml"),
            ("aileron loss (faults)", ROBUST / "thesis_roll_aileron_loss.toml"),
            ("20 ms delay (faults)", ROBUST / "thesis_roll_delay_20ms.toml"),
            ("moderate turbulence", ROBUST / "thesis_roll_turbulence_moderate.toml"))
NOISY = ROBUST / "thesis_roll_gyro_noise.toml"


def degraded_rate(n, t_final, scenario):
    """Runs of a degraded case with B scaled per run (:func:`specs_for`); the specs are made before the clock."""
    return batched_rate(n, t_final, scenario=scenario)


def seeds_rate(n, t_final, scenario=NOISY):
    """A Monte Carlo of a noisy case over ``n`` seeds (each run's sensors draw from its own seed); the specs
    are made before the clock, the sensor suites and Generators inside it (the engine makes them)."""
    specs = []
    for seed in range(n):
        cfg, path = scn.load(scenario, [f"run.t_final_s={t_final!r}", f"run.seed={seed}"])
        specs.append(run_spec(cfg, path))
    t0 = time.perf_counter()
    out = simulate_batched(specs)
    wall = time.perf_counter() - t0
    return n * t_final / wall, wall, sum(o.summary["status"] == "ok" for o in out)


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
    import multiprocessing

    # spawned, as the sweep's processes backend spawns: a fork after the parent ran the parallel kernel
    # (GNU OpenMP) aborts the child ("fork() called from a process already using GNU OpenMP")
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as ex:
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


SWEEP_B = ROOT / "scenarios" / "sweeps" / "thesis_B_uncertainty.toml"


def _sweep_peak_rss(runs):
    """In a fresh process: the shipped B sweep with ``runs`` runs (10 s at 1 kHz each), in-process backend.

    Returns (RSS after imports and set-up in MiB, peak RSS in MiB, wall s, rows, ok rows); the peak is
    ``ru_maxrss`` of this process, so it covers every allocation of the sweep.
    """
    import resource

    from flightmfsmc.sweep import run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "b10k.toml"
        text = SWEEP_B.read_text().replace('base = "../thesis/3_3_4_roll.toml"', f'base = "{ROLL.as_posix()}"')
        p.write_text(text.replace("runs = 1000", f"runs = {runs}"))
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        t0 = time.perf_counter()
        df = run_sweep(p, Path(tmp) / "out", progress=False, figures=False, log=lambda m: None)
        wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return rss0, peak, wall, len(df), int((df["status"] == "ok").sum())


def full_history_mib(t_final=10.0):
    """The memory of one run's full log (DataFrame, 10 s at 1 kHz) in MiB: what each run would hold."""
    cfg, path = scn.load(ROLL, [f"run.t_final_s={t_final!r}"])
    setup = scn.build(cfg, path)
    res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final,
                   max_abs_output=1e4, max_abs_command=1e4)
    return res.log.memory_usage(deep=True).sum() / 2 ** 20, res.log.shape


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon-10k", type=float, default=10.0, help="run length at N = 10000 (s)")
    ap.add_argument("--repeats", type=int, default=3, help="timings of each batched row (median reported)")
    ap.add_argument("--jsbsim-runs", type=int, default=8)
    ap.add_argument("--skip-jsbsim", action="store_true")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--threads", type=int, default=2, help="numba threads of the batched engine")
    args = ap.parse_args(argv)
    import numba

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    print(f"machine: {os.cpu_count()} CPUs; numba {numba.__version__}, {numba.get_num_threads()} threads "
          f"({numba.threading_layer() if _warm() else '?'} layer)")
    rate, wall = single_rate()
    print(f"single-run loop (log + summarize), 10 s run: {rate:9.0f} run-s per wall-s  ({wall:.3f} s per run)")
    rep = max(1, args.repeats)
    for n, tf in ((1, 10.0), (100, 10.0), (1000, 10.0), (10000, args.horizon_10k)):
        (r, w, ok, rc), lo, hi = repeated(lambda: batched_rate(n, tf), rep)
        print(f"batched engine N = {n:5d}, {tf:4.1f} s runs:     {r:9.0f} run-s per wall-s  ({w:.2f} s wall, "
              f"{ok}/{n} ok; {rc:.0f} run-s per CPU-s; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    for label, scen in (("PID baseline", PID), ("coupled MIMO law", MIMO), ("MIMO law, B identified online", MIMO_RLS)):
        rate_p, wall_p = single_rate(scenario=scen)
        (r, w, ok, rc), lo, hi = repeated(lambda: batched_rate(1000, 10.0, scenario=scen), rep)
        print(f"{label}, same case: single-run loop {rate_p:.0f}, batched engine N = 1000 {r:.0f} run-s per "
              f"wall-s ({w:.2f} s wall, {ok}/1000 ok; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    for label, scen in DEGRADED:
        (r, w, ok, rc), lo, hi = repeated(lambda: degraded_rate(1000, 8.0, scen), rep)
        print(f"{label}, N = 1000 8 s runs: {r:.0f} run-s per wall-s ({w:.2f} s wall, {ok}/1000 ok; "
              f"{lo:.0f}..{hi:.0f} over {rep} repeats)")
    (r, w, ok), lo, hi = repeated(lambda: seeds_rate(1000, 8.0), rep)
    print(f"gyro-noise Monte Carlo, 1000 seeds of 8 s: {r:.0f} run-s per wall-s ({w:.2f} s wall, {ok}/1000 ok; "
          f"{lo:.0f}..{hi:.0f} over {rep} repeats)")
    (r, w, ok, rc), lo, hi = repeated(lambda: batched_rate(10000, args.horizon_10k, parallel=False), rep)
    print(f"batched engine N = 10000 on one thread:      {r:9.0f} run-s per wall-s  ({w:.2f} s wall, "
          f"{ok}/10000 ok; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    (r, w, ok, rc), lo, hi = repeated(lambda: batched_rate(10000, args.horizon_10k), rep)
    print(f"batched engine N = 10000 on {numba.get_num_threads()} threads:        {r:9.0f} run-s per wall-s  "
          f"({w:.2f} s wall; target >= 50000: {'met' if r >= 50000 else 'MISSED'})")
    (r, w), lo, hi = repeated(lambda: batched_two_processes(10000, args.horizon_10k), rep)
    print(f"batched engine N = 10000 on 2 processes, {args.horizon_10k:.1f} s runs: {r:9.0f} run-s per wall-s  "
          f"({w:.2f} s wall; {lo:.0f}..{hi:.0f} over {rep} repeats)")
    if args.skip_memory:
        return _jsbsim(args)
    import multiprocessing

    per_run, shape = full_history_mib()
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as ex:
        rss0, peak, w, rows, ok = ex.submit(_sweep_peak_rss, 10000).result()
    print(f"memory, sweep of 10000 runs of 10 s at 1 kHz (shipped B sweep, in-process, fresh process): peak RSS "
          f"{peak:.0f} MiB ({rss0:.0f} MiB after imports; {w:.1f} s, {ok}/{rows} ok); full histories would "
          f"hold {per_run:.2f} MiB per run ({shape[0]} x {shape[1]} log) = {per_run * 10000 / 1024:.1f} GiB, "
          f"{per_run * 10000 / peak:.0f}x the peak")
    _jsbsim(args)


def _warm():
    """Run the parallel kernel once (the threading layer is chosen at the first parallel call)."""
    simulate_batched(specs_for(2, 0.01), parallel=True)
    return True


def _jsbsim(args):
    if not args.skip_jsbsim:
        for workers in (1, 2):
            r, w, ok = jsbsim_rate(workers, args.jsbsim_runs)
            print(f"JSBSim global5000 roll step (8 s at 200 Hz), {workers} worker process(es): {r:6.1f} runs per "
                  f"minute ({args.jsbsim_runs} runs in {w:.1f} s incl. start-up, {ok} ok)")


if __name__ == "__main__":
    main()
