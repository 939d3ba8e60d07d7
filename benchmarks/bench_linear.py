"""Real-time factor of the 3.3.4 roll case and the controller's cost per step.

Runs, side by side and interleaved (so machine-speed drift hits both alike):

1. the testbed's loop on ``scenarios/thesis/3_3_4_roll.toml`` (two SISO MFSMC
   laws, plant and controller at 1 kHz, full logging);
2. a straightforward reference loop over the same objects' mathematics with
   small numpy arrays per step (plant ``Ad @ x + Bd @ d``, outputs ``C @ x + D @ d``,
   numpy actuator and logging rows as arrays), the design the issue warns about;

and prints each one's real-time factor (simulated seconds per CPU second, from
``time.process_time``), their ratio, and the controller's cost per step.
Target: at least 100x real time for (1).

Usage: ``python benchmarks/bench_linear.py [--repeats N]``
"""
from __future__ import annotations

import argparse
import statistics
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


if __name__ == "__main__":
    main()
