"""A whole run of the 3.3.4 roll case, the compiled closed loop beside the per-step loop, measured side by side.

Five row groups, each printed for ``run.engine = "auto"`` (the compiled closed loop) and ``"python"`` (the
per-step loop), interleaved over the repeats so that machine-speed drift hits both alike:

1. in-process: ``run_scenario(scenarios/thesis/3_3_4_roll.toml)`` with no output directory (load,
   build, the run, the log DataFrame and the summary metrics), 10 s simulated; the real-time factor
   is simulated seconds per wall second (target of the issue: 5,000x);
2. from the command line with log and figures: ``flightmfsmc run ... --set run.t_final_s=110`` minus
   ``... =10`` (the cost of 100 extra simulated seconds, start-up cancelled), as simulated seconds
   per wall second of the difference (target: 100x);
3. row 1 for every controller the compiled loop flies (the 3.3.4 and 3.3.6 roll steps, the 3.3.6
   roll step with B identified online, and the baselines of ``scenarios/baselines/3_3_4_roll_*.toml``;
   the baselines' design -- an LQR's Riccati equation, for one -- is inside, as in every run);
4. row 1 for the degraded runs of ``scenarios/robustness/thesis_roll_*.toml`` the compiled loop flies
   (sensors: gyro noise with each acceleration source's default, a whole sensor chain; faults: an
   aileron loss, a transport delay, limits cut and a stuck rudder, a B entry changed; moderate Dryden
   turbulence), 8 s each;
5. row 1 for the thesis's example nonlinear systems (``scenarios/thesis/3_3_1_bvar.toml``, ``3_3_2``,
   ``3_3_3``, ``3_3_5_var_bl``: time-varying gains, RK4, the SISO laws and the MIMO law), 10 s each.

The first in-process call (numba's kernels loaded from the on-disk cache, or compiled) is timed
apart. Usage: ``python benchmarks/bench_run.py [--repeats 5]``.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "thesis" / "3_3_4_roll.toml"
ENGINES = ("auto", "python")
# every controller the compiled closed loop flies, on the thesis lateral model (10 s roll steps)
CONTROLLERS = {"SISO MFSMC": SCENARIO, "coupled MIMO MFSMC": ROOT / "scenarios" / "thesis" / "3_3_6_roll.toml",
               "MIMO, online B (RLS)": ROOT / "scenarios" / "thesis" / "3_3_6_roll_online_B.toml",
               **{name: ROOT / "scenarios" / "baselines" / f"3_3_4_roll_{key}.toml"
                  for name, key in (("PID", "pid"), ("LQR", "lqr"), ("INDI", "indi"), ("SMC", "smc"))}}
# the degraded runs of the robustness study the compiled loop flies (their own t_final_s, 8 s)
DEGRADED = {name: ROOT / "scenarios" / "robustness" / f"thesis_roll_{key}.toml"
            for name, key in (("gyro noise", "gyro_noise"), ("sensor chain", "sensor_chain"),
                              ("aileron loss", "aileron_loss"), ("20 ms delay", "delay_20ms"),
                              ("limits cut, stuck", "actuator_faults"), ("B entry changed", "plant_change"),
                              ("turbulence", "turbulence_moderate"))}

# the thesis's example nonlinear systems (their compiled RK4 step, kernels/examples.py)
EXAMPLES = {name: ROOT / "scenarios" / "thesis" / f"{key}.toml"
            for name, key in (("3.3.1, varying b", "3_3_1_bvar"), ("3.3.2, coupled pair", "3_3_2"),
                              ("3.3.3", "3_3_3"), ("3.3.5, MIMO law", "3_3_5_var_bl"))}


def in_process(engine, t_final_s=10.0, scenario=SCENARIO):
    from flightmfsmc.runner import run_scenario

    t0 = time.perf_counter()
    out = run_scenario(scenario, [f"run.t_final_s={t_final_s}", f'run.engine="{engine}"'])
    return time.perf_counter() - t0, out.engine


def cli(engine, t_final_s):
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "flightmfsmc", "run", str(SCENARIO), "--set", f"run.t_final_s={t_final_s}",
               "--set", f'run.engine="{engine}"', "--out", str(Path(d) / "r")]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed: {r.stderr.strip()}")
        return wall


def _rows(scenarios, t_final_s, repeats):
    for name, scen in scenarios.items():
        for e in ENGINES:
            in_process(e, 0.1, scen)                 # its kernels loaded, its first call paid
        t = {e: [] for e in ENGINES}
        engine = None
        for _ in range(repeats):
            for e in ENGINES:
                wall, ran = in_process(e, t_final_s, scen)
                t[e].append(wall)
                engine = ran if e == "auto" else engine
        a, p = statistics.median(t["auto"]), statistics.median(t["python"])
        print(f"  {name:20s} {engine:8s} {a * 1e3:7.1f} ms ({t_final_s / a:6.0f}x real time), per-step "
              f"{p * 1e3:7.1f} ms ({t_final_s / p:5.0f}x): {p / a:5.1f}x faster")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    t0 = time.perf_counter()
    from flightmfsmc import kernels  # noqa: F401  (imports numba)
    first, engine = in_process("auto", 0.1)
    print(f"first call in this process (import, kernels from numba's cache or compiled, 0.1 s run): "
          f"{time.perf_counter() - t0:.2f} s ({engine})")
    inproc = {e: [] for e in ENGINES}
    diff = {e: [] for e in ENGINES}
    for _ in range(args.repeats):
        for e in ENGINES:
            inproc[e].append(in_process(e)[0])
    for _ in range(max(1, args.repeats // 2)):
        for e in ENGINES:
            long_, short = cli(e, 110.0), cli(e, 10.0)
            diff[e].append(long_ - short)
    print(f"in-process run_scenario, 10 s simulated, median of {args.repeats}:")
    for e in ENGINES:
        m = statistics.median(inproc[e])
        print(f"  engine {e:6s}: {m * 1e3:8.1f} ms  {10.0 / m:8.0f}x real time (target 5,000x)")
    r = statistics.median(inproc["python"]) / statistics.median(inproc["auto"])
    print(f"  compiled / per-step speed-up: {r:.1f}x")
    print(f"every controller of the compiled loop, in-process run_scenario, 10 s simulated, median of {args.repeats}:")
    _rows(CONTROLLERS, 10.0, args.repeats)
    print(f"degraded runs (sensors, faults), in-process run_scenario, 8 s simulated, median of {args.repeats}:")
    _rows(DEGRADED, 8.0, args.repeats)
    print(f"the thesis's example systems, in-process run_scenario, 10 s simulated, median of {args.repeats}:")
    _rows(EXAMPLES, 10.0, args.repeats)
    print(f"command line with log and figures, 110 s minus 10 s, median of {len(diff['auto'])}:")
    for e in ENGINES:
        m = statistics.median(diff[e])
        print(f"  engine {e:6s}: {m:6.2f} s for 100 s  {100.0 / m:6.0f}x real time (target 100x)")


if __name__ == "__main__":
    main()
