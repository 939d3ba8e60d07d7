"""Real-time factor of the 3.3.4 roll case and the controller's cost per step.

Runs, side by side and interleaved (so machine-speed drift hits both alike):

1. the testbed's loop on ``scenarios/thesis/3_3_4_roll.toml`` (two SISO MFSMC
   laws, plant and controller at 1 kHz, full logging);
2. a straightforward reference loop over the same objects' mathematics with
   small numpy arrays per step (plant ``Ad @ x + Bd @ d``, outputs ``C @ x + D @ d``,
   numpy actuator and logging rows as arrays), the design the issue warns about;

3. the compiled closed loop (:func:`flightmfsmc.batched.simulate_spec`, N = 1: the same laws,
   actuators, filters and plant as :mod:`flightmfsmc.kernels` functions, full log and summary
   metrics), in simulated seconds per wall second; its first-call cost (import, load or compile of
   the kernels) is measured in a fresh process and printed apart, with whether numba's on-disk
   cache was hit;

and prints each one's real-time factor (simulated seconds per CPU second, from
``time.process_time``), their ratio, and the controller's cost per step.
Targets: at least 100x real time for (1), at least 5,000x for (3).

Usage: ``python benchmarks/bench_linear.py [--repeats N]``
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from flightmfsmc.scenario import build, load
from flightmfsmc.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "thesis" / "3_3_4_roll.toml"


def numpy_per_step_loop(setup, t_final):
    """The same closed loop written the straightforward way, with small numpy arrays per step."""
    plant = setup.plant
    Ad, Bd, C, D = plant.Ad, plant.Bd, plant.C, plant.D
    alpha = np.array([a.alpha for a in setup.actuators])
    dt = plant.dt
    n = int(round(t_final / dt))
    refs = [ch.reference.trajectory(n + 1, dt) for ch in setup.channels]
    ctrl = setup.controller
    ctrl.reset()
    x = np.zeros(Ad.shape[0])
    d = np.zeros(Bd.shape[1])
    y = C @ x + D @ d
    rows = []
    for k in range(n + 1):
        meas = np.concatenate([y, d])
        u = np.array(ctrl.update(meas.tolist(), [r[k] for r in refs]))
        rows.append(np.concatenate([meas, u, np.array(ctrl.diagnostics())]))
        d = d + alpha * (u - d)
        x = Ad @ x + Bd @ d
        y = C @ x + D @ d
    return np.vstack(rows)


_FIRST_CALL = r"""
import json, sys, time
t0 = time.perf_counter()
from flightmfsmc import scenario as scn
from flightmfsmc.batched import run_spec, simulate_spec
from flightmfsmc.kernels import closed_loop
t1 = time.perf_counter()
cfg, path = scn.load(sys.argv[1], ["run.t_final_s=0.01"])
spec = run_spec(cfg, path)
t2 = time.perf_counter()
simulate_spec(spec)
t3 = time.perf_counter()
st = closed_loop.closed_loop_chunk.stats
json.dump({"import_s": t1 - t0, "first_call_s": t3 - t2, "cache_hits": sum(st.cache_hits.values()),
           "cache_misses": sum(st.cache_misses.values())}, sys.stdout)
"""


def compiled_first_call(env=None):
    """In a fresh process: import time, the first call's time (load or compile) and numba's cache counters."""
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL, str(SCENARIO)], capture_output=True, text=True,
                         check=True, env=env)
    return json.loads(out.stdout)


def compiled_rate(t_final, repeats):
    """Simulated seconds per wall second of the compiled closed loop at N = 1.

    Returns ``(end to end, loop alone)`` medians: end to end is :func:`simulate_spec` with its set-up
    (ZOH, references, laws) and the log DataFrame; the loop alone is the difference between a run
    of ``t_final`` and one of a single step (the set-up's share that grows with the run, the
    references' sampling, counts as loop).
    """
    from flightmfsmc.batched import run_spec, simulate_spec

    specs = {}
    for tf in (t_final, 0.001):
        cfg, path = load(SCENARIO, [f"run.t_final_s={tf!r}"])
        specs[tf] = run_spec(cfg, path)
        simulate_spec(specs[tf])
    walls = {t_final: [], 0.001: []}
    for _ in range(repeats):
        for tf, spec in specs.items():
            t0 = time.perf_counter()
            simulate_spec(spec)
            walls[tf].append(time.perf_counter() - t0)
    full, short = statistics.median(walls[t_final]), statistics.median(walls[0.001])
    return t_final / full, t_final / max(full - short, 1e-9)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    cfg, path = load(SCENARIO)
    setup = build(cfg, path)
    t_final = cfg["run"]["t_final_s"]
    # warm-up (imports, first DataFrame)
    simulate(setup.plant, setup.actuators, setup.controller, setup.channels, 0.5)
    numpy_per_step_loop(setup, 0.5)
    t_loop, t_numpy = [], []
    for _ in range(args.repeats):
        t0 = time.process_time()
        simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final)
        t_loop.append(time.process_time() - t0)
        t0 = time.process_time()
        numpy_per_step_loop(setup, t_final)
        t_numpy.append(time.process_time() - t0)
    # controller alone: the same measurement and reference every step
    ctrl = setup.controller
    ctrl.reset()
    meas = [0.01] * (len(setup.plant.output_names) + len(setup.plant.input_names))
    refs = [(1.0, 0.5, 0.0)] * len(setup.channels)
    n = 20000
    t0 = time.process_time()
    for _ in range(n):
        ctrl.update(meas, refs)
        ctrl.diagnostics()
    per_step_us = (time.process_time() - t0) / n * 1e6
    med_loop, med_np = statistics.median(t_loop), statistics.median(t_numpy)
    print(f"scenario: {SCENARIO.relative_to(ROOT)} ({t_final:g} s at {1 / setup.plant.dt:g} Hz, "
          f"{len(setup.channels)} SISO laws, logging on), {args.repeats} interleaved repeats, CPU time")
    print(f"  testbed loop       : median {med_loop * 1e3:7.1f} ms  -> {t_final / med_loop:6.1f}x real time "
          f"(best {t_final / min(t_loop):.1f}x)")
    print(f"  numpy-per-step loop: median {med_np * 1e3:7.1f} ms  -> {t_final / med_np:6.1f}x real time "
          f"(best {t_final / min(t_numpy):.1f}x)")
    print(f"  ratio testbed / numpy-per-step: {med_np / med_loop:.2f}")
    print(f"  controller (2 laws) update + diagnostics: {per_step_us:.2f} us per step")
    target = 100.0
    print(f"  target >= {target:g}x real time: {'met' if t_final / med_loop >= target else 'MISSED'}")
    cached = compiled_first_call()
    with __import__("tempfile").TemporaryDirectory() as tmp:     # an empty cache: the compile itself
        cold = compiled_first_call(dict(os.environ, NUMBA_CACHE_DIR=tmp))
    med, loop = compiled_rate(t_final, args.repeats)
    print(f"  compiled closed loop (N = 1, log + metrics): median {med:8.0f}x real time end to end "
          f"(set-up and log DataFrame included), {loop:.0f}x the loop alone; wall time")
    print(f"    first call in a fresh process: {cached['first_call_s']:.2f} s with the on-disk cache "
          f"(hits {cached['cache_hits']}, misses {cached['cache_misses']}), {cold['first_call_s']:.2f} s "
          f"compiling (hits {cold['cache_hits']}, misses {cold['cache_misses']}); import {cached['import_s']:.2f} s")
    print(f"  target >= 5000x real time: end to end {'met' if med >= 5000 else 'MISSED'}, "
          f"loop alone {'met' if loop >= 5000 else 'MISSED'}")


if __name__ == "__main__":
    main()
