"""Cost of the testbed around JSBSim: bare stepping against the closed-loop run, same aircraft and rate.

Runs, side by side and interleaved (so machine-speed drift hits all alike):

1. bare JSBSim, hands off: a freshly trimmed global5000 (the recipe of the
   plant module, :func:`flightmfsmc.plants.jsbsim_plant.new_trimmed_fdm`)
   stepped with ``run()`` at the scenario's rate for the scenario's duration;
2. bare JSBSim, same manoeuvre: the same, writing before each ``run()`` the
   command history the testbed applied (replayed from its log), so JSBSim
   flies the same manoeuvre with the least Python around it (measured: its
   ``run()`` costs the same as hands off, about 8 us at 200 Hz);
3. the testbed's plant layer alone: :class:`JSBSimPlant` ``reset`` and
   ``step(d)`` with the same positions (sign flips, clamps, cached-node reads,
   safety checks), no controller and no log;
4. a hand-written minimal closed loop: the same laws, actuators and plant
   with only the per-step log appends (no bound checks, no DataFrame): the
   floor of a Python loop around these laws;
5. the testbed: ``scenarios/jsbsim/global5000_roll_step.toml`` on the compiled
   closed loop, as ``run_scenario`` flies it (two SISO MFSMC laws, command
   filters, turn coordination, actuators, stop rule, the log DataFrame and the
   summary metrics gathered on the fly, in compiled code; JSBSim stepped through
   a C call back at each step), timed from
   :func:`flightmfsmc.batched.simulate_spec` (the trim of the fresh instance
   made by ``reset`` is inside, as in every run, and in 1 to 4; so is the
   teardown of one instance: ``reset`` frees the previous run's, 1 and 2 free
   their own before the clock stops);
6. the same run on the per-step Python loop (``simulate``, the loop a scenario
   with sensors, faults, online identification or zero tuning flies), for
   comparison;
7. each baseline of the comparison study (PID, LQR, INDI, SMC) on the same run,
   through ``run_scenario``, on the compiled loop and on the per-step loop;
8. the testbed's cost paid once per run: 5 and 1 with one plant step, interleaved, so that the
   testbed's time over bare splits into what each run pays once (set-up, log frame, summary) and
   what each step pays (printed before 7);

and prints the CPU time of each (``time.process_time``, with one BLAS thread), the ratios of 5 to 1
and to 2 (and of 4 and 6 to 2), the split of the extra time into the plant layer
(3 - 2) and the rest (5 - 3), and the real-time factors.  Target:
the testbed costs at most 1.2x bare JSBSim (1.5x before the issue of the compiled laws), judged on the
median of the per-repeat ratios of interleaved runs (robust to the machine's drift); the
like-for-like ratio is 5 / 2 (the testbed's own cost), 5 / 1 is printed beside it, and the plant
layer's own ratio 3 / 2, which alone bounds what a compiled controller step could reach.

Usage: ``python benchmarks/bench_jsbsim.py [--repeats N]``
"""
from __future__ import annotations

import os

# one BLAS thread: the trim's linear algebra wakes OpenBLAS's threads, which then spin for a while;
# their CPU time would be charged to whichever of the timed runs follows (measured: twice the wall time)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from flightmfsmc import batched
from flightmfsmc.plants import jsbsim_plant
from flightmfsmc.scenario import build, load
from flightmfsmc.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "jsbsim" / "global5000_roll_step.toml"


def bare(ac, dt, n, out_dir):
    """Trim a fresh instance, then ``run()`` it ``n`` times; return (trim s, stepping s) of CPU time."""
    t0 = time.process_time()
    fdm = jsbsim_plant.new_trimmed_fdm(ac, dt, out_dir)
    t1 = time.process_time()
    run = fdm.run
    for _ in range(n):
        run()
    del run, fdm   # the teardown, as the testbed's reset pays for the previous run's instance
    return t1 - t0, time.process_time() - t1


def replay(ac, dt, commands, out_dir):
    """Trim a fresh instance, then write each step's commands and ``run()``; return CPU seconds."""
    t0 = time.process_time()
    fdm = jsbsim_plant.new_trimmed_fdm(ac, dt, out_dir)
    pm = fdm.get_property_manager()
    puts = []
    for spec in ac["inputs"].values():
        node = pm.get_node(spec["cmd_property"])
        puts.append((node.set_double_value, node.get_double_value(), spec["sign"]))
    (pa, ta, sa), (pr, tr, sr) = puts
    run = fdm.run
    for a, r in commands:
        pa(ta + sa * a)
        pr(tr + sr * r)
        run()
    del puts, pa, pr, run, node, pm, fdm   # the teardown (see bare)
    return time.process_time() - t0


def plant_only(plant, commands):
    """The testbed's plant layer alone: ``reset`` then ``step(d)`` with the replayed positions; CPU seconds."""
    t0 = time.process_time()
    plant.reset()
    step = plant.step
    for d in commands:
        step(list(d))
    return time.process_time() - t0


def testbed_cpu(cfg, setup, path, what):
    """The testbed's run of the built scenario on the compiled loop, as ``run_scenario`` flies it; CPU seconds.
    A run that does not end ``ok`` ends the benchmark (``what`` names it)."""
    t0 = time.process_time()
    res = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    if res.summary["status"] != "ok":
        raise SystemExit(f"{what} stopped: {res.summary['reason']}")
    return time.process_time() - t0


def hand_loop(setup, n, dt):
    """The least the closed loop can do in Python: the laws, actuators, plant and per-step log appends.

    Written out by hand (no bound checks, no true-gain log, no DataFrame), to show the floor the
    testbed's design sits on; CPU seconds.
    """
    import gc

    t0 = time.process_time()
    plant, ctl, acts = setup.plant, setup.controller, setup.actuators
    y = plant.reset()
    for a in acts:
        a.reset()
    ctl.reset()
    refs = list(zip(*[ch.reference.trajectory(n + 1, dt) for ch in setup.channels]))
    d = [a.d for a in acts]
    meas = y + d
    log_m, log_u, log_d = [], [], []
    gc.disable()
    try:
        for k in range(n + 1):
            u = ctl.update(meas, refs[k])
            log_m.append(meas)
            log_u.append(u)
            log_d.append(ctl.diagnostics())
            if k == n:
                break
            d = [a.step(v) for a, v in zip(acts, u)]
            y = plant.step(d)
            meas = y + d
    finally:
        gc.enable()
    return time.process_time() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    cfg, path = load(SCENARIO)
    setup = build(cfg, path)
    dt, t_final = cfg["run"]["dt_s"], cfg["run"]["t_final_s"]
    n = int(round(t_final / dt))
    ac = jsbsim_plant.load_aircraft(ROOT / "aircraft" / "global5000.toml")   # the scenario's aircraft
    tmp = tempfile.mkdtemp(prefix="bench_jsbsim_")

    def testbed():
        return testbed_cpu(cfg, setup, path, "the benchmark run")

    def per_step():
        t0 = time.process_time()
        res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final,
                       controller_every=cfg["run"]["controller_every"],
                       max_abs_output=cfg["run"]["max_abs_output"], max_abs_command=cfg["run"]["max_abs_command"])
        if res.status != "ok":
            raise SystemExit(f"the benchmark run stopped: {res.reason}")
        return time.process_time() - t0

    bare(ac, dt, 100, tmp)
    testbed()
    per_step()
    log = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, t_final,
                   max_abs_output=cfg["run"]["max_abs_output"], max_abs_command=cfg["run"]["max_abs_command"]).log
    names = list(ac["inputs"])
    # the positions applied over steps 0..n-1 are logged in rows 1..n
    commands = list(zip(log[names[0]].to_numpy()[1:].tolist(), log[names[1]].to_numpy()[1:].tolist()))
    if cfg["run"]["controller_every"] != 1:
        raise SystemExit("hand_loop assumes the controller runs at every plant step")
    t_bare, t_trim, t_bed, t_rep, t_plant, t_hand, t_py = [], [], [], [], [], [], []
    for _ in range(args.repeats):
        tr, st = bare(ac, dt, n, tmp)
        t_trim.append(tr)
        t_bare.append(tr + st)
        t_rep.append(replay(ac, dt, commands, tmp))
        t_plant.append(plant_only(setup.plant, commands))
        t_hand.append(hand_loop(setup, n, dt))
        t_bed.append(testbed())
        t_py.append(per_step())
    mb, mt, mtr = statistics.median(t_bare), statistics.median(t_bed), statistics.median(t_trim)
    mr, mp, mh = statistics.median(t_rep), statistics.median(t_plant), statistics.median(t_hand)
    mpy = statistics.median(t_py)
    print(f"scenario: {SCENARIO.relative_to(ROOT)} ({t_final:g} s at {1 / dt:g} Hz, {n} steps), "
          f"{args.repeats} interleaved repeats, CPU time")
    print(f"  bare JSBSim (trim + run()):  median {1e3 * mb:7.1f} ms  ({1e6 * (mb - mtr) / n:5.1f} us/step after a "
          f"{1e3 * mtr:.1f} ms trim) -> {t_final / mb:6.1f}x real time")
    print(f"  bare JSBSim, same manoeuvre: median {1e3 * mr:7.1f} ms  ({1e6 * (mr - mtr) / n:5.1f} us/step)"
          f"            -> {t_final / mr:6.1f}x real time")
    print(f"  testbed plant layer alone:   median {1e3 * mp:7.1f} ms  ({1e6 * (mp - mtr) / n:5.1f} us/step)"
          f"            -> {t_final / mp:6.1f}x real time  (reset + step(d), same manoeuvre, no controller/log)")
    print(f"  hand-written minimal loop:   median {1e3 * mh:7.1f} ms  ({1e6 * (mh - mtr) / n:5.1f} us/step)"
          f"            -> {t_final / mh:6.1f}x real time  (laws, actuators, plant, log appends; "
          f"ratio {mh / mr:.2f} to bare same manoeuvre)")
    print(f"  testbed, compiled loop:      median {1e3 * mt:7.1f} ms  ({1e6 * (mt - mtr) / n:5.1f} us/step)"
          f"            -> {t_final / mt:6.1f}x real time")
    print(f"  testbed, per-step loop:      median {1e3 * mpy:7.1f} ms  ({1e6 * (mpy - mtr) / n:5.1f} us/step)"
          f"            -> {t_final / mpy:6.1f}x real time  (ratio {mpy / mr:.2f} to bare same manoeuvre)")
    print(f"  where the testbed's extra time goes: plant layer {1e3 * (mp - mr):.1f} ms, controller + filters + "
          f"actuators + checks + log {1e3 * (mt - mp):.1f} ms (of {1e3 * (mt - mr):.1f} ms over bare)")
    ratio = mt / mr
    paired = statistics.median(b / r for b, r in zip(t_bed, t_rep))
    print(f"  ratio testbed / bare same manoeuvre: {ratio:.2f} (best {min(t_bed) / min(t_rep):.2f}, median of the "
          f"{len(t_bed)} paired ratios {paired:.2f})")
    print(f"  ratio testbed / bare hands off:      {mt / mb:.2f} (best {min(t_bed) / min(t_bare):.2f})")
    print(f"  ratio plant layer alone / bare same manoeuvre: {mp / mr:.2f} (the floor of any controller around it)")
    # judged on the median of the paired ratios: a drift of the machine's speed between the rows moves the ratio
    # of the medians (one run of 20 repeats gave 1.20 that way against a paired median of 1.27)
    paired_off = statistics.median(b / r for b, r in zip(t_bed, t_bare))
    print(f"  target <= 1.2 (same manoeuvre, median of the paired ratios): {'met' if paired <= 1.2 else 'MISSED'}; "
          f"against hands-off stepping: {'met' if paired_off <= 1.2 else 'MISSED'} (paired median {paired_off:.2f})")
    fixed = one_step(ac, dt, tmp, args.repeats)
    print(f"  of the testbed's {1e3 * (mt - mr):.1f} ms over bare: {1e3 * fixed:.1f} ms paid once per run (8), "
          f"{1e6 * (mt - mr - fixed) / n:.2f} us per step")
    controllers(args.repeats)


def one_step(ac, dt, out_dir, repeats):
    """8. The testbed's cost paid once per run: the scenario cut to one plant step, run as in 5, against bare
    JSBSim trimmed and stepped once (as in 1), interleaved; prints both and returns the median of the paired
    differences (s of CPU time)."""
    cfg, path = load(SCENARIO, [f"run.t_final_s={dt!r}"])
    setup = build(cfg, path)

    testbed_cpu(cfg, setup, path, "the one-step run")
    t_bare, t_bed = [], []
    for _ in range(max(repeats, 10)):
        tr, st = bare(ac, dt, 1, out_dir)
        t_bare.append(tr + st)
        t_bed.append(testbed_cpu(cfg, setup, path, "the one-step run"))
    diff = statistics.median(b - a for a, b in zip(t_bare, t_bed))
    print(f"  one plant step (set-up, trim, one step, log and summary): bare {1e3 * statistics.median(t_bare):.1f} ms, "
          f"testbed {1e3 * statistics.median(t_bed):.1f} ms (median of the {len(t_bed)} paired differences "
          f"{1e3 * diff:.2f} ms)")
    return diff


# the comparison study's baselines on this aircraft (scenarios/compare/controllers_global5000_roll.toml)
CONTROLLERS = (
    ("PID", 'controller={type="pid", model_scale=1.0, aileron={crossover_radps=12.5, N_i=4.0, T_d_s=0.04, '
            'feedforward=true}, rudder={crossover_radps=12.5, N_i=4.0, T_d_s=0.04, feedforward=true}}'),
    ("LQR", 'controller={type="lqr", states=["beta_rad", "p_radps", "r_radps"], Q_states=[1.0], '
            'Q_actuators=[0.0], Q_integrators=[1e4], R=[1.0], model_scale=1.0}'),
    ("INDI", 'controller={type="indi", K_p=[8.8], K_i=[29.0], model_scale=1.0}'),
    ("SMC", 'controller={type="smc", model_scale=1.0, aileron={lambda=5.0, eta=0.17, b_uncertainty=0.2, '
            'phi=0.043}, rudder={lambda=5.0, eta=0.17, b_uncertainty=0.2, phi=0.043}}'),
)


def controllers(repeats):
    """7. Every baseline of the comparison study on the same run, compiled loop against per-step loop (each
    run's build, trim and linearization included: ``run_scenario`` with no output), interleaved."""
    from flightmfsmc.runner import run_scenario

    print(f"every baseline on the same run, in-process run_scenario (build, trim, linearization included), "
          f"median of {repeats} interleaved, wall time:")
    for label, table in CONTROLLERS:
        times = {"auto": [], "python": []}
        engines = {}
        for _ in range(repeats):
            for engine in times:
                t0 = time.perf_counter()
                out = run_scenario(SCENARIO, [table, f'run.engine="{engine}"'])
                times[engine].append(time.perf_counter() - t0)
                engines[engine] = out.engine
        a, py = statistics.median(times["auto"]), statistics.median(times["python"])
        print(f"  {label:5s} {engines['auto']:8s} {1e3 * a:7.1f} ms, per-step {1e3 * py:7.1f} ms: {py / a:4.2f}x faster")


if __name__ == "__main__":
    main()
