"""The compiled closed loop with a plant it steps through Python: JSBSim aircraft and the thesis's example plants.

``run_scenario`` flies a plant that is not linear on the compiled closed loop when the laws are the SISO
MFSMC pair and nothing else sits in the loop (:func:`flightmfsmc.batched.unsupported_external`); the loop
calls the plant's own ``step`` back at every plant step.  Oracle: the per-step loop
(:func:`flightmfsmc.simulation.simulate`) on the same built scenario: every log column bit for bit (the
sign of zero included), the same status, reason and stop time; for completed runs, turn coordination in
both of its forms, JSBSim's own seeded turbulence, a held command, the thesis estimator, a stop at a
command bound and a stop the plant raises (the bank limit).  The coordination term itself is checked
against :meth:`flightmfsmc.coordination.Coordination.term` bit for bit.
"""
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import SCENARIOS, THESIS
from test_engines import _assert_same_as_per_step, _per_step, per_step_built
from flightmfsmc import batched, scenario as scn
from flightmfsmc.coordination import Coordination
from flightmfsmc.runner import run_scenario
from flightmfsmc.simulation import Instrumentation

G5 = SCENARIOS / "jsbsim/global5000_roll_step.toml"
ANY = SCENARIOS / "any"
ANY_ROLL = ANY / "roll_step.toml"
ROB = SCENARIOS / "robustness"
BANK_LIMIT = ['channels.aileron.command.signals=[{type="pulse", amplitude=0.6, t_start_s=0.0, width_s=8.0}]']
# the comparison study's baselines on the Global 5000 (scenarios/compare/controllers_global5000_roll.toml)
PID = ('controller={type="pid", model_scale=1.0, aileron={crossover_radps=12.5, N_i=4.0, T_d_s=0.04, '
       'feedforward=true}, rudder={crossover_radps=12.5, N_i=4.0, T_d_s=0.04, feedforward=true}}')
LQR = ('controller={type="lqr", states=["beta_rad", "p_radps", "r_radps"], Q_states=[1.0], Q_actuators=[0.0], '
       'Q_integrators=[1e4], R=[1.0], model_scale=1.0}')
LQR_THESIS = LQR      # the thesis-model baseline's own design (scenarios/baselines/3_3_4_roll_lqr.toml)
INDI = 'controller={type="indi", K_p=[8.8], K_i=[29.0], model_scale=1.0}'
MIMO = ('controller={type="mfsmc_mimo", order=1, lambda=[15.0], eta=[4.0], sigma_u=0.2, '
        'B_upp=[[43.78908, 9.7308], [0.58992, 3.39288]], B_low=[[29.19272, 6.4872], [0.39328, 2.26192]], '
        'memory="actuator1", boundary_layer="varying"}')
SMC = ('controller={type="smc", model_scale=1.0, aileron={lambda=5.0, eta=0.17, b_uncertainty=0.2, phi=0.043}, '
       'rudder={lambda=5.0, eta=0.17, b_uncertainty=0.2, phi=0.043}}')
CASES = [
    (G5, []),                                       # coordination "turn" (nonlinear form) on the rudder
    (SCENARIOS / "jsbsim/global5000_yaw_step.toml", []),
    (SCENARIOS / "jsbsim/b737_roll_step.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "jsbsim/t38_roll_step.toml", ["run.t_final_s=3"]),
    (SCENARIOS / "robustness/global5000_roll_turbulence_moderate.toml", ["run.t_final_s=3"]),   # JSBSim's, seeded
    (G5, ["run.t_final_s=3", 'channels.rudder.command.coordination="sideslip"',
          "channels.rudder.command.sideslip_gain_ps=2.0"]),                      # + k_beta beta
    (G5, ["run.t_final_s=3", "run.controller_every=2"]),                         # a held command
    (G5, ["run.t_final_s=3", "controller.aileron.estimator.enabled=true"]),     # the thesis estimator
    (G5, ["run.t_final_s=3", "run.max_abs_command=0.05"]),                       # stops at a command bound
    (G5, BANK_LIMIT),                                                            # the plant stops it
    # the thesis's example systems, stepped in the loop by their compiled RK4 (kernels.examples): constant
    # and varying gains (logged at each controller step, held between them), the coupled pair, substeps,
    # the MIMO law on the coupled-B system with its varying entries, runs that diverge
    (THESIS / "3_3_1_b1.toml", ["run.t_final_s=5"]),
    (THESIS / "3_3_1_b1_as_printed.toml", []),                                   # diverges: an output bound
    (THESIS / "3_3_1_bvar.toml", ["run.t_final_s=5"]),
    (THESIS / "3_3_1_bvar.toml", ["run.t_final_s=3", "run.controller_every=3"]),
    (THESIS / "3_3_2.toml", ["run.t_final_s=4"]),
    (THESIS / "3_3_2_as_printed.toml", []),
    (THESIS / "3_3_3.toml", ["run.t_final_s=3", "plant.substeps=3"]),
    (THESIS / "3_3_5_var_bl.toml", ["run.t_final_s=4"]),
    (THESIS / "3_3_5_const_bl.toml", ["run.t_final_s=3", "plant.B_variation_amplitude=0.0"]),
    # input faults on the example systems whose gains vary: the logged gain is b(t_k) times the input's factor
    # (0 stuck); an effectiveness loss, a stuck surface and a delay, the controller every 1 and 3 steps
    (THESIS / "3_3_1_bvar.toml", ["run.t_final_s=2", 'faults=[{type="effectiveness", input="u_nd", t_s=0.5, '
                                  'factor=0.5}, {type="effectiveness", input="u_nd", t_s=1.2, factor=0.6}]']),
    (THESIS / "3_3_1_bvar.toml", ["run.t_final_s=2", "run.controller_every=3",
                                  'faults=[{type="stuck", input="u_nd", t_s=1.0}]']),
    (THESIS / "3_3_5_var_bl.toml", ["run.t_final_s=2", 'faults=[{type="effectiveness", input="u2_nd", t_s=0.4, '
                                    'factor=0.7}, {type="delay", input="u1_nd", t_s=0.3, samples=4}]']),
    (THESIS / "3_3_2.toml", ["run.t_final_s=2", 'faults=[{type="stuck", input="u1_nd", t_s=0.7, value=0.1}]']),
    # zero tuning (the excitation, the identification, the engagement in Python, the adaptation after it)
    # on JSBSim: the fleet's three manoeuvres, one on another aircraft, one with the adaptation off
    (ANY / "roll_step.toml", []),
    (ANY / "yaw_step.toml", ["run.t_final_s=5"]),
    (ANY / "roll_doublet.toml", ['plant.aircraft="c172p"', "run.t_final_s=5"]),
    (ANY / "roll_step.toml", ["controller.zero_tuning.adapt=false", "run.t_final_s=5"]),
    (ANY / "roll_step.toml", ["run.t_final_s=5", "run.controller_every=2"]),     # a held command
    # the engagement fails (no effectiveness distinguishable at 1e9 standard errors): a stop with no row k
    (ANY / "roll_step.toml", ["controller.zero_tuning.sigma_factor=1e9"]),
    # online identification of the SISO laws' b_hat (no zero tuning) on a linear plant, which the linear
    # loop refuses and the Python-plant loop flies
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=3", "controller.identification.enabled=true"]),
    (G5, ["run.t_final_s=3", "controller.identification.enabled=true"]),        # ... and on JSBSim
    # the identification's dither added to the SISO laws' commands, on the thesis model and on JSBSim, and
    # with a memory the laws read (command1: the dithered command is what they hold)
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=3", "controller.identification.enabled=true",
                                  "controller.identification.dither_amplitude=0.01", "run.seed=5"]),
    (G5, ["run.t_final_s=2", "controller.identification.enabled=true",
          "controller.identification.dither_amplitude=0.005", "controller.identification.dither_hold_steps=3"]),
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.25", "controller.identification.enabled=true",
                                  "controller.identification.dither_amplitude=0.01", "run.seed=5",
                                  'controller.aileron.memory="command1"', 'controller.rudder.memory="command1"']),
    # zero tuning on the thesis's linear model, and that model wrapped by the seeded Dryden turbulence (a
    # plant object whose step draws from its own generator)
    (THESIS / "ablation/3_3_4_roll_zero_tuning.toml", ["run.t_final_s=4"]),
    (SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", ["run.t_final_s=3"]),
    # the baselines on JSBSim, with the constants built on its linearization (the comparison study's
    # controllers), and the laws on the turbulent thesis plant (flown by the linear loop since the gust
    # moved into it: the per-step loop's oracle all the same); the laws over all channels on plants stepped
    # in Python in a batch: test_the_laws_over_all_channels_on_python_stepped_plants_in_one_batch
    (G5, ["run.t_final_s=2", PID]),
    (G5, ["run.t_final_s=2", LQR]),
    (G5, ["run.t_final_s=2", INDI]),
    (G5, ["run.t_final_s=2", SMC]),
    (G5, ["run.t_final_s=2", "controller.model_scale=2.0", INDI]),
    (SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", ["run.t_final_s=2", MIMO]),
    # the robustness study's degraded JSBSim runs: sensors and input faults from the scenario's tables
    (ROB / "global5000_roll_aileron_loss.toml", ["run.t_final_s=3"]),
    (ROB / "global5000_roll_delay_20ms.toml", ["run.t_final_s=2"]),
    (ROB / "global5000_roll_gyro_noise.toml", ["run.t_final_s=2"]),
    (ROB / "global5000_roll_gyro_noise_jsbsim_pdot.toml", ["run.t_final_s=2"]),
    (G5, ["run.t_final_s=2", 'faults=[{type="stuck", input="dr_nd", t_s=0.5}, {type="delay", input="da_nd", '
          't_s=0.2, samples=3}, {type="rate_limit", input="da_nd", t_s=1.0, rate_limit_ps=0.5}]']),
    (G5, ["run.t_final_s=2", 'sensors.p_radps={noise_density=1e-4, rate_hz=100.0, quantum=1e-4}', LQR]),
    # noise on the turbulent thesis plant, and zero tuning on JSBSim reading a noisy gyro
    (SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", ["run.t_final_s=2",
                                                                     'sensors.p_radps={noise_density=1e-3}']),
    (ANY_ROLL, ["run.t_final_s=4", 'sensors.p_radps={noise_density=1e-4, rate_hz=50.0}']),
    (SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", ["run.t_final_s=2", PID]),
    (SCENARIOS / "robustness/thesis_roll_turbulence_moderate.toml", ["run.t_final_s=2", LQR_THESIS]),
]


@pytest.mark.parametrize("scenario, overrides", CASES, ids=lambda v: getattr(v, "stem", None) or ",".join(v)[:40])
def test_the_compiled_loop_flies_a_python_plant_as_the_per_step_loop(monkeypatch, scenario, overrides):
    from flightmfsmc import simulation

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)     # several chunks: the plant carried across them
    out = run_scenario(scenario, overrides)
    _assert_same_as_per_step(out, _per_step(scenario, overrides))


def test_the_cases_reach_each_way_a_run_ends():
    """The cases above are not all completed runs: one stops at a command bound, one is stopped by the plant
    (the bank limit, a PlantLimit the compiled loop words as the per-step loop does), one diverges."""
    reasons = {}
    for s, o in CASES:
        r = run_scenario(s, o).summary["reason"] or "completed"
        reasons[r.split(" ")[0]] = r
    assert "completed" in reasons and "da_nd_cmd" in reasons and "u_nd_cmd" in reasons
    assert reasons["ValueError:"].startswith("ValueError: zero tuning: the effectiveness of")
    assert reasons["PlantLimit:"].startswith("PlantLimit: jsbsim:global5000: bank angle |phi|")


def _built(scenario, overrides=()):
    cfg, path = scn.load(scenario, overrides)
    return cfg, path, scn.build(cfg, path)


def test_a_plant_error_stops_the_run_with_its_log_in_both_loops_alike():
    """A plant whose step raises stops the run at that step with the rows up to it, in both loops alike: a
    ValueError as a stop of the flight, a TypeError (a broken plant) as an error of the code, named as such,
    the exception kept on the result with its traceback rather than lost in the C call back (oracle: the
    per-step loop on the same plant, failing at the same step; the step count by hand: 100 good steps of
    1 ms, row 100 kept)."""
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    plant = setup.plant
    step = plant.step

    def arm(kind):
        calls = [0]

        def failing(d):
            calls[0] += 1
            if calls[0] > 100:
                raise kind("the plant broke")
            return step(d)

        plant.step = failing

    arm(TypeError)
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    arm(TypeError)
    ref = _per_step_built(cfg, setup)
    assert ref.status == "stopped" and ref.reason == ("TypeError: the plant broke at t = 0.1000 s (raised by the code "
                                                      "of the plant or controller, not a result of the flight)")
    assert (got.summary["status"], got.summary["reason"], got.summary["t_stop_s"]) == \
        (ref.status, ref.reason, ref.t_stop_s)
    assert len(got.log) == len(ref.log) == 101
    pd.testing.assert_frame_equal(got.log, ref.log)
    for res in (got, ref):
        assert isinstance(res.error, TypeError) and "the plant broke" in str(res.error)
        assert res.error.__traceback__ is not None
    arm(ValueError)
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    arm(ValueError)
    ref = _per_step_built(cfg, setup)
    assert ref.status == "stopped" and ref.reason == "ValueError: the plant broke at t = 0.1000 s"
    assert (got.summary["status"], got.summary["reason"], got.summary["t_stop_s"]) == \
        (ref.status, ref.reason, ref.t_stop_s)
    assert len(got.log) == len(ref.log) == 101
    assert got.error is None and ref.error is None      # a stop of the flight: no code error kept


def _per_step_built(cfg, setup):
    return per_step_built(cfg, setup)


@pytest.mark.parametrize("scenario, overrides, why", [
    (G5, ['run.engine="python"'], "run.engine"),
])
def test_what_the_compiled_loop_does_not_fly_on_a_python_plant_goes_to_the_per_step_loop(scenario, overrides, why):
    """An explicit ``run.engine = "python"`` keeps the per-step loop, with the reason
    :func:`flightmfsmc.batched.unsupported_external` gives naming the key (sensors, input and matrix faults fly
    compiled: CASES, test_a_matrix_fault_on_a_python_plant_flies_compiled_as_the_per_step_loop)."""
    try:
        cfg, path, setup = _built(scenario, overrides)
    except Exception as exc:          # an override the scenario refuses is a broken case, not a pass
        pytest.fail(f"{overrides}: {exc}")
    reason = batched.unsupported_external(cfg, setup.plant, setup.controller)
    assert reason is not None and why in reason
    with pytest.raises(Exception, match="compiled loop can fly"):
        batched.external_spec(cfg, setup, path)


def test_a_plant_whose_gains_vary_in_time_flies_compiled_unless_its_own_step_needs_python():
    """The thesis's example systems fly the compiled loop with gains that vary in time (their logged ``b_true``
    read at each controller step in the loop: CASES checks the logs), under input faults too.  The per-step
    loop keeps them, with the reason, when the plant's step is not the compiled one (replaced on the
    instance: the gains are then the plant's to log); a plant with constant gains and its step replaced is
    called back through Python."""
    cfg, path, setup = _built(THESIS / "3_3_1_bvar.toml")
    assert setup.plant.gains_time_varying
    assert batched.unsupported_external(cfg, setup.plant, setup.controller) is None
    assert run_scenario(THESIS / "3_3_1_bvar.toml", ["run.t_final_s=0.5"]).engine == "compiled"
    cfg, path, setup = _built(THESIS / "3_3_1_bvar.toml")
    setup.plant.step = setup.plant.step         # the bound method, now the instance's own
    assert setup.plant.compiled_form() is None
    assert "vary in time" in batched.unsupported_external(cfg, setup.plant, setup.controller)
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=0.3"])
    calls = [0]
    step = setup.plant.step

    def counted(d):
        calls[0] += 1
        return step(d)

    setup.plant.step = counted
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    assert calls[0] == 300 and got.summary["status"] == "ok"


# measurement layout of the term tests: outputs (below q) then applied positions
_NAMES = ["phi", "p", "vt", "theta", "q", "r", "beta", "betadot", "d0"]


@pytest.mark.parametrize("form", ["nonlinear", "nonlinear_no_theta", "linear", "linear_sideslip",
                                  "nonlinear_sideslip_betadot", "nonlinear_sideslip_none"])
def test_the_compiled_coordination_term_is_the_python_one_bit_for_bit(form):
    """:func:`flightmfsmc.kernels.closed_loop.coordination_term` against
    :meth:`flightmfsmc.coordination.Coordination.term` on 300 random measurement vectors of each form
    (bank up to +-80 deg, airspeeds from 0.5 m/s, i.e. through the g/V = 0 guard); equality of the bits
    is the tolerance, since the loop's references must log what the per-step loop's do."""
    from flightmfsmc.kernels.closed_loop import coordination_term

    ix = {n: i for i, n in enumerate(_NAMES)}
    if form.startswith("nonlinear"):
        index = {k: ix[k] for k in ("phi", "p", "vt", "theta", "q", "r")}
        if form == "nonlinear_no_theta":
            index = {k: ix[k] for k in ("phi", "p", "vt")}
        kb = 0.0
        if "sideslip" in form:
            index["beta"], kb = ix["beta"], 1.7
            if form.endswith("betadot"):
                index["betadot"] = ix["betadot"]
        co = Coordination(index, None, k_beta=kb)
    else:
        phidot_row = ((ix["p"], 1.0), (ix["r"], 0.0631), (ix["d0"], -0.25))
        betadot_row = ((ix["beta"], -0.2316), (ix["p"], 0.0633), (ix["r"], -0.9956), (ix["phi"], 0.0510))
        co = Coordination({"phi": ix["phi"], "beta": ix["beta"]}, 0.05104, phidot_row,
                          betadot_row if form == "linear_sideslip" else (),
                          k_beta=1.3 if form == "linear_sideslip" else 0.0)
    C_ = batched.coordination_arrays([batched.ChannelSpec("r", "dr", "r", "rdot", None, {}, {}, co)], q=8)
    rng = np.random.default_rng(7)
    for _ in range(300):
        y = rng.normal(size=9) * [0.8, 1.0, 1.0, 0.4, 0.5, 0.5, 0.1, 0.2, 0.3]
        y[0] = rng.uniform(-1.4, 1.4)
        y[2] = rng.choice([rng.uniform(0.5, 1.5), rng.uniform(50, 300)])
        Y, Dp = y[None, :8].copy(), y[None, 8:].copy()
        got = coordination_term(C_[0][0], C_[1][0], C_[2][0], C_[3][0], C_[4][0], C_[5][0], Y, Dp, 0, 8)
        want = co.term(list(y))
        assert [float(v).hex() for v in got] == [float(v).hex() for v in want], (form, y)
        assert math.isfinite(got[0])


def _plugin_scenario(f, plant_type, actuator="", command=""):
    """Write a 2 s roll step (dt 0.01 s) of the plug-in plant ``plant_type`` under the SISO MFSMC law to ``f``,
    with ``actuator`` and ``command`` TOML lines added to their tables; ``f``."""
    f.write_text(f"""
[run]
dt_s = 0.01
t_final_s = 2.0
[plant]
type = "{plant_type}"
{actuator}[channels.roll]
input = "da"
y = "p_radps"
ydot = "pdot_radps2"
[channels.roll.command]
{command}signals = [{{ type = "step", amplitude = 0.2, t_start_s = 0.0 }}]
[controller]
type = "mfsmc_siso"
[controller.roll]
b_upp0 = 12.0
b_low0 = 8.0
""")
    return f


def test_a_plant_from_outside_the_package_flies_on_the_compiled_loop(tmp_path, monkeypatch):
    """The example plug-in plant (``tests/extplugins/first_order_plant.py``, named ``module:Class``) under the
    SISO MFSMC law: a plant written by a user, with no compiled code, gets the compiled loop (it says its
    gains do not vary in time); oracle: the per-step loop, bit for bit."""
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent / "extplugins"))
    f = _plugin_scenario(tmp_path / "plugin_mfsmc.toml", "first_order_plant:FirstOrderPlant")
    out = run_scenario(f)
    _assert_same_as_per_step(out, _per_step(f, []))
    assert out.summary["status"] == "ok"


def test_an_identification_gone_non_finite_stops_as_in_the_per_step_loop():
    """A plant whose measured pdot turns nan at step 50, under the SISO laws' online identification: the RLS
    estimate becomes non-finite at the next controller step and the run stops there with no row for it,
    worded by ``IncrementalRLS.update``'s ArithmeticError; oracle: the per-step loop on the same plant."""
    cfg, path, setup = _built(THESIS / "3_3_4_roll.toml", ["run.t_final_s=1", "controller.identification.enabled=true",
                                                            "run.max_abs_output=inf"])
    plant = setup.plant
    step = plant.step
    i_pdot = list(plant.output_names).index("pdot_radps2")

    def arm():
        calls = [0]

        def poisoned(d):
            calls[0] += 1
            y = list(step(d))
            if calls[0] >= 50:
                y[i_pdot] = math.nan
            return y

        plant.step = poisoned

    assert batched.unsupported_external(cfg, plant, setup.controller) is None
    arm()
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    arm()
    ref = _per_step_built(cfg, setup)
    assert ref.status == "stopped" and ref.reason.startswith("ArithmeticError: the effectiveness estimate")
    assert (got.summary["status"], got.summary["reason"], got.summary["t_stop_s"]) == (ref.status, ref.reason,
                                                                                       ref.t_stop_s)
    assert len(got.log) == len(ref.log)
    for c in ref.log.columns:
        np.testing.assert_array_equal(got.log[c].to_numpy(), ref.log[c].to_numpy(), err_msg=c)


# The tests below close mutations a review of this path left alive (named M.. after its list).
# the "aircraft" plant type on a linear-model file: a LinearPlant that is not plant.type = "linear", so it
# takes the compiled loop through the call back, with the LINEARIZED coordination form (c phi, the A rows)
LINEAR_AIRCRAFT = ["plant.aircraft=thesis_lateral", "controller.zero_tuning.enabled=false", "run.t_final_s=3",
                   "run.target_max_error_pct=0.0", "run.max_abs_command=100.0", "actuator.limit_from_plant=false",
                   "controller.aileron.b_upp0=50.0", "controller.aileron.b_low0=25.0",
                   "controller.rudder.b_upp0=4.0", "controller.rudder.b_low0=2.0"]


def _same_log(got, ref):
    assert list(got.columns) == list(ref.columns)
    assert len(got) == len(ref)
    for c in ref.columns:
        a, b = got[c].to_numpy(), ref[c].to_numpy()
        np.testing.assert_array_equal(a, b, err_msg=c)
        assert np.array_equal(np.signbit(a), np.signbit(b)), c


# ---- M07: the linearized coordination form (a mutation that dropped it from the loop survived)
@pytest.mark.parametrize("extra", [[], ['channels.rudder.command.coordination="sideslip"',
                                        "channels.rudder.command.sideslip_gain_ps=2.0"]], ids=["turn", "sideslip"])
def test_the_linearized_coordination_flies_on_the_compiled_loop_as_the_per_step_loop(monkeypatch, extra):
    from flightmfsmc import simulation

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)
    ov = LINEAR_AIRCRAFT + extra
    cfg, path, setup = _built(ANY_ROLL, ov)
    co = setup.channels[1].coordination
    assert co is not None and co.g_over_v is not None          # the linearized form is the one flown
    out = run_scenario(ANY_ROLL, ov)
    ref = _per_step(ANY_ROLL, ov)
    _assert_same_as_per_step(out, ref)
    assert out.summary["status"] == "ok"
    assert np.abs(ref.log["r_radps_ref"]).max() > 1e-3        # the rudder's only reference is the coordination


# ---- M31: a LINEAR plant (plant.type = "linear") with coordination must not reach run_spec, which drops it
def test_a_linear_plant_with_coordination_logs_what_the_per_step_loop_logs():
    ov = LINEAR_AIRCRAFT + ['plant.type="linear"']
    out = run_scenario(ANY_ROLL, ov)
    ref = _per_step(ANY_ROLL, ov)
    assert np.abs(ref.log["r_radps_ref"]).max() > 1e-3
    _same_log(out.log, ref.log)          # whichever engine flies it
    assert (out.summary["status"], out.summary["reason"]) == (ref.status, ref.reason)


# ---- M16, M17: an interrupt raised in the plant's step (Ctrl-C under the default SIGINT handler)
def test_an_interrupt_in_the_plant_step_is_an_interrupted_run_as_in_the_per_step_loop():
    """Per-step loop: KeyboardInterrupt while advancing from step k is "interrupted at t = k dt" with row k
    kept.  The compiled loop must neither re-raise it nor lose it in the C call back."""
    def arm(setup):
        step, calls = setup.plant.step, [0]

        def interrupted(d):
            calls[0] += 1
            if calls[0] > 100:
                raise KeyboardInterrupt
            return step(d)

        setup.plant.step = interrupted

    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    arm(setup)
    try:
        got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    except KeyboardInterrupt:           # caught here, or pytest itself would stop on it
        pytest.fail("the compiled loop re-raised the plant's KeyboardInterrupt instead of stopping the run")
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    arm(setup)
    ref = _per_step_built(cfg, setup)
    assert ref.status == "interrupted" and ref.t_stop_s == pytest.approx(0.1)
    assert (got.summary["status"], got.summary["reason"], got.summary["t_stop_s"]) == \
        (ref.status, ref.reason, ref.t_stop_s)
    assert len(got.log) == len(ref.log) == 101


# ---- M19: the plant is handed a fresh list of the positions, not a view of the loop's array
def test_a_plant_that_keeps_the_inputs_it_was_given_sees_them_unchanged():
    """A plant with a one-step input delay keeps the sequence object it is given (the per-step loop hands
    it a new list each step); a view of the loop's Dp row would change under it at the next step."""
    def delay(setup):
        step, held = setup.plant.step, [None]

        def delayed(d):
            prev, held[0] = held[0], d
            return step(d if prev is None else prev)

        setup.plant.step = delayed

    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=2"])
    delay(setup)
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=2"])
    delay(setup)
    ref = _per_step_built(cfg, setup)
    _same_log(got.log, ref.log)


# ---- M20, M21: the plant's reset receives run.seed (not None, not another seed)
def test_jsbsim_turbulence_with_a_non_default_seed_is_the_per_step_loops(monkeypatch):
    """JSBSim's generators treat seeds 0 and 1 alike (minstd: 0 is taken as 1), so the default seed 0 cannot
    tell a wrong seed; 12345 does (checked: its turbulence differs from seed 0's)."""
    from flightmfsmc import simulation

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)
    s = SCENARIOS / "robustness/global5000_roll_turbulence_moderate.toml"
    ov = ["run.t_final_s=2", "run.seed=12345"]
    ref = _per_step(s, ov)
    assert not np.array_equal(ref.log["p_radps"], _per_step(s, ["run.t_final_s=2", "run.seed=0"]).log["p_radps"])
    _assert_same_as_per_step(run_scenario(s, ov), ref)


# ---- M22, M29: INDI's online identification of B_hat on a Python plant, with and without the identification's
# dither (drawn between chunks, its levels held 7 steps across their ends), flies compiled as the per-step loop
def test_indi_identifying_online_on_a_python_plant_with_a_dither_flies_compiled(monkeypatch):
    from flightmfsmc import simulation

    rls = INDI.replace("model_scale=1.0}", 'model_scale=1.0, adaptive="rls"}')
    monkeypatch.setattr(simulation, "CHUNK_STEPS", 150)     # several chunks: the estimator carried across them
    for ov in (["run.t_final_s=1", rls, "controller.identification.dither_amplitude=0.001",
                "controller.identification.dither_hold_steps=7"], ["run.t_final_s=1", rls]):
        cfg, path, setup = _built(G5, ov)
        assert batched.unsupported_external(cfg, setup.plant, setup.controller) is None
        _assert_same_as_per_step(run_scenario(G5, ov), _per_step(G5, ov))
    cfg, path, setup = _built(G5, ["run.t_final_s=1", PID])
    assert batched.unsupported_external(cfg, setup.plant, None) is not None      # constants read from the built one
    assert run_scenario(G5, ["run.t_final_s=1", PID]).engine == "compiled"


BSTEP = 'faults=[{type="B_step", state="p_radps", input="da_rad", t_s=0.5, factor=0.5}]'


@pytest.mark.parametrize("scenario, overrides", [
    # zero tuning on the turbulent thesis plant (which only the loop of a plant stepped in Python flies): its
    # set_matrices moves the gust columns with the model
    (ANY_ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=1.5", BSTEP,
                'turbulence={severity="moderate", airspeed_mps=192.0, altitude_m=9144.0, wingspan_m=28.65}']),
    # online identification of b_hat on the thesis model: an A step and a B value at one step, a B step later
    (THESIS / "3_3_4_roll.toml", ["run.t_final_s=1.5", "controller.identification.enabled=true",
                                  'faults=[{type="A_step", state="p_radps", of="p_radps", t_s=0.3, factor=2.0}, '
                                  '{type="B_step", state="r_radps", input="dr_rad", t_s=0.3, value=1.5}, '
                                  '{type="B_step", state="p_radps", input="da_rad", t_s=0.9, factor=0.6}]']),
])
def test_a_matrix_fault_on_a_python_plant_flies_compiled_as_the_per_step_loop(monkeypatch, scenario, overrides):
    """A_step and B_step faults change the plant's own matrices: the compiled loop of a plant stepped in Python
    calls the run's plant's ``set_matrices`` with the matrices the faults leave, from the call back of the
    fault's step (the faults fired once on a copy of the plant at set-up give them, and the logged
    effectiveness).  Oracle: the per-step loop, logs bit for bit over several chunks; and the run's plant
    left with the faulted matrices, which a second run on the same built plant resets first (its logs the
    first run's)."""
    from flightmfsmc import simulation

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)
    cfg, path, setup = _built(scenario, overrides)
    assert batched.unsupported(cfg) is not None          # not the linear loop's: the plant is stepped in Python
    assert batched.unsupported_external(cfg, setup.plant, setup.controller) is None
    out = run_scenario(scenario, overrides)
    _assert_same_as_per_step(out, _per_step(scenario, overrides))
    spec = batched.external_spec(cfg, setup, path)
    first = batched.simulate_spec(spec).log
    assert not np.array_equal(setup.plant.B, scn.build(cfg, path).plant.B)     # the faulted B stays with the plant
    second = batched.simulate_spec(batched.external_spec(cfg, setup, path)).log
    _same_log(first, second)


# ---- M24, M25: a plant that carries its own sensors or faults (no [sensors]/[faults] table to refuse)
@pytest.mark.parametrize("inst", [Instrumentation(sensors=object()), Instrumentation(faults=object())],
                         ids=["sensors", "faults"])
def test_a_plant_carrying_its_own_instrumentation_is_refused(inst):
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    assert batched.unsupported_external(cfg, setup.plant, setup.controller) is None
    setup.plant.instrumentation = inst
    reason = batched.unsupported_external(cfg, setup.plant, setup.controller)
    assert reason is not None and "sensors or faults" in reason


# ---- M32: runs of one batch each step their own plant
def test_a_batch_of_python_plants_steps_each_runs_own_plant():
    """3.3.1 with b = 1 and b = 3: the same signature, so simulate_batched flies them as one batch; each log
    must be its own per-step run's (the plant of run r, its gains included)."""
    specs, refs = [], []
    for f in ("3_3_1_b1.toml", "3_3_1_b3.toml"):
        cfg, path, setup = _built(THESIS / f, ["run.t_final_s=1"])
        specs.append(batched.external_spec(cfg, setup, path))
        cfg, path, setup = _built(THESIS / f, ["run.t_final_s=1"])
        refs.append(_per_step_built(cfg, setup))
    assert specs[0].signature() == specs[1].signature()       # one engine, N = 2
    got = batched.simulate_batched(specs, keep=[0, 1])
    for g, ref in zip(got, refs):
        _same_log(g.log, ref.log)


def test_the_laws_over_all_channels_on_python_stepped_plants_in_one_batch():
    """The coupled MIMO law and LQR with the constants of their built controllers, each on two plants stepped
    through Python in one batch (the thesis model with B scaled by 1 and 0.8: a linear plant object, which
    external_spec takes as any plant).  Oracle: each run alone on the per-step loop on its own built setup;
    logs bit for bit."""
    for scenario, extra in ((THESIS / "3_3_6_roll.toml", []), (SCENARIOS / "baselines/3_3_4_roll_lqr.toml", [])):
        specs, refs = [], []
        for scale in ("1.0", "0.8"):
            ov = ["run.t_final_s=1.5", f"plant.B_scale={scale}", *extra]
            cfg, path, setup = _built(scenario, ov)
            specs.append(batched.external_spec(cfg, setup, path))
            cfg, path, setup = _built(scenario, ov)
            refs.append(_per_step_built(cfg, setup))
        assert specs[0].plant is not None and specs[0].signature() == specs[1].signature()    # one engine, N = 2
        got = batched.simulate_batched(specs, keep=[0, 1])
        for g, ref in zip(got, refs):
            _same_log(g.log, ref.log)
        assert not np.array_equal(got[0].log["p_radps"], got[1].log["p_radps"])     # each its own plant


# ---- M04, M11: the coordination term at the edges the random test does not reach
@pytest.mark.parametrize("layout", [["theta", "phi", "p", "vt", "q", "r"], ["phi", "p", "vt", "theta", "q", "r"]],
                         ids=["theta_first", "theta_fourth"])
@pytest.mark.parametrize("vt", [1.0, 0.999999, 1.000001, 150.0])
def test_the_compiled_coordination_term_at_index_zero_and_at_the_airspeed_guard(layout, vt):
    """A measurement at index 0 (theta first: ``>= 0`` is "measured") and an airspeed of exactly 1 m/s
    (``g/V = 0`` at ``V <= 1``), against Coordination.term bit for bit."""
    from flightmfsmc.kernels.closed_loop import coordination_term

    index = {n: i for i, n in enumerate(layout)}
    co = Coordination(index, None)
    C_ = batched.coordination_arrays([batched.ChannelSpec("r", "dr", "r", "rdot", None, {}, {}, co)], q=6)
    y = np.zeros(6)
    vals = {"theta": 0.3, "phi": 0.5, "p": 0.2, "vt": vt, "q": 0.1, "r": -0.15}
    for n, i in index.items():
        y[i] = vals[n]
    got = coordination_term(C_[0][0], C_[1][0], C_[2][0], C_[3][0], C_[4][0], C_[5][0], y[None].copy(),
                            np.zeros((1, 0)), 0, 6)
    want = co.term(list(y))
    assert [float(v).hex() for v in got] == [float(v).hex() for v in want]
    assert math.isfinite(got[0])


# ---- two defects the review found, fixed
@pytest.mark.parametrize("broken", ["step_returns_none", "step_returns_short", "reset_returns_none"])
def test_a_plant_that_breaks_the_protocol_is_named_as_broken_in_both_loops(broken):
    """A plant returning None or too few outputs is a broken plant, not a diverged run.  From ``reset`` (before
    any row) both loops raise a TypeError naming the method; from ``step`` both stop the run at that step with
    that TypeError as the reason, named an error of the code, and the 101 rows before it (the compiled loop
    once reported None as nan and a short list as a ValueError stop; the per-step loop once raised an
    IndexError from its log).  Oracle: the two loops against each other, and the step count by hand."""
    def arm(setup):
        plant, step, calls = setup.plant, setup.plant.step, [0]
        if broken == "reset_returns_none":
            plant.reset = lambda seed=None: None
            return

        def bad(d):
            calls[0] += 1
            y = step(d)
            if calls[0] > 100:
                return None if broken == "step_returns_none" else y[:-1]
            return y

        plant.step = bad

    method = "reset" if broken == "reset_returns_none" else "step"
    named = rf"\.{method} returned .*expected its 3 outputs"
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    arm(setup)
    if method == "reset":
        with pytest.raises(TypeError, match=named):
            _per_step_built(cfg, setup)
        cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
        arm(setup)
        with pytest.raises(TypeError, match=named):
            batched.simulate_spec(batched.external_spec(cfg, setup, path))
        return
    ref = _per_step_built(cfg, setup)
    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=1"])
    arm(setup)
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    assert ref.status == got.summary["status"] == "stopped"
    assert re.match("TypeError: .*" + named[2:], ref.reason) and "not a result of the flight" in ref.reason
    assert got.summary["reason"] == ref.reason and got.summary["t_stop_s"] == ref.t_stop_s == 0.1
    assert len(got.log) == len(ref.log) == 101
    assert isinstance(got.error, TypeError) and isinstance(ref.error, TypeError)


def test_a_plant_whose_dt_is_not_run_dt_keeps_the_per_step_loop(tmp_path, monkeypatch):
    """A plug-in plant that steps at its own 0.02 s under run.dt_s = 0.01: scenario.build made the actuators,
    filters and laws at run.dt_s, which the per-step loop keeps, while the compiled loop would clock them at
    the plant's dt (the review measured the actuator positions 0.02 apart); it is refused, naming both, and
    flies the per-step loop."""
    (tmp_path / "fixed_dt_plant.py").write_text(
        "from first_order_plant import FirstOrderPlant\n\n\n"
        "class FixedDtPlant(FirstOrderPlant):\n"
        "    @classmethod\n"
        "    def from_config(cls, cfg, dt, ctx):\n"
        "        return cls(cfg['a_ps'], cfg['b_ps2'], 0.02, cfg['p0_radps'])     # its own step, not dt\n")
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent / "extplugins"))
    monkeypatch.syspath_prepend(str(tmp_path))
    f = _plugin_scenario(tmp_path / "s.toml", "fixed_dt_plant:FixedDtPlant", actuator="[actuator]\ntau_s = 0.05\n",
                         command='filter = "first_order"\ntau_s = 0.3\n')
    cfg, path, setup = _built(f)
    why = batched.unsupported_external(cfg, setup.plant, setup.controller)
    assert why is not None and "0.02" in why and "run.dt_s = 0.01" in why
    assert run_scenario(f).engine == "python"


def test_the_mimo_law_with_online_B_flies_a_plant_stepped_in_python_as_the_per_step_loop():
    """The coupled MIMO law with B identified online on the loop of a plant stepped in Python (here the linear
    plant object itself, called back as any plant would be): the identifier and the law read from the built
    controller, B_hat and its inverse replaced every step.  Oracle: the per-step loop on a fresh build of the
    same scenario, logs bit for bit, the same stop."""
    scenario = THESIS / "3_3_6_roll_online_B.toml"
    cfg, path, setup = _built(scenario, ["run.t_final_s=2"])
    assert batched.unsupported_external(cfg, setup.plant, setup.controller) is None
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    cfg2, _, setup2 = _built(scenario, ["run.t_final_s=2"])
    ref = _per_step_built(cfg2, setup2)
    assert ref.status == "ok" and got.summary["status"] == "ok"
    _same_log(got.log, ref.log)
    assert np.ptp(ref.log["B_hat_pdot_radps2_by_dr_rad"].to_numpy()) > 1.0      # B_hat moved: it identified


# the coupled MIMO law with zero tuning (the fleet's roll step with the law over both channels): the excitation
# and the identification in the loop, the engagement in Python (MfsmcMimo.engage) at the pause, the law rebuilt
# and, with zero tuning's adaptation on, B identified online after it
MIMO_ZT_CASES = [
    ["plant.aircraft=thesis_lateral", "run.t_final_s=2"],
    ["plant.aircraft=thesis_lateral", "run.t_final_s=2", "controller.zero_tuning.adapt=false"],
    ["plant.aircraft=thesis_lateral", "run.t_final_s=2", "run.controller_every=2"],
    ["plant.aircraft=global5000", "run.t_final_s=2"],
    # the engagement fails (nothing distinguishable at 1e9 standard errors): a stop with no row k
    ["plant.aircraft=thesis_lateral", "controller.zero_tuning.sigma_factor=1e9"],
]


@pytest.mark.parametrize("overrides", MIMO_ZT_CASES, ids=lambda v: ",".join(v)[:60])
def test_mimo_zero_tuning_flies_compiled_as_the_per_step_loop(monkeypatch, overrides):
    """Oracle: the per-step loop on the same built scenario; every log column bit for bit, the summaries (the
    zero-tuning record included) as in the other cases."""
    from flightmfsmc import simulation
    from flightmfsmc.scenario import apply_overrides, read_scenario, resolve

    monkeypatch.setattr(simulation, "CHUNK_STEPS", 700)
    doc = read_scenario(ANY_ROLL)
    doc["controller"] = {"type": "mfsmc_mimo", "zero_tuning": {"enabled": True}}
    out = run_scenario(doc, overrides, source=ANY_ROLL)
    cfg = resolve(apply_overrides(doc, overrides, ANY_ROLL), ANY_ROLL)
    ref = per_step_built(cfg, scn.build(cfg, ANY_ROLL))
    _assert_same_as_per_step(out, ref)
    assert out.summary.get("zero_tuning") == ref.meta["oracle_summary"].get("zero_tuning")


def test_an_example_plant_with_one_constant_and_one_varying_gain_logs_the_varying_one_per_controller_step():
    """3.3.2 built in Python with b1 = 5 and b2(t) = sin(t) + 3 (a mix no [plant] table makes), flown compiled
    with the controller every 2 steps.  Oracles: the closed form of b2 at each controller step's time, held
    over the step between (bit for bit: the same sine), the constant b1, and the per-step loop's log."""
    from flightmfsmc.plants.examples import Example332, InputGain

    ov = ["run.t_final_s=0.5", "run.controller_every=2"]
    logs = []
    for engine in ("compiled", "python"):
        cfg, path, setup = _built(THESIS / "3_3_2.toml", ov)
        setup.plant = Example332(setup.plant.dt, [InputGain(value=5.0), InputGain(low=2.0, high=4.0)],
                                 setup.plant.x0)
        assert setup.plant.compiled_form().varying
        logs.append(batched.simulate_spec(batched.external_spec(cfg, setup, path)).log if engine == "compiled"
                    else _per_step_built(cfg, setup).log)
    _same_log(logs[0], logs[1])
    log = logs[0]
    b1 = log[[c for c in log.columns if c.startswith("u1_b_true")][0]].to_numpy()
    b2 = log[[c for c in log.columns if c.startswith("u2_b_true")][0]].to_numpy()
    k = log["k"].to_numpy()
    want = np.array([1.0 * math.sin((kk - kk % 2) * 0.001) + 3.0 for kk in k])
    assert np.array_equal(b2, want) and np.all(b1 == 5.0)


@pytest.mark.parametrize("every", [1, 2])
def test_a_varying_gain_under_input_faults_is_logged_as_the_closed_form_times_the_fault_factor(every):
    """3.3.1 with b(t) = 2 sin(t) + 3 (its [plant] table), an effectiveness factor 0.5 from t = 0.2 s, a second one
    of 0.6 from 0.3 s (they multiply) and the surface stuck from 0.4 s, flown compiled.  Oracle: the closed form
    of the logged ``b_true`` column, ``(2 sin(t_c) + 3) f(t)``, with t_c the time of the last controller step
    (the fault steps' own rows hold the previous value; the row after a fault step the new factor at the fault
    step's time, as the per-step loop logs it): f = 1, 0.5, 0.3 and 0 when stuck; bit for bit (the same sine,
    one product)."""
    ov = ["run.t_final_s=0.5", f"run.controller_every={every}",
          'faults=[{type="effectiveness", input="u_nd", t_s=0.2, factor=0.5}, {type="effectiveness", input="u_nd", '
          't_s=0.3, factor=0.6}, {type="stuck", input="u_nd", t_s=0.4}]']
    out = run_scenario(THESIS / "3_3_1_bvar.toml", ov)
    assert out.engine == "compiled"
    log = out.log
    b = log[[c for c in log.columns if "b_true" in c][0]].to_numpy()
    dt = 0.001

    def factor(kk):      # what the faults of the steps before row kk leave (a fault fires after its row)
        f = 1.0
        if kk > 200:
            f = f * 0.5
        if kk > 300:
            f = f * 0.6
        return 0.0 if kk > 400 else f

    want = []
    for kk in log["k"].to_numpy():
        kc = kk - kk % every                # the last controller step
        kf = max([k for k in (200, 300, 400) if kc <= k < kk] or [-1])     # a fault step after it, before kk
        t = (kf if kf >= 0 else kc) * dt
        want.append((2.0 * math.sin(t) + 3.0) * factor(kk))
    assert np.array_equal(b, np.array(want))
    assert b[-1] == 0.0 and b[250] == (2.0 * math.sin((250 - 250 % every) * dt) + 3.0) * 0.5


def test_a_subclass_of_an_example_plant_with_its_own_step_is_called_back():
    """A subclass that replaces ``step`` gets no compiled form: the loop calls its step (every plant step of a
    0.3 s run) instead of the compiled RK4, which would skip it."""
    from flightmfsmc.plants.examples import Example331

    calls = [0]

    class Counted(Example331):
        def step(self, d):
            calls[0] += 1
            return super().step(d)

    cfg, path, setup = _built(THESIS / "3_3_1_b1.toml", ["run.t_final_s=0.3"])
    p = setup.plant
    setup.plant = Counted(p.dt, p.gains, p.x0)
    setup.plant.gains_time_varying = False          # (as from_config marks a constant b)
    assert setup.plant.compiled_form() is None
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path))
    assert calls[0] == 300 and got.summary["status"] == "ok"


def test_a_dither_given_to_a_zero_tuning_controller_waits_for_the_engagement():
    """A controller built by hand with zero tuning and a dither (no scenario table makes the pair): the dither
    starts after the excitation, as MfsmcSiso.update adds it only to the laws' commands.  Oracle: the per-step
    loop on the same controller; logs bit for bit over several chunks."""
    from flightmfsmc.identification import Dither

    ov = ["plant.aircraft=thesis_lateral", "run.t_final_s=2"]
    runs = []
    for _ in range(2):
        cfg, path, setup = _built(ANY_ROLL, ov)
        assert setup.controller.zt is not None and setup.controller.dither is None
        setup.controller.dither = Dither(0.01, 7, 2)
        runs.append((cfg, path, setup))
    (cfg, path, setup), (cfg2, _, setup2) = runs
    got = batched.simulate_spec(batched.external_spec(cfg, setup, path), chunk_steps=70)
    ref = _per_step_built(cfg2, setup2)
    _same_log(got.log, ref.log)
    flag = got.log["zt_excitation_flag"].to_numpy()
    u = got.log["da_rad_cmd"].to_numpy()
    assert flag[0] == 1.0 and flag[-1] == 0.0 and np.any(u[flag == 0.0] != 0.0)
