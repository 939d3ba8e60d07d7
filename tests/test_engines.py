"""The runner's two loops: the compiled closed loop and the per-step loop give the same run.

``run_scenario`` flies a linear plant with SISO MFSMC, coupled MIMO MFSMC, PID, LQR, INDI (constant B_hat) or
the model-based SMC, with or without faults, sensors and Dryden turbulence, on the compiled closed loop
(``engine == "compiled"``), everything else on :func:`flightmfsmc.simulation.simulate`.
Oracle: the per-step loop itself, called directly on the same built scenario: the log must be equal
bit for bit (every column, the sign of zero included) and the status, reason and stop time equal,
for completed runs, runs stopped by an output or a command bound, and a held command (``controller_every`` > 1),
with each law's own paths (the PID's clamped integrator included). The summary: the compiled loop's on-the-fly
metrics against the Python metrics of the per-step log (1e-12 relative), also through the files.
"""
import json

import numpy as np
import pytest

from conftest import SCENARIOS, THESIS, assert_summaries_close
from flightmfsmc import scenario as scn
from flightmfsmc.runner import run_scenario
from flightmfsmc.simulation import simulate

TURB = SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml"
CASES = [
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=3"]),
    (THESIS / "3_3_4_yaw.toml", ["run.t_final_s=3"]),
    (THESIS / "ablation/3_3_4_roll_command2.toml", []),                         # diverges: stops at a bound
    (THESIS / "ablation/3_3_4_roll_actuator2_nolag.toml", ["run.t_final_s=2"]),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=2", "run.controller_every=3"]),
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=2", "run.max_abs_command=5"]),  # stops at a command bound
    # the thesis estimator (3.228-3.236) in the loop: as printed (stops at a bound), on both channels, and
    # with the reversed sign, the negated inside-layer error and constant forgetting
    (THESIS / "3_3_4_roll_as_printed.toml", []),
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=3", "controller.aileron.estimator.enabled=true",
                                  "controller.rudder.estimator.enabled=true"]),
    (THESIS / "3_3_4_yaw.toml", ["run.t_final_s=3", "controller.rudder.estimator.enabled=true",
                                 'controller.rudder.estimator.sign="reversed"',
                                 'controller.rudder.estimator.inside_layer="negate"',
                                 'controller.rudder.estimator.forgetting="constant"']),
    # the PID baseline: both channels, with and without the feedforward and the derivative, a held command,
    # and the integrator clamped at the position limit (a step beyond what the surface can hold: 0.3 rad
    # of aileron travel and a roll command the loop saturates for)
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "baselines/3_3_4_yaw_pid.toml", ["run.t_final_s=2", "controller.rudder.feedforward=false",
                                                  "controller.rudder.T_d_s=0.0"]),
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=2", "run.controller_every=4"]),
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=3", "actuator.position_limit=0.05",
                                                   "controller.aileron.N_i=0.5"]),
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=2", "controller.model_scale=0.5"]),
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=2", "controller.aileron.b=30.0",
                                                   "controller.rudder.b=3.5"]),   # the table's b, not the plant's
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=2", "run.max_abs_command=0.05"]),  # at t = 0
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=2", "run.max_abs_output=40"]),    # at 0.08 s
    # the coupled-B MIMO law (3.205-3.210): the appendix B_hat, the true signs with and without their
    # preservation, sign switching, the per-channel beta with the command memory (stops at an output bound
    # at 1.065 s), a held command, the printed law (stops at 0.045 s) and a command bound at t = 0
    (THESIS / "3_3_6_roll.toml", ["run.t_final_s=3"]),
    (THESIS / "3_3_6_yaw.toml", ["run.t_final_s=2", "run.controller_every=3"]),
    (THESIS / "3_3_6_roll_true_sign.toml", ["run.t_final_s=2"]),
    (THESIS / "3_3_6_roll_true_sign_preserving.toml", ["run.t_final_s=2"]),
    (THESIS / "3_3_6_roll.toml", ["run.t_final_s=3", 'controller.switching="sign"']),
    (THESIS / "3_3_6_roll.toml", ["run.t_final_s=3", 'controller.beta_mode="per_channel"',
                                  'controller.memory="command1"']),
    (THESIS / "3_3_6_roll_as_printed.toml", []),
    (THESIS / "3_3_6_roll.toml", ["run.t_final_s=2", "run.max_abs_command=1.0"]),
    # the coupled law with B identified online (RLS, B_hat and its inverse replaced every step): both shipped
    # cases, a held command, no state regressors, free signs and no bound (the well-conditioned check alone),
    # constant forgetting with the dead zone off, and a command bound
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=3"]),
    (THESIS / "3_3_6_yaw_online_B.toml", ["run.t_final_s=2", "run.controller_every=3"]),
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=2", "controller.identification.states=[]",
                                           "controller.identification.signs=[[0.0]]",
                                           "controller.identification.max_abs_value=0.0"]),
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=2", "controller.identification.lam_min=1.0",
                                           "controller.identification.min_excitation=0.0"]),
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=2", "run.max_abs_command=1.0"]),
    # ... with the identification's dither (held 7 steps: levels that change inside a chunk and across one),
    # on a held command, and INDI's
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=2", "controller.identification.dither_amplitude=0.01",
                                           "controller.identification.dither_hold_steps=7", "run.seed=3"]),
    (THESIS / "3_3_6_yaw_online_B.toml", ["run.t_final_s=2", "controller.identification.dither_amplitude=0.02",
                                          "run.controller_every=2"]),
    (THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=1", "controller.identification.dither_amplitude=0.01",
                                           "controller.identification.dither_hold_steps=7", "run.seed=3",
                                           'controller.memory="command1"']),      # a memory the law reads
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=2", 'controller.adaptive="rls"',
                                                    "controller.identification.dither_amplitude=0.01"]),
    # INDI with B identified online (adaptive = "rls"): the comparison study's regressors, a guess wrong by
    # half, no state regressors on the yaw case with a held command
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml",
     ["run.t_final_s=3", 'controller.adaptive="rls"',
      'controller.identification.states=["beta_rad", "p_radps", "r_radps", "phi_rad"]']),
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=2", 'controller.adaptive="rls"',
                                                    "controller.model_scale=0.5"]),
    (SCENARIOS / "baselines/3_3_4_yaw_indi.toml", ["run.t_final_s=2", 'controller.adaptive="rls"',
                                                   "run.controller_every=2"]),
    # the LQR servo (its design per run, on the run's plant and actuators): both channels, a held command,
    # an actuator-state weight without the feedforward, no lagged input (fewer fed-back states), a wrong model
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "baselines/3_3_4_yaw_lqr.toml", ["run.t_final_s=2", "run.controller_every=3"]),
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=2", "controller.Q_actuators=[1.0]",
                                                   "controller.feedforward=false"]),
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=2", "actuator.tau_s=0.0"]),
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=2", "controller.model_scale=0.5"]),
    # INDI with a constant B_hat: the plant's own, with no integral gain, a given wrong one, a command bound
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "baselines/3_3_4_yaw_indi.toml", ["run.t_final_s=2", "controller.K_i=[0.0]"]),
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=2", "controller.B_hat=[[30.0, -5.0], [0.3, 3.0]]",
                                                    "controller.model_scale=2.0"]),
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=2", "run.max_abs_command=0.2"]),
    # the model-based SMC: the measured coupling on both channels, the inverse and no coupling, sign
    # switching with a held command, a wrong model
    (SCENARIOS / "baselines/3_3_4_roll_smc.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "baselines/3_3_4_yaw_smc.toml", ["run.t_final_s=2"]),
    (SCENARIOS / "baselines/3_3_4_roll_smc.toml", ["run.t_final_s=2", 'controller.coupling="inverse"']),
    (SCENARIOS / "baselines/3_3_4_roll_smc.toml", ["run.t_final_s=2", 'controller.coupling="none"']),
    (SCENARIOS / "baselines/3_3_4_roll_smc.toml", ["run.t_final_s=2", 'controller.aileron.switching="sign"',
                                                   "run.controller_every=2"]),
    (SCENARIOS / "baselines/3_3_4_roll_smc.toml", ["run.t_final_s=2", "controller.model_scale=0.5"]),
    # faults (flightmfsmc.faults) on the compiled loop: the shipped ones (rate and position limits cut and a
    # rudder stuck where it is; a transport delay from t = 0; an effectiveness loss; a B entry changed), a
    # delay lengthened twice at one step and a -0.0 stuck value beside a delayed-then-stuck-then-delayed
    # input, effectiveness losses composed with a reversal, floating with A and B changed at one step (and
    # a fault after the run's end), a reversed aileron (the roll runs away: pdot passes the bound of 5 at
    # 0.759 s), a held command, and the baselines with faults (PID, LQR with a B step and a stuck rudder;
    # the fault block does not depend on the law, and each law's block with faults costs its own compiled
    # variant of the loop: the MIMO law with faults is left out)
    (SCENARIOS / "robustness/thesis_roll_actuator_faults.toml", ["run.t_final_s=4.5"]),
    (SCENARIOS / "robustness/thesis_roll_delay_20ms.toml", ["run.t_final_s=1"]),
    (SCENARIOS / "robustness/thesis_roll_aileron_loss.toml", ["run.t_final_s=2.5"]),
    (SCENARIOS / "robustness/thesis_roll_plant_change.toml", ["run.t_final_s=2.5"]),
    # an A step that takes a term out of a row (the plant's new terms: fewer state terms in the pdot rows), with
    # the two inputs' actuators of different rate limits (each channel's healthy limit in the metrics)
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=2.5", "actuator.per_input.dr_rad={rate_limit_ps=0.2}",
                                                 'faults=[{type="A_step", t_s=1.0, state="p_radps", of="p_radps", '
                                                 'value=0.0}]']),
    # a B step that makes the discretized model overflow: stopped at the fault's step, its row logged
    (SCENARIOS / "robustness/thesis_roll_plant_change.toml", ["run.t_final_s=2.5", "faults.1.factor=-1e6"]),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=1.5", 'faults=[{type="delay", input="da_rad", '
                                                 't_s=0.5, samples=7}, {type="delay", input="da_rad", t_s=1.0, '
                                                 'samples=5}, {type="delay", input="da_rad", t_s=1.0, samples=2}, '
                                                 '{type="stuck", input="dr_rad", t_s=0.2, value=-0.0}]']),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=2.5", 'faults=[{type="delay", input="dr_rad", '
                                                 't_s=0.3, samples=4}, {type="stuck", input="dr_rad", t_s=1.5}, '
                                                 '{type="delay", input="dr_rad", t_s=2.0, samples=3}, {type="effectiveness", '
                                                 'input="da_rad", t_s=0.4, factor=0.5}, {type="effectiveness", '
                                                 'input="da_rad", t_s=0.8, factor=0.3}, {type="reversed", '
                                                 'input="da_rad", t_s=1.0}]']),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=2", 'faults=[{type="floating", input="dr_rad", '
                                                 't_s=0.7}, {type="A_step", state="p_radps", of="p_radps", t_s=1.2, '
                                                 'factor=0.5}, {type="B_step", state="r_radps", input="dr_rad", '
                                                 't_s=1.2, value=0.0}, {type="stuck", input="da_rad", t_s=9.0}]']),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=4", "run.max_abs_output=5",
                                                 'faults=[{type="reversed", input="da_rad", '
                                                 't_s=0.5}]']),
    (SCENARIOS / "robustness/thesis_roll.toml", ["run.t_final_s=1.5", "run.controller_every=3",
                                                 'faults=[{type="delay", input="da_rad", t_s=0.2, samples=3}, '
                                                 '{type="rate_limit", input="dr_rad", t_s=0.0, rate_limit_ps=0.05}]']),
    (SCENARIOS / "baselines/3_3_4_roll_pid.toml", ["run.t_final_s=1.5", 'faults=[{type="effectiveness", '
                                                   'input="da_rad", t_s=0.5, factor=0.5}, {type="delay", '
                                                   'input="da_rad", t_s=0.1, samples=3}]']),
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=1.5", 'faults=[{type="B_step", state="p_radps", '
                                                   'input="da_rad", t_s=0.5, factor=0.5}, {type="stuck", '
                                                   'input="dr_rad", t_s=1.0}]']),
    # sensors (flightmfsmc.sensors) on the compiled loop: the shipped gyro noise (each acceleration source's
    # default) and sensor chain; Levant's differentiator; a difference synchronised with a 200 Hz gyro with
    # delay, bias and quantum; a first-order filtered difference synchronised with a 250 Hz gyro; noise with
    # faults and another seed; INDI with a filtered source; LQR with a quantized 100 Hz position sensor; and
    # a quantized rate that overflows (the per-step loop's OverflowError stop, row k logged)
    (SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", ["run.t_final_s=2"]),
    (SCENARIOS / "robustness/thesis_roll_sensor_chain.toml", ["run.t_final_s=2"]),
    (SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", ["run.t_final_s=1.5",
                                                            'sensors.pdot_radps2={source="levant", lipschitz=50.0}']),
    (SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", ["run.t_final_s=1.5",
                                                            'sensors.pdot_radps2={source="difference", synchronize=true}',
                                                            'sensors.p_radps={rate_hz=200.0, delay_samples=2, '
                                                            'quantum=1e-4, bias=0.01}']),
    (SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", ["run.t_final_s=1.5", 'sensors.pdot_radps2={source="filtered", '
                                                            'filter_order=1, synchronize=true}',
                                                            'sensors.p_radps={rate_hz=250.0, delay_samples=1}']),
    (SCENARIOS / "robustness/thesis_roll_gyro_noise.toml", ["run.t_final_s=1.5", "run.seed=7",
                                                            'faults=[{type="stuck", input="dr_rad", t_s=0.5}, '
                                                            '{type="delay", input="da_rad", t_s=0.2, samples=3}]']),
    (SCENARIOS / "baselines/3_3_4_roll_indi.toml", ["run.t_final_s=1.5", 'sensors.p_radps={}',
                                                    'sensors.pdot_radps2={source="filtered", synchronize=true}']),
    (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", ["run.t_final_s=1.5", 'sensors.p_radps={}',
                                                   'sensors.da_rad={quantum=0.001, rate_hz=100.0}']),
    (THESIS / "ablation/3_3_4_roll_command2.toml", ["run.max_abs_output=inf", "run.max_abs_command=inf",
                                                    "run.t_final_s=6", "sensors.p_radps={quantum=1e-3}"]),
    # Dryden turbulence on the linear plant (the gust filters and their draws in the loop): moderate, severe
    # with another seed and a held command, no roll gust, with input faults, with a noisy gyro, under LQR
    (TURB, ["run.t_final_s=3"]),
    (TURB, ["run.t_final_s=2", 'turbulence.severity="severe"', "run.seed=5", "run.controller_every=2"]),
    (TURB, ["run.t_final_s=2", "turbulence.wingspan_m=0.0"]),
    (TURB, ["run.t_final_s=2", 'faults=[{type="effectiveness", input="da_rad", t_s=0.5, factor=0.5}, '
            '{type="delay", input="dr_rad", t_s=0.3, samples=2}]']),
    (TURB, ["run.t_final_s=2", "sensors.p_radps={noise_density=1e-3}"]),
    # ... with matrix faults: the gust columns follow the changed model (a changed beta column of A moves
    # the side gust's E, a changed p damping the roll gust's), a B entry, and both at one step with a held
    # command
    (TURB, ["run.t_final_s=2", 'faults=[{type="A_step", state="p_radps", of="beta_rad", t_s=0.5, factor=1.5}]']),
    (TURB, ["run.t_final_s=2", 'faults=[{type="A_step", state="p_radps", of="p_radps", t_s=0.7, factor=0.5}, '
            '{type="B_step", state="r_radps", input="dr_rad", t_s=0.7, factor=0.6}]', "run.controller_every=2"]),
    (TURB, ["run.t_final_s=2", 'faults=[{type="B_step", state="p_radps", input="da_rad", t_s=1.0, value=-20.0}]']),
    (TURB, ["run.t_final_s=2", 'controller={type="lqr", states=["beta_rad", "p_radps", "r_radps"], '
            'Q_states=[1.0], Q_actuators=[0.0], Q_integrators=[1e4], R=[1.0], model_scale=1.0}']),
]


def _per_step(scenario, overrides):
    cfg, path = scn.load(scenario, overrides)
    return per_step_built(cfg, scn.build(cfg, path))


def per_step_built(cfg, setup):
    """The per-step loop on a built scenario; its summary from the log by :func:`flightmfsmc.metrics.summarize`
    (the Python metrics, the compiled loop's oracle) kept in ``meta["oracle_summary"]``."""
    from flightmfsmc.metrics import RunStats, summarize

    run = cfg["run"]
    stats = RunStats(setup)     # before the run: it reads the actuators' limits, which faults change
    res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, run["t_final_s"],
                   controller_every=run["controller_every"], max_abs_output=run["max_abs_output"],
                   max_abs_command=run["max_abs_command"], seed=run["seed"])
    stats.feed(res.log)
    res.meta["oracle_summary"] = summarize(res, setup, stats)
    return res


@pytest.mark.parametrize("scenario, overrides", CASES, ids=lambda v: getattr(v, "stem", None) or ",".join(v))
def test_the_compiled_loop_logs_what_the_per_step_loop_logs(monkeypatch, scenario, overrides):
    from flightmfsmc import simulation

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)     # many chunks: the rows' offsets across them
    try:
        out = run_scenario(scenario, overrides)
    except Exception as exc:            # an override the scenario refuses is a broken test case, not a pass
        pytest.fail(f"{scenario.name} {overrides}: {exc}")
    _assert_same_as_per_step(out, _per_step(scenario, overrides))


def _assert_same_as_per_step(out, ref):
    """A compiled run ``out`` (RunOutput) against the per-step run ``ref`` (RunResult): every log column bit
    for bit (dtype and the sign of zero included), the same status, reason and stop time."""
    assert out.engine == "compiled"
    assert list(out.log.columns) == list(ref.log.columns)
    assert len(out.log) == len(ref.log)
    for c in ref.log.columns:
        a, b = out.log[c].to_numpy(), ref.log[c].to_numpy()
        assert a.dtype == b.dtype, c
        np.testing.assert_array_equal(a, b, err_msg=c)
        assert np.array_equal(np.signbit(a), np.signbit(b)), c
    assert (out.summary["status"], out.summary["reason"], out.summary["t_stop_s"]) == (ref.status, ref.reason,
                                                                                        ref.t_stop_s)
    # the summary: the compiled loop's own metrics against the Python metrics of the per-step log (floats to
    # 1e-12 relative: the on-the-fly sums run in another order), every key, verdict and warning equal
    assert_summaries_close(json.loads(json.dumps(out.summary, default=str)),
                           json.loads(json.dumps(ref.meta["oracle_summary"], default=str)))


def test_the_cases_cover_both_stops():
    statuses = {run_scenario(s, o).summary["reason"] is None for s, o in CASES}
    assert statuses == {True, False}


def test_a_streamed_compiled_run_writes_the_files_of_a_per_step_run(tmp_path):
    """Through the files: the compiled run streamed (what ``flightmfsmc run`` does) and the per-step run
    (a sensor chain that is an exact identity would force it; here the per-step run is written by the
    whole-log writer from the directly simulated log) write the same log bytes and summary."""
    from flightmfsmc.logio import write_log
    from flightmfsmc.metrics import summarize

    ov = ["run.t_final_s=2"]
    from flightmfsmc import simulation

    simulation_chunk = simulation.CHUNK_STEPS
    simulation.CHUNK_STEPS = 333
    try:
        out = run_scenario(THESIS / "3_3_4_roll.toml", ov, out_dir=tmp_path / "c", figures=False, keep_log=False)
    finally:
        simulation.CHUNK_STEPS = simulation_chunk
    assert out.engine == "compiled" and out.log is None
    ref = _per_step(THESIS / "3_3_4_roll.toml", ov)
    write_log(ref.log, tmp_path / "p.csv")
    assert (tmp_path / "c" / "log.csv").read_bytes() == (tmp_path / "p.csv").read_bytes()
    cfg, path = scn.load(THESIS / "3_3_4_roll.toml", ov)
    want = json.loads(json.dumps(summarize(ref, scn.build(cfg, path)), default=str))
    got = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert_summaries_close(got, want)
    assert json.loads((tmp_path / "c" / "meta.json").read_text())["engine"] == "compiled"


def test_run_engine_python_takes_the_per_step_loop_with_the_same_log():
    """``run.engine = "python"``: the per-step loop, whatever the scenario; the same log as the compiled loop."""
    auto = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=1"])
    python = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=1", 'run.engine="python"'])
    assert (auto.engine, python.engine) == ("compiled", "python")
    for c in auto.log.columns:
        np.testing.assert_array_equal(auto.log[c].to_numpy(), python.log[c].to_numpy(), err_msg=c)


def test_the_engine_knows_each_controllers_keys_by_name():
    """The batched engine lists the keys it reproduces of every controller it flies; they must be exactly the
    keys of the controller's schema (less online identification and zero tuning, which it refuses), so
    that a key added to a controller fails here until someone decides whether the compiled loop does what
    the key does.  Oracle: the schemas themselves."""
    from flightmfsmc.batched import KNOWN_KEYS
    from flightmfsmc.controllers import indi, lqr, mfsmc, mfsmc_mimo, pid, smc

    online = {"identification", "zero_tuning"}
    assert KNOWN_KEYS["pid_law"] == set(pid.CHANNEL_SCHEMA) and KNOWN_KEYS["pid"] == set(pid.SCHEMA)
    assert KNOWN_KEYS["mimo"] == set(mfsmc_mimo.SCHEMA) - online
    assert KNOWN_KEYS["lqr"] == set(lqr.SCHEMA)
    assert KNOWN_KEYS["indi"] == set(indi.SCHEMA) - online
    assert KNOWN_KEYS["smc"] == set(smc.SCHEMA) and KNOWN_KEYS["smc_law"] == set(smc.CHANNEL_SCHEMA)
    assert KNOWN_KEYS["law"] == set(mfsmc.CHANNEL_SCHEMA) and set(mfsmc.SCHEMA) == online


# a linear lateral model with a heading state (psidot = r), so that both channels of a second-order law have
# y, ydot and yddot among the outputs: aileron (phi, p, pdot), rudder (psi, r, rdot)
PSI_MODEL = """
[model]
name = "thesis_lateral_with_heading"
description = "The thesis lateral model with a heading state psi (psidot = r), for tests"
source = "Hutson, MS thesis, section 3.3.4 and appendix 6.4 (Alat, Blat, Clat, Dlat)"
states = ["beta_rad", "p_radps", "r_radps", "phi_rad", "psi_rad"]
inputs = ["da_rad", "dr_rad"]
outputs = ["beta_rad", "p_radps", "r_radps", "phi_rad", "pdot_radps2", "rdot_radps2", "psi_rad"]
A = [
  [ -0.2316,  0.0633, -0.9956, 0.0510, 0.0],
  [-29.4924, -3.0169,  0.0201, 0.0, 0.0   ],
  [  6.2346, -0.0274, -0.4169, 0.0, 0.0   ],
  [  0.0,     1.0,     0.0631, 0.0, 0.0   ],
  [  0.0,     0.0,     1.0,    0.0, 0.0   ],
]
B = [
  [-0.0052, -0.0310],
  [36.4909, -8.1090],
  [ 0.4916,  2.8274],
  [ 0.0,     0.0   ],
  [ 0.0,     0.0   ],
]
C = [
  [  1.0,      0.0,     0.0,    0.0, 0.0],
  [  0.0,      1.0,     0.0,    0.0, 0.0],
  [  0.0,      0.0,     1.0,    0.0, 0.0],
  [  0.0,      0.0,     0.0,    1.0, 0.0],
  [-29.4924, -3.0169,  0.0201, 0.0, 0.0],
  [  6.2346, -0.0274, -0.4169, 0.0, 0.0],
  [  0.0,      0.0,     0.0,    0.0, 1.0],
]
D = [
  [ 0.0,     0.0   ],
  [ 0.0,     0.0   ],
  [ 0.0,     0.0   ],
  [ 0.0,     0.0   ],
  [36.4909, -8.1090],
  [ 0.4916,  2.8274],
  [ 0.0,     0.0   ],
]
"""
# an SMC design model whose roll row reads a state named like the plant input dr_rad (its applied position)
SMC_MODEL = """
[model]
name = "lateral_with_dr_state"
states = ["beta_rad", "p_radps", "r_radps", "phi_rad", "dr_rad"]
inputs = ["da_rad", "dr_rad"]
outputs = ["beta_rad", "p_radps", "r_radps", "phi_rad"]
A = [
  [ -0.2316,  0.0633, -0.9956, 0.0510, 0.0],
  [-29.4924, -3.0169,  0.0201, 0.0,    2.0],
  [  6.2346, -0.0274, -0.4169, 0.0,    0.0],
  [  0.0,     1.0,     0.0631, 0.0,    0.0],
  [  0.0,     0.0,     0.0,    0.0,  -20.0],
]
B = [
  [-0.0052, -0.0310],
  [36.4909, -8.1090],
  [ 0.4916,  2.8274],
  [ 0.0,     0.0   ],
  [ 0.0,    20.0   ],
]
C = [
  [1.0, 0.0, 0.0, 0.0, 0.0],
  [0.0, 1.0, 0.0, 0.0, 0.0],
  [0.0, 0.0, 1.0, 0.0, 0.0],
  [0.0, 0.0, 0.0, 1.0, 0.0],
]
"""


def test_a_second_order_mimo_law_on_a_linear_plant_compiled_equals_per_step(tmp_path):
    """The coupled MIMO law of order 2 (it reads ydot, yddot and the reference's yddot; every shipped MIMO
    case on a linear plant is of order 1) on the lateral model with a heading state: the compiled log is the
    per-step log bit for bit (oracle: the per-step loop)."""
    model = tmp_path / "lateral_psi.toml"
    model.write_text(PSI_MODEL)
    ov = ["run.t_final_s=1.5", f'plant.aircraft="{model.as_posix()}"', "controller.order=2",
          'channels.aileron.y="phi_rad"', 'channels.aileron.ydot="p_radps"', 'channels.aileron.yddot="pdot_radps2"',
          'channels.rudder.y="psi_rad"', 'channels.rudder.ydot="r_radps"', 'channels.rudder.yddot="rdot_radps2"',
          "controller.lambda=[4.0]"]
    _assert_same_run(THESIS / "3_3_6_roll.toml", ov)
    # with B identified online: the identified derivatives are then the second ones (pdot, rdot)
    _assert_same_run(THESIS / "3_3_6_roll_online_B.toml", ov + ['controller.identification.states=["beta_rad"]'])


def test_an_smc_model_state_measured_as_an_applied_position_compiled_equals_per_step(tmp_path):
    """The model-based SMC on a design model (controller.model) whose roll row reads a state named like a
    plant input (dr_rad, measured as its applied position: an index past the outputs in the kernel): the
    compiled log is the per-step log bit for bit."""
    model = tmp_path / "smc_model.toml"
    model.write_text(SMC_MODEL)
    _assert_same_run(SCENARIOS / "baselines/3_3_4_roll_smc.toml",
                     ["run.t_final_s=1", f'controller.model="{model.as_posix()}"'])


def _assert_same_run(scenario, overrides):
    out, ref = run_scenario(scenario, overrides), _per_step(scenario, overrides)
    assert ref.status == "ok" and len(ref.log) > 1000    # it flew
    _assert_same_as_per_step(out, ref)


def test_a_log_row_width_that_is_not_the_logs_is_refused_before_the_loop_writes(monkeypatch):
    """The engine compares its row width with the log's columns before any compiled call: a wrong width (here
    one too many) is a RuntimeError naming both, with the loop never entered (a narrower buffer than the row
    the loop writes would be overrun)."""
    from flightmfsmc import batched
    from flightmfsmc.batched import engine as eng

    width = eng.log_width
    monkeypatch.setattr(eng, "log_width", lambda *a, **k: width(*a, **k) + 1)

    def never(*a, **k):
        raise AssertionError("the loop ran")

    for name in ("closed_loop_chunk", "closed_loop_chunk_parallel", "closed_loop_one"):
        monkeypatch.setattr(eng, name, never)
    spec = batched.run_spec(*scn.load(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.2"]))
    with pytest.raises(RuntimeError, match="row has"):
        batched.simulate_spec(spec)
