"""Metrics on synthetic signals with known answers."""
import math

import numpy as np
import pytest

from flightmfsmc.metrics import chatter_index, lowpass_first_order, step_figures, total_variation

DT = 0.001


def test_total_variation_of_a_sine():
    t = np.arange(0, 2.0 + DT / 2, DT)
    # sin over two full periods at 1 Hz: TV = 4 per period * amplitude
    assert total_variation(3.0 * np.sin(2 * np.pi * t)) == pytest.approx(24.0, rel=1e-5)


def test_lowpass_never_increases_total_variation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        u = np.cumsum(rng.normal(size=2000)) + rng.normal(size=2000)
        assert total_variation(lowpass_first_order(u, DT)) <= total_variation(u) + 1e-9


def test_chatter_index_smooth_and_switching():
    t = np.arange(0, 10, DT)
    smooth = np.sin(0.5 * t)                     # 0.08 Hz, far below the 5 Hz cut-off
    assert chatter_index(smooth, DT) == pytest.approx(1.0, abs=0.01)
    switching = np.sign(np.sin(2 * np.pi * 100 * t))   # 100 Hz switching
    assert chatter_index(switching, DT) > 10
    assert chatter_index(np.ones(100), DT) == 1.0


def test_lowpass_is_the_first_order_step_response():
    u = np.ones(3000)
    u[0] = 0.0
    y = lowpass_first_order(u, DT, cutoff_hz=5.0)
    a = math.exp(-2 * math.pi * 5 * DT)
    k = np.arange(3000)
    np.testing.assert_allclose(y[1:], 1 - a ** k[1:], rtol=0, atol=1e-12)


def test_step_figures_of_a_second_order_response():
    zeta, wn = 0.5, 4.0
    t = np.arange(0, 10, DT)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    f = step_figures(t, 2.0 * y, 2.0)
    # closed-form overshoot 100 exp(-zeta pi / sqrt(1 - zeta^2)) = 16.30 %, sampled at 1 ms
    assert f["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), abs=0.01)
    # first-order: rise time 10-90 % = tau ln 9, settling (2 %) = tau ln 50
    tau = 0.3
    g = step_figures(t, 1 - np.exp(-t / tau), 1.0)
    assert g["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2 * DT)
    assert g["settling_time_s"] == pytest.approx(tau * math.log(50), abs=2 * DT)
    assert g["overshoot_pct"] == 0.0


def test_channel_metrics_on_a_synthetic_log_with_known_answers():
    import control
    import pandas as pd

    from flightmfsmc.metrics import channel_metrics
    from flightmfsmc.simulation import Channel

    t = np.arange(0, 4.0 + DT / 2, DT)
    ref = np.ones_like(t)
    err = np.where(t < 1.0, 0.5, 0.02 * np.sin(2 * np.pi * t))      # |e| <= 0.02 after 1 s
    y = ref + err
    y_step = 1 - np.exp(-t / 0.3)
    u = 3.0 * np.sin(2 * np.pi * 0.5 * t)
    inside = (t >= 2.0).astype(float)                                  # half the run inside the layer
    ok = np.where(t >= 3.0, 1.0, 0.0)                                  # condition met on the last quarter
    log = pd.DataFrame({"t_s": t, "p_radps": y, "p_radps_ref": ref, "da_rad_cmd": u,
                        "c_sliding_ok_flag": ok, "c_inside_layer_flag": inside, "c_phi_radps": 0.1 + 0 * t,
                        "c_b_true_radps2_per_rad": 2.0 + 0 * t})
    ch = Channel("c", None, "da_rad", "p_radps", "pdot_radps2")
    m = channel_metrics(log, ch, magnitude=2.0, transient_s=1.0, dt=DT)
    # closed forms: max |e| after 1 s is 0.02 (sine peak at t = 1.25 s) -> 1 % of 2
    assert m["max_error_pct"] == pytest.approx(1.0, rel=1e-9)
    rms = math.sqrt((0.25 * 1000 + np.sum(err[t >= 1.0] ** 2)) / t.size)
    assert m["rms_error"] == pytest.approx(rms, rel=1e-12)
    assert m["max_abs_u"] == pytest.approx(3.0, rel=1e-6)
    assert m["max_abs_u_rate"] == pytest.approx(3.0 * 2 * np.pi * 0.5, rel=1e-5)    # |du/dt| max = A w
    assert m["sliding_condition_pct"] == pytest.approx(100.0 * np.mean(ok), rel=1e-12)
    assert m["sliding_condition_inside_pct"] == pytest.approx(50.0, abs=0.1)      # t in [3, 4] of [2, 4]
    assert m["sliding_condition_outside_pct"] == 0.0
    # step figures agree with control.step_info on the same signal
    log["p_radps"] = y_step
    s = channel_metrics(log, ch, 1.0, 1.0, DT, step=(0.0, 1.0))
    info = control.step_info(y_step, t, yfinal=1.0, SettlingTimeThreshold=0.02)
    assert s["rise_time_s"] == pytest.approx(info["RiseTime"], abs=2 * DT)
    assert s["settling_time_s"] == pytest.approx(info["SettlingTime"], abs=2 * DT)


def test_an_error_whose_square_overflows_gives_an_infinite_rms_quietly():
    """A finite error beyond 1e154 squares to inf in float64: the rms error is then infinite (reported as
    None, as every non-finite metric), the other metrics still computed, and no RuntimeWarning reaches a
    user (oracle: IEEE arithmetic, (1e200)**2 = inf; the max error is the finite 1e200 itself)."""
    import warnings

    import pandas as pd

    from flightmfsmc.metrics import ChannelStats
    from flightmfsmc.simulation import Channel

    ch = Channel(name="a", reference=None, input="u", y="y", ydot="yd")
    n = 5
    log = pd.DataFrame({"t_s": np.arange(n) * 0.1, "y": [0.0, 1e200, 1.0, 1.0, 1.0], "y_ref": np.ones(n),
                        "u_cmd": np.zeros(n), "a_b_true_x": np.ones(n)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        acc = ChannelStats(ch, 1.0, 0.0, 0.1)
        acc.feed(log)
        m = acc.result()
    assert m["rms_error"] is None and m["max_abs_error"] == 1e200 and m["max_error_pct"] == 1e202


def test_summarize_after_a_run_reads_the_actuator_limits_at_t0_not_the_faulted_ones():
    """``summarize(result, setup)`` after a run with a rate-limit fault: the fault set leaves the actuator
    holding the fault's limit until its next reset, and the metrics must count limit activity from the
    healthy limit at ``t = 0``.  Oracle: :func:`flightmfsmc.metrics.limit_activity` on the logged positions
    with the configured limit and the fault's change (a count of samples; exact)."""
    from conftest import THESIS
    from flightmfsmc import scenario as scn
    from flightmfsmc.metrics import limit_activity, summarize
    from flightmfsmc.simulation import simulate

    ov = ["run.t_final_s=2", "actuator.rate_limit_ps=40.0", "actuator.position_limit=2.0",
          'faults=[{type="rate_limit", input="da_rad", t_s=1.0, rate_limit_ps=2.0}]']
    cfg, path = scn.load(THESIS / "3_3_4_roll.toml", ov)
    setup = scn.build(cfg, path)
    run = cfg["run"]
    res = simulate(setup.plant, setup.actuators, setup.controller, setup.channels, run["t_final_s"],
                   max_abs_output=run["max_abs_output"], max_abs_command=run["max_abs_command"])
    assert setup.actuators[0].rate_limit_ps == 2.0          # the premise: the actuator holds the fault's limit
    got = summarize(res, setup)["channels"]["p_radps"]
    t, d = res.log["t_s"].to_numpy(), res.log["da_rad"].to_numpy()
    dt = run["dt_s"]
    whole = limit_activity(t, d, dt, 40.0, 2.0, [(1.0, "rate_limit", 2.0)])
    after = limit_activity(t, d, dt, 40.0, 2.0, [(1.0, "rate_limit", 2.0)], t_from=run["transient_s"])
    wrong = limit_activity(t, d, dt, 2.0, 2.0, [(1.0, "rate_limit", 2.0)])
    swapped = limit_activity(t, d, dt, 2.0, 40.0, [(1.0, "rate_limit", 2.0)])
    # the case tells the healthy limits from the faulted one and from the two swapped
    assert whole[0] != wrong[0] and whole != swapped and whole[1] > 0
    assert (got["rate_limited_pct_whole_run"], got["rate_limited_pct"]) == (whole[0], after[0])
    assert (got["position_limited_pct_whole_run"], got["position_limited_pct"]) == (whole[1], after[1])


@pytest.mark.parametrize("f_hz", [2.0, 5.0, 20.0])
def test_chatter_index_of_a_sine_is_the_inverse_gain_of_the_5_hz_low_pass(f_hz):
    """For a steady sine the low-pass scales the amplitude by |H| (H(z) = (1 - a)/(1 - a z^-1), a = exp(-2 pi 5 Hz
    dt): the documented 5 Hz cut-off), so TV(u)/TV(lp(u)) = 1/|H(e^{j w dt})| (sqrt(2) near 5 Hz).  Oracle: that
    closed form; tolerance 1 % for the filter's start-up (0.03 s of 20 s) and the sampling of the peaks."""
    t = np.arange(0, 20.0, DT)
    a = math.exp(-2 * math.pi * 5.0 * DT)
    w = 2 * math.pi * f_hz * DT
    H = abs((1 - a) / (1 - a * complex(math.cos(w), -math.sin(w))))
    assert chatter_index(np.sin(2 * np.pi * f_hz * t), DT) == pytest.approx(1 / H, rel=0.01)


@pytest.mark.parametrize("filt,numerator", [("second_order", "printed"), ("second_order", "unity"),
                                            ("first_order", "unity"), ("none", "unity")])
def test_the_final_value_of_a_step_is_where_the_filter_settles(filt, numerator):
    """The step figures' final value (metrics.single_step) is the command filter's own steady state: the printed
    second-order numerator w_n (DC gain K / w_n) included.  Oracle: the filter run to rest on the step (60 s of a
    2 rad/s, zeta 0.8 filter: settled to rounding); tolerance 1e-9 relative."""
    from flightmfsmc.commands import FirstOrderFilter, NoFilter, SecondOrderFilter
    from flightmfsmc.metrics import single_step

    dt, n, amp, K, wn = 0.01, 6000, 0.5, 10.0, 2.0
    f = {"second_order": lambda: SecondOrderFilter(wn, 0.8, K, numerator, dt),
         "first_order": lambda: FirstOrderFilter(K, 0.3, dt), "none": lambda: NoFilter(dt)}[filt]()
    settled = f.run_array(np.full(n, amp), np.zeros(n))[-1, 0] if filt != "none" else amp
    t0, final = single_step([{"type": "step", "amplitude": amp, "t_start_s": 1.0}], filt,
                            K if filt != "none" else 1.0, numerator, wn)
    assert t0 == 1.0 and final == pytest.approx(settled, rel=1e-9)
