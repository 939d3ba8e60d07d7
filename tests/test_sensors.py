"""Sensors, acceleration sources, faults and turbulence: each against an oracle written here.

Oracles: the noise convention sigma = N sqrt(f_s/2) and the data-sheet numbers
(written out, not read from the code); shifted and held copies of a known
input; the derivative of a known sine; a pure integrator, on which the
synchronised position must equal the measured acceleration over the gain
exactly; the healthy run (a fault at step k must leave rows 0..k alone and
change row k+1); the MIL-F-8785C spectra integrated numerically and the
Dryden autocorrelation in closed form; JSBSim's determinism. Tolerances are
stated at each check (statistical ones at about 5 standard errors).
"""
import math

import numpy as np
import pytest

from conftest import SCENARIOS, THESIS
from flightmfsmc.errors import ScenarioError
from flightmfsmc.runner import run_scenario
from flightmfsmc.sensors import (TACTICAL_GYRO, Difference, FilteredDifference, LevantDifferentiator, LowPass,
                                 Sensor, Synchronizer)
from flightmfsmc.turbulence import DrydenGust, mil_f_8785c

ROB = SCENARIOS / "robustness"
THESIS_ROLL = ROB / "thesis_roll.toml"


# ---------------------------------------------------------------- the sensor chain
@pytest.mark.parametrize("dt,every", [(0.001, 1), (0.005, 1), (0.001, 4)])
def test_noise_std_matches_density_and_rate(dt, every):
    N = 7.56e-5                                     # rad/s/sqrt(Hz)
    s = Sensor("p_radps", dt, noise_density=N, every=every)
    s.reset(3)
    n = 100_000
    out = np.array([s(0.0) for _ in range(n * every)])[::every]
    fs = 1.0 / (every * dt)
    expected = N * math.sqrt(fs / 2.0)              # the stated convention, written out
    assert out.std() == pytest.approx(expected, rel=0.05)   # 5 % (the standard error is 0.22 %)
    assert abs(out.mean()) < 5 * expected / math.sqrt(n)


def _allan_deviation(x, fs, tau_s):
    """Non-overlapping Allan deviation of rate samples ``x`` at averaging time ``tau_s`` (IEEE Std 952)."""
    m = int(round(tau_s * fs))
    means = x[: len(x) // m * m].reshape(-1, m).mean(axis=1)
    return math.sqrt(0.5 * np.mean(np.diff(means) ** 2))


def test_default_gyro_noise_has_the_data_sheet_angle_random_walk():
    # oracle: the data sheet's ARW (0.26 deg/sqrt(h) = 0.26/60 deg/sqrt(s)) is the Allan deviation of the
    # rate at tau = 1 s; measure it on the default gyro's noise (no bias walk), 5 % (1000 clusters: 2.2 % s.e.)
    arw = 0.26 / 60 * math.pi / 180                  # rad/s at tau = 1 s
    fs = 1000.0
    s = Sensor("p_radps", 1 / fs, noise_density=TACTICAL_GYRO["noise_density_radps_per_rthz"])
    s.reset(5)
    x = np.array([s(0.0) for _ in range(1_000_000)])
    assert _allan_deviation(x, fs, 1.0) == pytest.approx(arw, rel=0.05)
    # ADIS16488A bias stability 5.1 deg/h over 100 s sets the bias walk
    assert TACTICAL_GYRO["bias_walk_radps_per_rts"] == pytest.approx(5.1 / 3600 * math.pi / 180 / 10, rel=1e-12)
    out = run_scenario(ROB / "thesis_roll_gyro_noise.toml", ["run.t_final_s=0.01"])
    gyro = out.setup.sensors.objects[0]
    assert gyro.name == "p_radps" and gyro.noise_density == TACTICAL_GYRO["noise_density_radps_per_rthz"]


def test_bias_random_walk_increments():
    K, dt = 2e-3, 0.002
    s = Sensor("r_radps", dt, bias_walk_density=K, bias=0.5)
    s.reset(1)
    out = np.array([s(0.0) for _ in range(100_001)])
    assert out[0] == 0.5                            # the bias at t = 0
    assert np.diff(out).std() == pytest.approx(K * math.sqrt(dt), rel=0.05)


def test_delay_is_exact_in_samples():
    v = np.sin(np.arange(200) * 0.1) + np.arange(200) * 0.01
    for m in (1, 3, 17):
        s = Sensor("p_radps", 0.001, delay_samples=m)
        s.reset(0)
        out = np.array([s(x) for x in v])
        np.testing.assert_array_equal(out[m:], v[:-m])
        np.testing.assert_array_equal(out[:m], np.full(m, v[0]))   # the line starts full of the first sample


def test_sample_and_hold_is_exact_and_delay_counts_samples():
    v = np.cos(np.arange(300) * 0.05) * 3.0
    s = Sensor("p_radps", 0.001, every=5)
    s.reset(0)
    out = np.array([s(x) for x in v])
    np.testing.assert_array_equal(out, v[(np.arange(300) // 5) * 5])
    s = Sensor("p_radps", 0.001, every=5, delay_samples=2)
    s.reset(0)
    out = np.array([s(x) for x in v])
    held = (np.arange(300) // 5) * 5 - 10                          # 2 samples of 5 steps
    np.testing.assert_array_equal(out[10:], v[held[10:]])


def test_quantization_rounds_half_up():
    s = Sensor("p_radps", 0.001, quantum=0.25)
    s.reset(0)
    assert [s(x) for x in (0.1, 0.125, 0.37, -0.125, -0.13, 1.0)] == [0.0, 0.25, 0.25, 0.0, -0.25, 1.0]


def test_identical_seeds_identical_noise_different_seeds_different():
    s = Sensor("p_radps", 0.001, noise_density=1e-3)
    runs = {}
    for seed in (7, 7, 8):
        s.reset(seed)
        runs.setdefault(seed, []).append([s(0.0) for _ in range(1000)])
    assert runs[7][0] == runs[7][1]
    assert runs[7][0] != runs[8][0]
    other = Sensor("r_radps", 0.001, noise_density=1e-3)
    other.reset(7)
    assert [other(0.0) for _ in range(1000)] != runs[7][0]        # another signal: another stream
    # through whole runs: run.seed alone decides the noise
    sets = ["run.t_final_s=0.2"]
    a = run_scenario(ROB / "thesis_roll_gyro_noise.toml", sets + ["run.seed=1"]).log
    b = run_scenario(ROB / "thesis_roll_gyro_noise.toml", sets + ["run.seed=1"]).log
    c = run_scenario(ROB / "thesis_roll_gyro_noise.toml", sets + ["run.seed=2"]).log
    assert a.equals(b)
    assert not np.array_equal(a["p_radps_meas"], c["p_radps_meas"])


def test_exact_noise_free_sensors_leave_the_run_bit_identical():
    """The instrumented loop with sensors that change nothing equals the plain loop."""
    sets = ["run.t_final_s=0.5"]
    plain = run_scenario(THESIS_ROLL, sets)
    assert getattr(plain.setup.plant, "instrumentation", None) is None
    inst = run_scenario(THESIS_ROLL, sets + ["sensors.beta_rad.noise_density=0.0",
                                             "sensors.p_radps.noise_density=0.0",
                                             "sensors.p_radps.bias_walk_density=0.0"])
    assert inst.setup.plant.instrumentation is not None
    for col in plain.log.columns:
        np.testing.assert_array_equal(inst.log[col].to_numpy(), plain.log[col].to_numpy(), err_msg=col)
    np.testing.assert_array_equal(inst.log["p_radps_meas"], plain.log["p_radps"])


# ---------------------------------------------------------------- acceleration sources
@pytest.mark.parametrize("A,w,Ts,Lfac", [(1.0, 2 * math.pi, 0.001, 1.0), (0.5, 5.0, 0.005, 3.0),
                                         (2.0, 1.0, 0.01, 1.5)])
def test_levant_converges_on_a_sine_within_its_stated_bound(A, w, Ts, Lfac):
    L = Lfac * A * w * w                    # |f''| <= A w^2
    lev = LevantDifferentiator(Ts, 1, L)
    t = np.arange(int(12.0 / Ts)) * Ts
    z = np.array([lev(A * math.sin(w * tt)) for tt in t])
    err = np.abs(z - A * w * np.cos(w * t))
    assert lev.bound == pytest.approx(3.0 * L * Ts)
    after = t >= 2.0                        # converged within 2 s in all three (measured: < 0.9 s)
    assert err[after].max() <= lev.bound
    assert err[0] == pytest.approx(A * w)  # it starts at z1 = 0, off the derivative A w


def test_difference_and_filtered_difference_on_a_ramp():
    Ts, slope = 0.002, 0.7
    d = Difference(Ts, 1)
    d.reset()
    f = FilteredDifference(Ts, 1, 1, 10.0, 0.7)
    f.reset()
    ramp = slope * Ts * np.arange(2000)
    dd = np.array([d(x) for x in ramp])
    ff = np.array([f(x) for x in ramp])
    assert dd[0] == 0.0 and np.allclose(dd[1:], slope, rtol=1e-9)
    a = math.exp(-2 * math.pi * 10.0 * Ts)  # first order: y[k] = a y[k-1] + (1 - a) x[k]
    y, ref = 0.0, []
    for x in dd:
        y = a * y + (1 - a) * x
        ref.append(y)
    np.testing.assert_allclose(ff, ref, rtol=1e-12, atol=1e-15)
    lp2 = LowPass(2, 10.0, 0.7071, Ts)      # unity DC gain
    assert [lp2(1.0) for _ in range(3000)][-1] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("every,delay,order", [(1, 0, 2), (3, 0, 1), (2, 2, 2), (4, 1, None)])
def test_synchronised_position_has_exactly_the_acceleration_lag(every, delay, order):
    """On a pure integrator p' = b d (input held over each step) the synchronised d times b is the measured pdot."""
    dt, b = 0.001, 36.49
    rng = np.random.default_rng(5)
    d = np.concatenate([np.zeros(5), np.cumsum(rng.normal(0, 0.01, 995))])
    p = np.concatenate([[0.0], np.cumsum(b * dt * d[1:])])   # p[k] = p[k-1] + dt b d[k]
    rate = Sensor("p_radps", dt, every=every, delay_samples=delay)
    rate.reset(0)
    if order is None:
        src, lp = Difference(dt, every), None
        src.reset()
    else:
        src = FilteredDifference(dt, every, order, 25.0, 0.7071)
        src.reset()
        lp = LowPass(order, 25.0, 0.7071, every * dt)
    sync = Synchronizer("da_rad", dt, every, delay, lp)
    pdot = np.array([src(rate(x)) for x in p])
    ds = np.array([sync(x) for x in d])
    np.testing.assert_allclose(pdot[20:], b * ds[20:], rtol=0, atol=1e-9)


def test_sources_in_a_run_and_their_errors():
    sets = ["run.t_final_s=0.3"]
    for src in ("difference", "filtered", "exact"):
        out = run_scenario(ROB / "thesis_roll_gyro_noise.toml",
                           sets + [f'sensors.pdot_radps2={{source="{src}"}}', f'sensors.rdot_radps2={{source="{src}"}}'])
        assert out.summary["status"] == "ok"
        assert "pdot_radps2_meas" in out.log
    bad = [('sensors.pdot_radps2={source="levant"}', "lipschitz"),
           ('sensors.pdot_radps2={source="jsbsim"}', "JSBSim plant"),
           ('sensors.pdot_radps2={source="difference", noise_density=1.0}', "noise_density"),
           ('sensors.p_radps={source="difference"}', "rate derivative"),
           ('sensors.p_radps={rate_hz=300.0}', "divides the plant rate"),
           ('sensors.pdot_radps2={source="levant", lipschitz=1.0, synchronize=true}', "synchronize"),
           ('sensors.q_radps={}', "measured signal")]
    for ovr, what in bad:
        with pytest.raises(ScenarioError, match=what):
            run_scenario(THESIS_ROLL, sets + [ovr])


# ---------------------------------------------------------------- faults
FAULTS = {
    "effectiveness": '{type="effectiveness", input="da_rad", t_s=0.05, factor=0.5}',
    "reversed": '{type="reversed", input="da_rad", t_s=0.05}',
    "floating": '{type="floating", input="da_rad", t_s=0.05}',
    "stuck": '{type="stuck", input="da_rad", t_s=0.05, value=0.01}',
    "stuck_here": '{type="stuck", input="da_rad", t_s=0.05}',
    "delay": '{type="delay", input="da_rad", t_s=0.05, samples=3}',
    "rate_limit": '{type="rate_limit", input="da_rad", t_s=0.05, rate_limit_ps=0.01}',
    "position_limit": '{type="position_limit", input="da_rad", t_s=0.05, position_limit=1e-6}',
    "B_step": '{type="B_step", t_s=0.05, state="p_radps", input="da_rad", factor=0.5}',
    "A_step": '{type="A_step", t_s=0.05, state="p_radps", of="p_radps", value=-1.0}',
}


@pytest.mark.parametrize("kind", sorted(FAULTS))
def test_a_fault_at_t_changes_the_plant_exactly_at_that_step(kind):
    sets = ["run.t_final_s=0.1"]
    healthy = run_scenario(THESIS_ROLL, sets).log
    faulty = run_scenario(THESIS_ROLL, sets + [f"faults=[{FAULTS[kind]}]"]).log
    k = 50                                  # round(0.05 s / 1 ms)
    outs = ["beta_rad", "p_radps", "r_radps", "phi_rad", "pdot_radps2", "rdot_radps2"]
    np.testing.assert_array_equal(faulty[outs].iloc[: k + 1].to_numpy(), healthy[outs].iloc[: k + 1].to_numpy())
    assert faulty["pdot_radps2"].iloc[k + 1] != healthy["pdot_radps2"].iloc[k + 1]
    assert faulty["p_radps"].iloc[k + 1] != healthy["p_radps"].iloc[k + 1]
    if kind == "effectiveness":
        plant_in = faulty["da_rad_plant"].to_numpy()
        assert plant_in[k + 1] == 0.5 * faulty["da_rad"].iloc[k + 1]
        np.testing.assert_array_equal(plant_in[: k + 1], faulty["da_rad"].to_numpy()[: k + 1])
    if kind == "stuck_here":                 # held where it was at t_s (the position over the step before)
        assert np.all(faulty["da_rad_plant"].to_numpy()[k + 1:] == faulty["da_rad"].iloc[k])
    if kind == "B_step":                     # the logged true gain follows from the step on
        col = [c for c in faulty if c.startswith("aileron_b_true_")][0]
        assert faulty[col].iloc[k] == 36.4909 and faulty[col].iloc[k + 1] == pytest.approx(0.5 * 36.4909)


@pytest.mark.parametrize("engine", ["auto", "python"])
def test_delay_lines_and_a_stuck_surface_against_the_positions_they_are_made_of(engine):
    """The plant's input under transport delays and a stuck surface, against closed forms in the logged
    (sensed) positions ``d``: a delay of 7 steps from step k1 = 500 holds ``d[k1]`` and then passes
    ``d[j - 7]``; two more delays (5 and 2 steps) at k2 = 1000 repeat the newest value ``d[k2]`` for 7
    steps, then pass ``d[j - 14]``; a rudder stuck at -0.0 from step 200 gives the plant and the position
    sensor -0.0 (its sign kept).  Exact equality: the plant's input is a copy of a position."""
    faults = ('faults=[{type="delay", input="da_rad", t_s=0.5, samples=7}, {type="delay", input="da_rad", '
              't_s=1.0, samples=5}, {type="delay", input="da_rad", t_s=1.0, samples=2}, {type="stuck", '
              'input="dr_rad", t_s=0.2, value=-0.0}]')
    out = run_scenario(THESIS_ROLL, ["run.t_final_s=1.5", f'run.engine="{engine}"', faults])
    assert out.engine == {"auto": "compiled"}.get(engine, engine)
    d, dp = out.log["da_rad"].to_numpy(), out.log["da_rad_plant"].to_numpy()
    k1, k2 = 500, 1000
    j = np.arange(len(d))
    idx = np.where(j <= k1, j, np.where(j <= k2 + 7, np.maximum(j - 7, k1), np.maximum(j - 14, k2)))
    np.testing.assert_array_equal(dp, d[idx])
    assert np.ptp(d[k1:]) > 0              # the aileron moves: the delays are seen
    r, rp = out.log["dr_rad"].to_numpy(), out.log["dr_rad_plant"].to_numpy()
    np.testing.assert_array_equal(rp[:201], r[:201])
    assert np.all(rp[201:] == 0.0) and np.all(np.signbit(rp[201:])) and np.all(np.signbit(r[201:]))
    assert not np.all(r[:201] == 0.0)


def test_faults_reset_between_runs_and_are_validated():
    from flightmfsmc.scenario import build, load
    from flightmfsmc.simulation import simulate

    cfg, path = load(THESIS_ROLL, ["run.t_final_s=0.1", f"faults=[{FAULTS['B_step']}, {FAULTS['rate_limit']}]"])
    s = build(cfg, path)
    a = simulate(s.plant, s.actuators, s.controller, s.channels, 0.1)
    assert s.plant.B[1, 0] == pytest.approx(0.5 * 36.4909) and s.actuators[0].rate_limit_ps == 0.01
    b = simulate(s.plant, s.actuators, s.controller, s.channels, 0.1)
    assert a.log.equals(b.log)               # the matrices and limits were restored by the reset
    for ovr, what in [('faults=[{type="stuck", input="dx_rad"}]', "plant input"),
                      ('faults=[{type="B_step", state="p_radps", input="da_rad"}]', "exactly one of value, factor"),
                      ('faults=[{type="A_step", state="p_radps", of="q_radps", value=1.0}]', "state of the plant"),
                      ('faults=[{type="melted", input="da_rad"}]', "faults\\[0\\].type")]:
        with pytest.raises(ScenarioError, match=what):
            run_scenario(THESIS_ROLL, ["run.t_final_s=0.1", ovr])


# ---------------------------------------------------------------- turbulence
def test_mil_f_8785c_intensities():
    ft, kt = 0.3048, 1852 / 3600
    m = mil_f_8785c("moderate", 30000 * ft)          # figure 7, 1e-3 curve: (6.6 + 5.0)/2 ft/s at 30000 ft
    assert m["sigma_v_mps"] == pytest.approx(5.8 * ft, rel=1e-9)
    assert m["L_v_m"] == pytest.approx(1750 * ft) and m["L_w_m"] == pytest.approx(875 * ft)
    lo = mil_f_8785c("light", 500 * ft)              # below 1000 ft: sigma_w = 0.1 W20, W20 = 15 kt
    sw = 0.1 * 15 * kt
    assert lo["sigma_w_mps"] == pytest.approx(sw, rel=1e-9)
    assert lo["sigma_v_mps"] == pytest.approx(sw / (0.177 + 0.000823 * 500) ** 0.4, rel=1e-9)
    assert lo["L_v_m"] == pytest.approx(500 * ft / (0.177 + 0.000823 * 500) ** 1.2, rel=1e-9)
    assert mil_f_8785c("severe", 30000 * ft)["sigma_v_mps"] == pytest.approx(18.0 * ft, rel=1e-9)


def test_dryden_variance_and_correlation_match_the_mil_spectra():
    from scipy.integrate import quad

    V, sv, Lv, sw, Lw, b, dt = 100.0, 2.0, 50.0, 1.5, 40.0, 20.0, 0.05
    g = DrydenGust(dt, V, sv, Lv, sw, Lw, b)
    g.reset(11)
    n = 400_000                                      # 20000 s: 40000 lateral correlation times
    x = np.array([g.next() for _ in range(n)])
    vg, pg = x[:, 0], x[:, 1]
    # oracle 1: the MIL-F-8785C spectra (one-sided, spatial frequency) integrated numerically
    var_v = quad(lambda W: sv ** 2 * Lv / math.pi * (1 + 3 * (Lv * W) ** 2) / (1 + (Lv * W) ** 2) ** 2, 0, np.inf)[0]
    var_p = quad(lambda W: sw ** 2 / Lw * 0.8 * (math.pi * Lw / (4 * b)) ** (1 / 3) / (1 + (4 * b * W / math.pi) ** 2),
                 0, np.inf)[0]
    # statistical error of a variance over N_eff ~ 2e4 independent stretches: ~1 %; tolerance 5 %
    assert vg.var() == pytest.approx(var_v, rel=0.05)
    assert pg.var() == pytest.approx(var_p, rel=0.05)
    assert g.sigma_p_radps ** 2 == pytest.approx(var_p, rel=1e-9)
    # oracle 2: the Dryden lateral autocorrelation R(xi) = sigma^2 exp(-xi/L) (1 - xi/(2 L)) at xi = L
    lag = int(round(Lv / V / dt))
    r = np.mean(vg[:-lag] * vg[lag:])
    assert r == pytest.approx(sv ** 2 * math.exp(-1) * 0.5, abs=0.03 * sv ** 2)


def test_linear_turbulence_enters_through_beta_and_p():
    out = run_scenario(ROB / "thesis_roll_turbulence_moderate.toml", ["run.t_final_s=0.2"])
    plant = out.setup.plant
    aug, A = plant.aug, plant.A
    V = 192.0
    # a lateral gust equal to the aircraft's own sideslip times V leaves no aerodynamic sideslip:
    # pdot and rdot lose their beta terms; a roll gust equal to p cancels the roll damping in pdot
    vg, p0 = 1.3, 0.05
    y = aug._out_fn([vg / V, 0.0, 0.0, 0.0], [0.0, 0.0, vg, 0.0])
    assert y[4] == pytest.approx(0.0, abs=1e-15) and y[5] == pytest.approx(0.0, abs=1e-15)
    y = aug._out_fn([0.0, p0, 0.0, 0.0], [0.0, 0.0, 0.0, p0])
    assert y[4] == pytest.approx(0.0, abs=1e-15) and y[5] == pytest.approx(A[2, 1] * p0, rel=1e-12)
    assert out.log["vgust_mps"].std() > 0 and out.log["pgust_radps"].std() > 0
    with pytest.raises(ScenarioError, match="airspeed_mps"):
        run_scenario(THESIS_ROLL, ["run.t_final_s=0.1", 'turbulence.severity="light"', "turbulence.altitude_m=100.0"])
    with pytest.raises(ScenarioError, match="turbulence"):
        run_scenario(THESIS / "3_3_3.toml", ["run.t_final_s=0.1", 'turbulence.severity="light"'])


def test_the_gust_columns_follow_a_matrix_fault():
    """After an A_step-like change of the model (the roll equation's sideslip term and roll damping), the two
    invariants above hold on the new model: a lateral gust of V times the sideslip cancels the sideslip
    terms, a roll gust equal to p the roll damping (what both loops fly after such a fault)."""
    out = run_scenario(ROB / "thesis_roll_turbulence_moderate.toml", ["run.t_final_s=0.2"])
    plant = out.setup.plant
    A = np.array(plant.A, dtype=float)
    A[1, 0] *= 1.5          # pdot by beta
    A[1, 1] *= 0.5          # pdot by p
    plant.set_matrices(A=A)
    aug, V = plant.aug, 192.0
    vg, p0 = 1.3, 0.05
    y = aug._out_fn([vg / V, 0.0, 0.0, 0.0], [0.0, 0.0, vg, 0.0])
    assert y[4] == pytest.approx(0.0, abs=1e-15) and y[5] == pytest.approx(0.0, abs=1e-15)
    y = aug._out_fn([0.0, p0, 0.0, 0.0], [0.0, 0.0, 0.0, p0])
    assert y[4] == pytest.approx(0.0, abs=1e-15) and y[5] == pytest.approx(A[2, 1] * p0, rel=1e-12)
    assert np.array_equal(plant.A, A)


def test_jsbsim_turbulence_changes_the_trajectory_and_is_seeded():
    f = ROB / "global5000_roll_turbulence_moderate.toml"
    sets = ["run.t_final_s=1.5"]
    a = run_scenario(f, sets + ["run.seed=1"]).log
    b = run_scenario(f, sets + ["run.seed=1"]).log
    c = run_scenario(f, sets + ["run.seed=2"]).log
    calm = run_scenario(ROB / "global5000_roll.toml", sets).log
    assert a.equals(b)                                   # same seed, same trajectory (bit for bit)
    assert not np.array_equal(a["p_radps"], c["p_radps"])
    assert not np.array_equal(a["p_radps"].to_numpy(), calm["p_radps"].to_numpy())
    assert a["pgust_radps"].std() > 1e-3 and np.all(calm["p_radps"].abs() < 1.0)
    with pytest.raises(ScenarioError, match="JSBSim takes airspeed"):
        run_scenario(f, sets + ["turbulence.airspeed_mps=200.0"])
    with pytest.raises(ScenarioError, match="linear plant"):
        run_scenario(ROB / "global5000_roll.toml",
                     sets + ['faults=[{type="B_step", state="p_radps", input="da_nd", factor=0.5}]'])


# ---------------------------------------------------------------- metrics and the study's files
def test_rms_u_rate_and_within_limits():
    import pandas as pd

    from flightmfsmc.metrics import channel_metrics, limit_activity
    from flightmfsmc.simulation import Channel

    dt, n = 0.01, 1001
    t = np.arange(n) * dt
    u = 0.3 * np.sin(2.0 * t)
    d = u.copy()                           # |u'| <= 0.6 /s, below the rate limit 1 /s but for one step:
    d[600:] += 1.0 * dt - (u[600] - u[599])  # exactly at the limit
    log = pd.DataFrame({"t_s": t, "p_radps": 0 * t, "p_radps_ref": 0 * t, "da_rad_cmd": u, "da_rad": d,
                        "aileron_b_true_radps2_per_rad": 1.0 + 0 * t})
    ch = Channel("aileron", None, "da_rad", "p_radps", "pdot_radps2")
    m = channel_metrics(log, ch, 1.0, 1.0, dt, limits={"rate_limit_ps": 1.0, "position_limit": math.inf})
    rate = np.diff(u) / dt
    assert m["rms_u_rate"] == pytest.approx(np.sqrt(np.mean(rate[t[1:] >= 1.0] ** 2)), rel=1e-12)
    mean_cos2 = (4.5 + (math.sin(40.0) - math.sin(4.0)) / 8.0) / 9.0          # of cos^2(2t) over [1, 10] s
    assert m["rms_u_rate"] == pytest.approx(0.6 * math.sqrt(mean_cos2), rel=0.01)  # |u'| = 0.6 |cos 2t|
    assert m["within_limits"] is False and m["rate_limited_pct"] == pytest.approx(100 / (t[1:] >= 1.0).sum())
    assert m["position_limited_pct"] is None
    m = channel_metrics(log, ch, 1.0, 6.5, dt, limits={"rate_limit_ps": 1.0, "position_limit": 1.0})
    assert m["within_limits"] is True and m["within_limits_whole_run"] is False
    # a position limit lowered by a fault at 2 s: |d| = 0.3 reaches 0.25 only after it
    r, p = limit_activity(t, d, dt, math.inf, 1.0, [(2.0, "position_limit", 0.25)])
    assert r is None and p > 0
    assert limit_activity(t, d, dt, math.inf, 1.0, [(2.0, "position_limit", 0.25)], t_from=0)[1] == \
        pytest.approx(100 * np.mean((np.abs(d) >= 0.25 * (1 - 1e-9)) & (np.arange(n) > 200)), rel=1e-12)


@pytest.mark.filterwarnings("ignore:Tight layout not applied")   # 30 variants in one overlay legend
def test_robustness_comparisons_run(tmp_path):
    from flightmfsmc.robustness import default_files, markdown, run_study, wide_markdown

    rows = run_study(default_files(), tmp_path, ["run.t_final_s=0.1", "run.transient_s=0.05"],
                     progress=lambda s: None)
    assert {r["file"] for r in rows} == {"thesis_roll.toml", "global5000_roll.toml"}
    assert {r["controller"] for r in rows} == {"MFSMC", "INDI", "LQR"}
    assert all(r["status"] == "ok" for r in rows), [(r["controller"], r["condition"], r["reason"]) for r in rows]
    assert len(rows) == 27 + 30
    assert "| moderate turbulence | LQR |" in markdown(rows)
    assert wide_markdown(rows).count("| moderate turbulence |") == 2
