"""The batched engine's fast paths against the single-run loop, bit for bit.

Oracle: :func:`flightmfsmc.simulation.simulate` on a ``LinearPlant`` with the same scaled input
matrix (as ``tests/test_sweep.py``), here on runs long enough (3 s, the benchmark's per-entry
log-uniform B factors in 0.5..2) for the paths the engine takes only late in a run: the varying
boundary layer's branch redone by index for a few runs, the chatter filter restarted after the
transient becoming equal to the first one, the sliding-condition counts kept in uint8 past 255 rows,
the settling band left and re-entered.  Every logged column must be identical bit for bit (the sign
of zero included), the summary metrics equal to 1e-10 relative (the on-the-fly sums run in another
order than numpy's), and the summaries with and without kept histories identical.  The other laws of
the compiled loop (PID, LQR, INDI, SMC, the coupled MIMO law) are checked the same way against their single
runs on the per-step loop, in batches whose runs differ in B (and, for the MIMO law, in its gains).
"""
import math

import numpy as np
import pytest

from conftest import SCENARIOS, THESIS, assert_metrics_close, single_run_scaled
from flightmfsmc import scenario as scn
from flightmfsmc.batched import run_spec, simulate_batched

ROLL = THESIS / "3_3_4_roll.toml"
T_FINAL = 3.0
RUNS = 12


def _scales(n, seed=7):
    rng = np.random.default_rng(seed)
    return [np.exp(rng.uniform(np.log(0.5), np.log(2.0), (4, 2))) for _ in range(n)]


def _single(scale):
    return single_run_scaled(ROLL, [f"run.t_final_s={T_FINAL}"], scale)


def _bits(a):
    a = np.ascontiguousarray(a, dtype=float)
    return np.where(np.isnan(a), 0, a.view(np.int64)), np.isnan(a)


def _same_logs(a, b, *where):
    """The same columns and rows, every value bit for bit (the sign of zero included, nan alike)."""
    assert list(a.columns) == list(b.columns) and len(a) == len(b), where
    for c in a.columns:
        (xa, na), (xb, nb) = _bits(a[c].to_numpy(float)), _bits(b[c].to_numpy(float))
        assert np.array_equal(na, nb) and np.array_equal(xa, xb), (*where, c)


@pytest.fixture(scope="module")
def batch():
    cfg, path = scn.load(ROLL, [f"run.t_final_s={T_FINAL}"])
    scales = _scales(RUNS)
    specs = [run_spec(cfg, path, B_scale=s) for s in scales]
    kept = simulate_batched(specs, keep=range(RUNS))
    plain = simulate_batched(specs)
    return scales, kept, plain


def test_logs_bit_identical_to_single_runs(batch):
    scales, kept, _ = batch
    for i, (scale, res) in enumerate(zip(scales, kept)):
        single, summary = _single(scale)
        assert res.summary["status"] == summary["status"] == "ok", i
        _same_logs(single.log, res.log, i)
        assert_metrics_close(summary, res.summary, (i,))


def test_summaries_do_not_depend_on_kept_histories(batch):
    _, kept, plain = batch
    for a, b in zip(kept, plain):
        assert b.log is None
        assert _same(a.summary, b.summary)


def _same(x, y):
    if isinstance(x, dict):
        return isinstance(y, dict) and set(x) == set(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, float) and isinstance(y, float):
        return (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)) or (math.isnan(x) and math.isnan(y))
    return type(x) is type(y) and x == y


# ---------------------------------------------------------------- the PID, LQR, INDI and SMC baselines
@pytest.mark.parametrize("scenario", ["3_3_4_roll_pid.toml", "3_3_4_roll_lqr.toml", "3_3_4_roll_indi.toml",
                                      "3_3_4_roll_smc.toml"])
def test_baseline_runs_of_many_B_equal_single_runs_with_that_B(scenario):
    """The PID, LQR, INDI and SMC baselines in a batch of runs with different B: each run's law follows its
    own plant (the PID's b and INDI's B_hat from the plant's input gains, the LQR designed on the plant's
    model and actuators, the SMC's b and coupling from its model), as a single run of the scenario with
    that ``plant.B_scale`` builds it.  Oracle: that single run on the per-step loop (``run.engine =
    "python"``); logs bit for bit, metrics to 1e-10 relative (the on-the-fly sums), and the same metric
    names (the sliding-surface ones for the SMC only)."""
    import json

    from flightmfsmc.runner import run_scenario

    ov = ["run.t_final_s=2"]
    base = SCENARIOS / "baselines" / scenario
    cfg, path = scn.load(base, ov)
    scales = _scales(4, seed=11)
    specs = [run_spec(cfg, path, B_scale=s) for s in scales]
    got = simulate_batched(specs, keep=range(len(specs)))
    gains = set()
    for i, (scale, res) in enumerate(zip(scales, got)):
        ref = run_scenario(base, ov + [f"plant.B_scale={json.dumps(scale.tolist())}", 'run.engine="python"'])
        assert ref.engine == "python"
        _same_logs(ref.log, res.log, i)
        gains.add(float(res.log["aileron_b_hat_radps2_per_rad"].iloc[0]))
        assert_metrics_close(ref.summary, res.summary, (i,), same_names=True)
        for mb in res.summary["channels"].values():
            assert ("sliding_condition_pct" in mb) == ("phi_min" in mb) == (scenario == "3_3_4_roll_smc.toml")
    assert len(gains) == len(scales)      # every run flew with its own model of the effectiveness


# ---------------------------------------------------------------- the coupled-B MIMO law
MIMO = THESIS / "3_3_6_roll.toml"


def test_mimo_runs_of_many_B_and_gains_in_one_batch_equal_their_single_runs():
    """The coupled-B MIMO law (3.205-3.210) in one batch whose runs differ in the plant's B, the law's
    reaching gains and its B_hat bounds (per-run law arrays, one lock-step group).  Oracle: each run as a
    single scenario on the per-step loop (``run.engine = "python"``): logs bit for bit, the same metric names
    (the sliding-surface ones included) and values to 1e-10 relative."""
    import json

    from flightmfsmc.runner import run_scenario

    scales = _scales(3, seed=5)
    variants = [[], ["controller.eta=[2.0, 3.0]"], ["controller.B_upp=[[50.0, 9.7308], [0.58992, 4.0]]"]]
    ovs = [["run.t_final_s=2", f"plant.B_scale={json.dumps(s.tolist())}"] + v for s, v in zip(scales, variants)]
    specs = [run_spec(*scn.load(MIMO, ov)) for ov in ovs]
    assert len({s.signature() for s in specs}) == 1          # one batch
    got = simulate_batched(specs, keep=range(len(specs)))
    for i, (ov, res) in enumerate(zip(ovs, got)):
        ref = run_scenario(MIMO, ov + ['run.engine="python"'])
        assert ref.engine == "python" and ref.summary["status"] == res.summary["status"] == "ok"
        _same_logs(ref.log, res.log, i)
        assert_metrics_close(ref.summary, res.summary, (i,), same_names=True)
        assert all("sliding_condition_pct" in mb for mb in res.summary["channels"].values())
    # the variants flew different laws: their logged B_hat and boundary layers differ
    assert got[2].log["aileron_b_hat_radps2_per_rad"].iloc[0] != got[0].log["aileron_b_hat_radps2_per_rad"].iloc[0]
    assert got[1].log["aileron_phi_radps"].iloc[0] != got[0].log["aileron_phi_radps"].iloc[0]


# ---------------------------------------------------------------- batches, specs and buffers
PID_ROLL = SCENARIOS / "baselines" / "3_3_4_roll_pid.toml"


def test_pid_runs_made_by_with_B_fly_their_own_gains():
    """``RunSpec.with_B`` copies share their channels' law tables: each run must still take its own
    effectiveness (the PID's b from its own D).  Oracle: the same runs built by ``run_spec`` with the
    factor (their own tables), and the logged b equal to the factor times the nominal D[pdot, da]."""
    cfg, path = scn.load(PID_ROLL, ["run.t_final_s=1"])
    base = run_spec(cfg, path)
    fs = [0.5, 1.0, 2.0]
    shared = simulate_batched([base.with_B(base.B * f) for f in fs], keep=range(3))
    own = simulate_batched([run_spec(cfg, path, B_scale=f) for f in fs], keep=range(3))
    i, j = base.output_names.index("pdot_radps2"), base.input_names.index("da_rad")
    for a, b, f in zip(shared, own, fs):
        _same_logs(a.log, b.log)
        assert a.log["aileron_b_hat_radps2_per_rad"].iloc[0] == f * base.D[i, j]


def test_pid_runs_sharing_tables_take_their_own_position_limit():
    """Two runs sharing their law tables with different actuator position limits: the PID's clamp follows
    each run's own limit (oracle: the limited run alone; its integrator is clamped)."""
    import dataclasses

    cfg, path = scn.load(PID_ROLL, ["run.t_final_s=2", "controller.aileron.N_i=0.5"])
    base = run_spec(cfg, path)
    lim = dataclasses.replace(base, actuators=tuple((t, r, 0.05) for t, r, _ in base.actuators))
    both = simulate_batched([base, lim], keep=[0, 1])
    alone = simulate_batched([lim], keep=[0])
    assert both[1].log["aileron_clamped_flag"].max() == 1.0 and both[0].log["aileron_clamped_flag"].max() == 0.0
    _same_logs(both[1].log, alone[0].log)


def test_a_batch_of_runs_of_different_controllers_flies_each_with_its_own():
    """One call with runs of the SISO MFSMC pair, the PID baseline, the coupled MIMO law and the SMC,
    interleaved: each run's log is the one it has alone (the engine groups the runs by law, never flies one
    with another's)."""
    ov = ["run.t_final_s=1"]
    files = [THESIS / "3_3_4_roll.toml", PID_ROLL, THESIS / "3_3_6_roll_true_sign_preserving.toml",
             SCENARIOS / "baselines" / "3_3_4_roll_smc.toml"]
    specs = [run_spec(*scn.load(f, ov)) for f in files]
    assert len({s.signature() for s in specs}) == len(specs)
    order = [0, 1, 2, 3, 1, 0]
    mixed = simulate_batched([specs[i] for i in order], keep=range(len(order)))
    for i, res in zip(order, mixed):
        _same_logs(res.log, simulate_batched([specs[i]], keep=[0])[0].log)


@pytest.mark.parametrize("overrides", [["plant.B_scale=[[1,1],[0,1],[1,1],[1,1]]"],         # b_p = 0: no PID rule
                                       ['channels.aileron.ydot=""', "controller.aileron.b=30.0"]])
def test_run_spec_refuses_what_scenario_build_refuses(overrides):
    """A scenario the single-run builder refuses is refused by ``run_spec`` with the same message (a sweep
    then records that run's error instead of failing its batch in the engine)."""
    from flightmfsmc.errors import ScenarioError

    cfg, path = scn.load(PID_ROLL, overrides)
    with pytest.raises(ScenarioError) as want:
        scn.build(cfg, path)
    with pytest.raises(ScenarioError) as got:
        run_spec(cfg, path)
    assert str(got.value) == str(want.value)


@pytest.mark.parametrize("chunk, tail_is_view", [(400, True), (450, False)])     # 1001 rows: tails 201 and 101
def test_kept_blocks_are_handed_over_as_views_and_a_short_tail_is_copied(chunk, tail_is_view):
    """The kept log's blocks: the buffer one row of the log wide, each full chunk handed over as a view of
    its buffer (no copy), a tail shorter than half a chunk copied so that it does not keep a whole buffer
    alive.  Oracle: the row count and numpy's ownership flags."""
    from flightmfsmc.batched import log_columns, simulate_spec

    spec = run_spec(*scn.load(PID_ROLL, ["run.t_final_s=1"]))
    seen, widths = [], []

    def take(engine, k):
        widths.append((engine.logbuf.shape[1], engine.width, len(log_columns(engine))))
        seen.append(engine.hist[0][-1])
        return False

    simulate_spec(spec, keep_log=True, chunk_steps=chunk, on_chunk=take)
    assert [b.shape[1] for b in seen] == [chunk, chunk, 1001 - 2 * chunk]
    assert all(w[0] == w[1] == w[2] for w in widths)
    assert all(not b.flags.owndata for b in seen[:-1]) and (not seen[-1].flags.owndata) == tail_is_view


@pytest.mark.parametrize("rows", [1, 511, 512, 1001, 10001, 16384, 16385, 65536])
def test_log_columns_start_one_cache_line_apart_modulo_4_kib(rows):
    """The log buffer's columns hold at least a chunk's rows and are one 64-byte cache line longer than a
    multiple of 4 KiB, so that the columns a step writes fall into different cache sets (columns a power of two
    apart share their sets).  Oracle: the byte arithmetic of the buffer the engine allocates (its strides)."""
    from flightmfsmc.batched import simulate_spec
    from flightmfsmc.batched.engine import log_columns_stride

    n = log_columns_stride(rows)
    assert rows <= n < rows + 512 + 8 and (n * 8) % 4096 == 64
    bufs = []
    spec = run_spec(*scn.load(PID_ROLL, ["run.t_final_s=0.05"]))
    simulate_spec(spec, keep_log=True, chunk_steps=rows, on_chunk=lambda e, k: bufs.append(e.logbuf) and False)
    assert bufs and all(b.flags.c_contiguous and b.strides[1] % 4096 == 64 and b.shape[2] >= min(rows, 51)
                        for b in bufs)


def test_run_spec_ignores_a_given_controller_when_B_scale_is_given():
    """``run_spec(controller=...)`` takes the controller scenario.build made of the same configuration; with
    an explicit ``B_scale`` that controller belongs to another plant and must not be used (oracle: the same
    spec built without it; INDI's B_hat comes from the plant)."""
    sc = SCENARIOS / "baselines" / "3_3_4_roll_indi.toml"
    cfg, path = scn.load(sc, ["run.t_final_s=1"])
    nominal = scn.build(cfg, path).controller
    a = simulate_batched([run_spec(cfg, path, B_scale=2.0, controller=nominal)], keep=[0])[0].log
    b = simulate_batched([run_spec(cfg, path, B_scale=2.0)], keep=[0])[0].log
    _same_logs(a, b)


@pytest.mark.parametrize("scenario, variants", [
    ("3_3_4_roll_smc.toml", (['controller.coupling="none"'], ['controller.coupling="inverse"'])),
    ("3_3_4_roll_lqr.toml", ([], ["actuator.tau_s=0.0"]))])      # the LQR then feeds back other states
def test_runs_whose_laws_differ_in_structure_fly_each_its_own_in_one_call(scenario, variants):
    """Runs of one controller whose laws differ in structure (the SMC's coupling, one flag per batch in the
    kernel; the LQR's fed-back states) in one call: each run's log is the one it has alone (the engine must
    split them into batches)."""
    sc = SCENARIOS / "baselines" / scenario
    specs = [run_spec(*scn.load(sc, ["run.t_final_s=1"] + v)) for v in variants]
    both = simulate_batched(specs, keep=[0, 1])
    for s, res in zip(specs, both):
        _same_logs(res.log, simulate_batched([s], keep=[0])[0].log)


def test_an_lqr_with_B_copy_keeping_D_is_designed_on_its_own_B():
    """A ``RunSpec.with_B`` copy that keeps D (only B changes) shares the spec's meta, where the last built
    controller is kept: its LQR must be designed on its own B (oracle: the same copy with an empty meta, no
    kept controller, flown alone)."""
    import dataclasses

    base = run_spec(*scn.load(SCENARIOS / "baselines" / "3_3_4_roll_lqr.toml", ["run.t_final_s=1"]))
    other = base.with_B(base.B * 1.7, D=base.D)
    got = simulate_batched([base, other], keep=[0, 1])[1].log
    want = simulate_batched([dataclasses.replace(other, meta={})], keep=[0])[0].log
    _same_logs(got, want)


def test_a_channel_with_yddot_after_one_without_logs_its_own_three_references():
    """The logged row holds ``lref[c]`` references per channel (3 with a ``yddot``, else 2), so a channel's
    references start after the previous channels' own counts: here the first channel (r, a first-order
    rate law) logs 2 and the second (phi, a second-order law through pdot, stepped) logs 3 -- a row laid out with
    the first channel's count for every channel would shift the second channel's references and all that
    follows.  Oracle: the per-step loop (:func:`flightmfsmc.simulation.simulate`) on the same scenario,
    every column bit for bit (tolerance: none)."""
    ov = ["run.t_final_s=0.3", 'channels.aileron.input="dr_rad"', 'channels.aileron.y="r_radps"',
          'channels.aileron.ydot="rdot_radps2"', 'channels.rudder.input="da_rad"', 'channels.rudder.y="phi_rad"',
          'channels.rudder.ydot="p_radps"', 'channels.rudder.yddot="pdot_radps2"', "controller.rudder.order=2",
          'channels.rudder.command.signals=[{type="step", amplitude=0.3, t_start_s=0.0}]']
    cfg, path = scn.load(ROLL, ov)
    spec = run_spec(cfg, path)
    assert [bool(ch.yddot) for ch in spec.channels] == [False, True]
    got = simulate_batched([spec], keep=[0])[0]
    ref, _ = single_run_scaled(ROLL, ov)
    assert got.summary["status"] == ref.status == "ok"
    assert {"r_radps_ref", "rdot_radps2_ref", "phi_rad_ref", "p_radps_ref", "pdot_radps2_ref"} <= set(got.log)
    assert np.any(got.log["pdot_radps2_ref"].to_numpy() != 0.0)      # the second channel's yddot reference moves
    _same_logs(ref.log, got.log)


def test_commands_differing_in_the_sign_of_a_zero_gain_are_not_one_batch():
    """Two runs whose commands differ only in a filter ``gain`` of ``0.0`` and ``-0.0``: equal as floats, not
    as results (the sign of the zero reaches the reference column), so they must not share one batch whose
    filter is the first run's (found by a mutation review: the batch key compared the command fields as
    floats).  Oracle: each run's own per-step loop (:func:`flightmfsmc.simulation.simulate`), every column
    bit for bit, the sign of zero included (tolerance: none)."""
    ovs = [["run.t_final_s=0.01", f"channels.aileron.command.gain={g}"] for g in ("0.0", "-0.0")]
    got = simulate_batched([run_spec(*scn.load(ROLL, ov)) for ov in ovs], keep=[0, 1])
    for ov, res in zip(ovs, got):
        ref, _ = single_run_scaled(ROLL, ov)
        assert np.signbit(ref.log["p_radps_ref"].iloc[0]) == (ov[-1].endswith("-0.0"))
        _same_logs(ref.log, res.log)


def _one_batch_as_its_single_runs(scenario, runs, chunk_steps=None):
    """The runs of ``scenario`` with the override lists ``runs``, flown as one batch on the serial loop (the
    parallel one runs the same per-run function), each checked against its own run on the per-step loop
    (``run.engine = "python"``): logs bit for bit, metrics to 1e-10 relative (the on-the-fly sums) with the
    same metric names.  Returns the batch's results."""
    from flightmfsmc.runner import run_scenario

    specs = [run_spec(*scn.load(scenario, ov)) for ov in runs]
    assert len({s.signature() for s in specs}) == 1       # one batch
    got = simulate_batched(specs, keep=range(len(specs)), chunk_steps=chunk_steps, parallel=False)
    for i, (ov, res) in enumerate(zip(runs, got)):
        ref = run_scenario(scenario, ov + ['run.engine="python"'])
        assert ref.engine == "python" and ref.summary["status"] == "ok"
        _same_logs(ref.log, res.log, i)
        assert_metrics_close(ref.summary, res.summary, (i,), same_names=True)
    return got


# ---------------------------------------------------------------- faults
# each run's own faults, in one batch: different steps and numbers of fault steps, a delay and a stuck
# rudder, limits cut with a B entry changed, and a rudder rate limit set by a fault only (the rudder has
# none before it): from 1.9 s, and at 2.0 s (the last step: no row has it, its rate_limited_pct is None)
FAULT_RUNS = [
    '[{type="effectiveness", input="da_rad", t_s=0.5, factor=0.5}]',
    '[{type="delay", input="da_rad", t_s=0.2, samples=9}, {type="stuck", input="dr_rad", t_s=0.9}]',
    '[{type="rate_limit", input="da_rad", t_s=0.3, rate_limit_ps=0.2}, {type="position_limit", input="dr_rad", '
    't_s=0.6, position_limit=0.02}, {type="B_step", state="p_radps", input="da_rad", t_s=1.0, factor=0.6}]',
    '[{type="rate_limit", input="dr_rad", t_s=1.9, rate_limit_ps=0.01}]',
    '[{type="rate_limit", input="dr_rad", t_s=2.0, rate_limit_ps=0.01}]',
]


def test_runs_with_different_faults_in_one_batch_equal_their_single_runs():
    """A batch whose runs each have their own faults (the loop's per-run fault steps, delay lines, gains,
    limits, plant terms and the metrics' limit thresholds).  Oracle: each run alone on the per-step loop
    (``run.engine = "python"``, :class:`flightmfsmc.faults.FaultSet`); logs bit for bit, metrics to 1e-10
    relative (the on-the-fly sums) with the same metric names (a limit that no logged row has gives
    ``None``, as :func:`flightmfsmc.metrics.limit_activity`)."""
    ov = ["run.t_final_s=2", "actuator.per_input.dr_rad={rate_limit_ps=inf}"]
    got = _one_batch_as_its_single_runs(SCENARIOS / "robustness/thesis_roll.toml",
                                        [ov + [f"faults={f}"] for f in FAULT_RUNS])
    rudder = [res.summary["channels"]["r_radps"]["rate_limited_pct"] for res in got]
    assert rudder[3] > 0 and rudder[4] is None and rudder[0] is None


# ---------------------------------------------------------------- turbulence
def test_turbulent_runs_of_their_own_seeds_and_B_in_one_batch_equal_their_single_runs():
    """A batch of Dryden-turbulence runs on the linear plant with their own seeds (each run's gust drawn from
    its own ``(seed, "turbulence")`` Generator, topped up between chunks) and B scaled per run.  Oracle: each
    run alone on the per-step loop (:class:`flightmfsmc.turbulence.TurbulentLinearPlant`); logs bit for bit,
    metrics to 1e-10 relative (the on-the-fly sums)."""
    runs = [["run.t_final_s=1.5", f"run.seed={seed}", f"plant.B_scale={scale}"]
            for seed, scale in ((0, 1.0), (1, 1.0), (1, 0.7), (4, 1.6))]
    got = _one_batch_as_its_single_runs(SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", runs,
                                        chunk_steps=256)
    gusts = [res.log["vgust_mps"].to_numpy() for res in got]
    assert not np.array_equal(gusts[0], gusts[1]) and np.array_equal(gusts[1], gusts[2])   # the seed's gust


# ---------------------------------------------------------------- sensors
def test_runs_with_their_own_seeds_and_sensor_parameters_in_one_batch_equal_their_single_runs():
    """A batch whose runs differ in their seed, gyro noise density, bias, quantum and filter cut-off (each
    run's own noise streams and stage parameters, its normal draws topped up between chunks).  Oracle:
    each run alone on the per-step loop (``run.engine = "python"``, :class:`flightmfsmc.sensors.SensorSuite`);
    logs bit for bit, metrics to 1e-10 relative (the on-the-fly sums)."""
    base = ["run.t_final_s=1.5", 'sensors.pdot_radps2={source="filtered", synchronize=true, cutoff_hz=%s}']
    own = [(0, "1.07e-4", "0.0", "0.0", "20.0"), (1, "1.07e-4", "0.0", "0.0", "20.0"),
           (1, "5e-4", "0.002", "1e-4", "35.0"), (9, "0.0", "-0.001", "0.0", "12.0")]
    runs = [[base[0], base[1] % cut, f"run.seed={seed}",
             f"sensors.p_radps={{noise_density={nd}, bias={b}, quantum={qn}}}"] for seed, nd, b, qn, cut in own]
    got = _one_batch_as_its_single_runs(SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", runs, chunk_steps=256)
    logs = [res.log["p_radps_meas"].to_numpy() for res in got]
    assert not np.array_equal(logs[0], logs[1])     # the seed changes the noise


def test_mimo_runs_with_B_identified_online_in_one_batch_equal_their_single_runs():
    """The coupled MIMO law with B identified online (RLS on the linear loop: each run's own estimator state,
    B_hat and inverse): runs that differ in the plant's B (the model-free case: the law never reads it) and in
    the estimator's forgetting, flown as one batch.  Oracle: each run on the per-step loop, logs bit for bit,
    metrics to 1e-10 relative; the identified B_hat ends near each run's own plant's B (a sanity check of
    what the batch identified, 20 % on b11)."""
    import json

    scenario = THESIS / "3_3_6_roll_online_B.toml"
    scales = _scales(3, seed=13)
    runs = [["run.t_final_s=3", f"plant.B_scale={json.dumps(s.tolist())}"] for s in scales]
    runs[2].append("controller.identification.lam_min=0.999")
    got = _one_batch_as_its_single_runs(scenario, runs)
    base = scn.build(*scn.load(scenario, ["run.t_final_s=3"])).plant.B
    for s, res in zip(scales, got):
        b11 = base[1, 0] * s[1, 0]
        assert res.log["B_hat_pdot_radps2_by_da_rad"].iloc[-1] == pytest.approx(b11, rel=0.2)


def test_indi_runs_with_B_identified_online_in_one_batch_equal_their_single_runs():
    """INDI with ``adaptive = "rls"`` on the linear loop, runs of different plant B and initial guesses (the
    model scale) in one batch.  Oracle: each run on the per-step loop, logs bit for bit, metrics to 1e-10
    relative; each run's identified b11 ends within 20 % of its own plant's (what the batch identified)."""
    import json

    scenario = SCENARIOS / "baselines" / "3_3_4_roll_indi.toml"
    scales = _scales(3, seed=17)
    runs = [["run.t_final_s=2", 'controller.adaptive="rls"', f"plant.B_scale={json.dumps(s.tolist())}",
             f"controller.model_scale={m}"] for s, m in zip(scales, (1.0, 0.5, 2.0))]
    got = _one_batch_as_its_single_runs(scenario, runs)
    base = scn.build(*scn.load(scenario, ["run.t_final_s=2"])).plant.B
    for s, res in zip(scales, got):
        assert res.log["B_hat_pdot_radps2_by_da_rad"].iloc[-1] == pytest.approx(base[1, 0] * s[1, 0], rel=0.2)


def test_mimo_runs_with_a_dither_of_their_own_seeds_in_one_batch_equal_their_single_runs():
    """The coupled MIMO law with B identified online and the identification's dither, runs of their own seeds
    (each run's dither drawn from its own controller's generator, topped up between chunks of 256 steps) and
    B in one batch.  Oracle: each run on the per-step loop, logs bit for bit; the seed changes the dither."""
    import json

    scenario = THESIS / "3_3_6_roll_online_B.toml"
    scales = _scales(3, seed=19)
    runs = [["run.t_final_s=1.5", "controller.identification.dither_amplitude=0.01",
             "controller.identification.dither_hold_steps=9", f"run.seed={seed}",
             f"plant.B_scale={json.dumps(s.tolist())}"] for seed, s in zip((0, 1, 1), scales)]
    runs[2][-1] = f"plant.B_scale={json.dumps(scales[1].tolist())}"      # run 2: run 1 again
    got = _one_batch_as_its_single_runs(scenario, runs, chunk_steps=256)
    u = [res.log["da_rad_cmd"].to_numpy() for res in got]
    assert not np.array_equal(u[0], u[1]) and np.array_equal(u[1], u[2])


def test_turbulent_runs_with_their_own_matrix_faults_in_one_batch_equal_their_single_runs():
    """Dryden turbulence with an A_step fault of each run's own factor (and one without): the gust columns of
    each run's changed model are its own (TurbulentLinearPlant.set_matrices in the single run).  Oracle: each
    run alone on the per-step loop; logs bit for bit."""
    fault = 'faults=[{{type="A_step", state="p_radps", of="beta_rad", t_s=0.4, factor={}}}]'
    runs = [["run.t_final_s=1.2", "run.seed=2", fault.format(f)] for f in ("1.5", "0.5", "1.0")]
    got = _one_batch_as_its_single_runs(SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", runs,
                                        chunk_steps=256)
    p = [res.log["p_radps"].to_numpy() for res in got]
    assert not np.array_equal(p[0], p[1])
