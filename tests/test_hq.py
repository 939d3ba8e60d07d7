"""Handling-quality scoring (flightmfsmc.hq) against independent oracles.

Oracles: the tables of MIL-F-8785C re-typed here (not
imported from the module), exact frequency responses of known transfer
functions, scipy.signal.lsim and scipy.signal.chirp for the time histories,
python-control's damp and frequency_response for the linear model, and a
closed-form ramp for the time to bank.
"""
import csv
import math

import control
import numpy as np
import pytest
from scipy import signal

from flightmfsmc import hq
from flightmfsmc.commands import SIGNAL_TYPES, Chirp, SignalSum
from flightmfsmc.plants.linear import load_linear_model

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "aircraft"
THESIS = ROOT / "scenarios" / "thesis"

W = np.geomspace(0.1, 10.0, 30)


def _worse_max(x):
    """The next float above a maximum: just fails it."""
    return float(np.nextafter(x, math.inf))


def _worse_min(x):
    """The next float below a minimum: just fails it."""
    return float(np.nextafter(x, -math.inf))


# ------------------------------------------------------------------------------- chirp signal
def test_chirp_is_scipys_logarithmic_chirp_and_its_derivatives():
    c = Chirp(amplitude=2.0, w_start_radps=0.1, w_end_radps=10.0, duration_s=50.0, t_start_s=1.0)
    assert SIGNAL_TYPES["chirp"] is Chirp
    t = np.linspace(1.0, 50.999, 200001)
    # scipy's logarithmic chirp is a cosine of the same phase: phi = -90 deg makes it the sine
    ref = 2.0 * signal.chirp(t - 1.0, 0.1 / (2 * math.pi), 50.0, 10.0 / (2 * math.pi), method="logarithmic",
                             phi=-90.0)
    np.testing.assert_allclose(c.value(t), ref, rtol=0, atol=1e-9)
    # derivatives against central differences (error h^2/6 |f'''| <= 1e-6 h^2 A w^3 scale, h = 1e-5 s)
    h = 1e-5
    tt = np.linspace(1.5, 50.5, 2001)
    np.testing.assert_allclose(c.d1(tt), (c.value(tt + h) - c.value(tt - h)) / (2 * h), rtol=0, atol=1e-6)
    np.testing.assert_allclose(c.d2(tt), (c.d1(tt + h) - c.d1(tt - h)) / (2 * h), rtol=0, atol=1e-5)
    # zero outside [t_start, t_start + duration), value_before is the left limit
    assert c.value(0.999) == 0.0 and c.value(51.0) == 0.0 and c.d1(51.0) == 0.0
    assert c.value_before(1.0) == 0.0
    assert c.value_before(30.0) == pytest.approx(float(c.value(30.0)), abs=1e-15)
    assert SignalSum([c]).value(30.0) == pytest.approx(float(c.value(30.0)), abs=0)
    # equal frequencies: a sine
    s = Chirp(1.0, 2.0, 2.0, 5.0)
    np.testing.assert_allclose(s.value(tt / 20), np.sin(2.0 * tt / 20), rtol=0, atol=1e-15)
    for bad in ({"w_start_radps": 0.0}, {"w_end_radps": -1.0}, {"duration_s": 0.0}):
        args = dict(amplitude=1.0, w_start_radps=0.1, w_end_radps=10.0, duration_s=10.0) | bad
        with pytest.raises(ValueError, match=next(iter(bad))):
            Chirp(**args)


# ------------------------------------------------------------------------------- LOES fits
def _first(K, T, tau, w=W):
    return K * np.exp(-1j * w * tau) / (1j * w + 1.0 / T)


def _second(K, zeta, wn, tau, w=W):
    s = 1j * w
    return K * wn ** 2 * np.exp(-s * tau) / (s * s + 2 * zeta * wn * s + wn ** 2)


@pytest.mark.parametrize("K, T, tau", [(6.0, 0.45, 0.08), (1.0 / 0.3, 0.3, 0.0), (20.0, 2.5, 0.18)])
def test_roll_loes_recovers_first_order_with_delay_from_exact_samples(K, T, tau):
    fit = hq.fit_roll_loes(W, _first(K, T, tau))
    # exact data: recovered to 1e-6 relative (the issue asks for 2 %), the cost is ~0
    assert fit["K"] == pytest.approx(K, rel=1e-6)
    assert fit["T_R_s"] == pytest.approx(T, rel=1e-6)
    assert fit["tau_s"] == pytest.approx(tau, abs=1e-7)
    assert fit["cost"] < 1e-9 and fit["n"] == 30
    np.testing.assert_allclose(fit["H_fit"], fit["H"], rtol=1e-6)


@pytest.mark.parametrize("K, zeta, wn, tau", [(1.3, 0.35, 2.2, 0.06), (1.0, 0.8, 2.0, 0.0), (0.7, 1.5, 5.0, 0.12),
                                              (2.0, 0.1, 0.8, 0.03)])
def test_second_order_loes_recovers_known_system_from_exact_samples(K, zeta, wn, tau):
    fit = hq.fit_second_order_loes(W, _second(K, zeta, wn, tau))
    assert fit["K"] == pytest.approx(K, rel=1e-6)
    assert fit["zeta"] == pytest.approx(zeta, rel=1e-6)
    assert fit["wn_radps"] == pytest.approx(wn, rel=1e-6)
    assert fit["tau_s"] == pytest.approx(tau, abs=1e-7)
    assert fit["cost"] < 1e-9


def test_loes_cost_is_the_specs_20_J_over_n():
    # a fixed 1 dB gain error and 10 deg phase error at every frequency cannot be fitted away
    # by a model of the same form when added only at half the frequencies: check the formula itself
    H = _first(6.0, 0.45, 0.08)
    fit = hq.fit_roll_loes(W, H * 10 ** (1 / 20) * np.exp(1j * np.radians(10.0)) ** (np.arange(30) % 2))
    J = np.sum(fit["gain_error_db"] ** 2) + 0.0175 * np.sum(fit["phase_error_deg"] ** 2)
    assert fit["J"] == pytest.approx(J, rel=1e-12)
    assert fit["cost"] == pytest.approx(20 * J / 30, rel=1e-12)
    gain = 20 * np.log10(np.abs(fit["H_fit"])) - 20 * np.log10(np.abs(fit["H"]))
    np.testing.assert_allclose(fit["gain_error_db"], gain, atol=1e-9)


def test_loes_of_a_reversed_channel_has_negative_gain():
    fit = hq.fit_roll_loes(W, -_first(6.0, 0.45, 0.08))
    assert fit["K"] == pytest.approx(-6.0, rel=1e-6) and fit["T_R_s"] == pytest.approx(0.45, rel=1e-6)


def test_loes_band_selects_the_specs_frequencies():
    w = np.geomspace(0.01, 100.0, 81)
    fit = hq.fit_roll_loes(w, _first(6.0, 0.45, 0.08, w))
    assert fit["w_radps"].min() >= 0.1 * (1 - 1e-12) and fit["w_radps"].max() <= 10.0 * (1 + 1e-12)
    assert fit["n"] == 41


def _sweep_history(num, den, tau, dt=0.005, T=100.0, lead=1.0, tail=15.0):
    """A log sweep (scipy.signal.chirp) through num/den (scipy.signal.lsim) delayed by a whole number of samples."""
    t = np.arange(0.0, lead + T + tail + dt / 2, dt)
    f0, f1 = 0.08 / (2 * math.pi), 12.5 / (2 * math.pi)
    u = np.where((t >= lead) & (t < lead + T),
                 signal.chirp(t - lead, f0, T, f1, method="logarithmic", phi=-90.0), 0.0)
    m = int(round(tau / dt))
    assert abs(m * dt - tau) < 1e-12
    ud = np.concatenate([np.zeros(m), u[:u.size - m]])
    _, y, _ = signal.lsim((num, den), ud, t)
    return t, u, y


def test_loes_from_simulated_sweep_time_histories():
    # first order: 6 e^(-0.08 s)/(s + 1/0.45); second order: 1.3 wn^2 e^(-0.06 s)/(s^2 + 2 0.35 wn s + wn^2)
    t, u, y = _sweep_history([6.0], [1.0, 1 / 0.45], 0.08)
    H = hq.frequency_response_from_log(t, u, y, W)
    # the estimate: measured 2.1e-4 relative error (lsim's linear input interpolation, 200 Hz sampling)
    np.testing.assert_allclose(H, _first(6.0, 0.45, 0.08), rtol=1e-3)
    fit = hq.fit_roll_loes(W, H)
    # stated tolerance 0.5 % (measured 1e-4 relative on K and T_R, 5e-6 s on tau)
    assert fit["K"] == pytest.approx(6.0, rel=5e-3)
    assert fit["T_R_s"] == pytest.approx(0.45, rel=5e-3)
    assert fit["tau_s"] == pytest.approx(0.08, rel=5e-3)
    assert fit["cost"] < 1e-3
    wn = 2.2
    t, u, y = _sweep_history([1.3 * wn ** 2], [1.0, 2 * 0.35 * wn, wn ** 2], 0.06)
    fit = hq.fit_second_order_loes(W, hq.frequency_response_from_log(t, u, y, W))
    assert fit["K"] == pytest.approx(1.3, rel=5e-3)
    assert fit["zeta"] == pytest.approx(0.35, rel=5e-3)
    assert fit["wn_radps"] == pytest.approx(wn, rel=5e-3)
    assert fit["tau_s"] == pytest.approx(0.06, rel=5e-3)


def test_frequency_response_from_ss_matches_python_control():
    m = load_linear_model(AIRCRAFT / "thesis_lateral.toml")
    sys = control.ss(m["A"], m["B"], m["C"], m["D"])
    ref = control.frequency_response(sys, W)
    H = hq.frequency_response_from_ss(m["A"], m["B"], m["C"], m["D"], W)
    np.testing.assert_allclose(H, ref.frdata if hasattr(ref, "frdata") else ref.fresp, rtol=1e-12, atol=1e-12)
    p_da = hq.frequency_response_from_ss(m["A"], m["B"], m["C"], m["D"], W, input=0, output=1)
    np.testing.assert_allclose(p_da, H[1, 0], rtol=0, atol=0)


def test_frequency_response_from_log_rejects_bad_records():
    with pytest.raises(ValueError, match="same length"):
        hq.frequency_response_from_log([0, 1, 2], [0, 1], [0, 1, 2], W)
    with pytest.raises(ValueError, match="finite"):
        hq.frequency_response_from_log([0, 1, 2], [0, math.nan, 1], [0, 1, 2], W)
    with pytest.raises(ValueError, match="detrend"):
        hq.frequency_response_from_log([0, 1, 2], [0, 1, 0], [0, 1, 2], W, detrend="mean")


# ------------------------------------------------------------------------------- Level tables (the spec, re-typed)
ROLL_TAU = [  # category, classes, Level 1/2/3 maximum tau_R (s)
    ("A", ("I", "IV"), (1.0, 1.4, 10.0)), ("A", ("II", "II-C", "II-L", "III"), (1.4, 3.0, 10.0)),
    ("B", ("I", "II", "II-C", "II-L", "III", "IV"), (1.4, 3.0, 10.0)),
    ("C", ("I", "II-C", "IV"), (1.0, 1.4, 10.0)), ("C", ("II", "II-L", "III"), (1.4, 3.0, 10.0)),
]


@pytest.mark.parametrize("category, classes, limits", ROLL_TAU)
def test_roll_mode_level_at_each_boundary(category, classes, limits):
    for cls in classes:
        for level, lim in enumerate(limits, start=1):
            assert hq.roll_mode_level(lim, cls, category) == level
            assert hq.roll_mode_level(_worse_max(lim), cls, category) == level + 1
        assert hq.roll_mode_level(0.0, cls, category) == 1
        assert hq.roll_mode_level(-0.5, cls, category) == 4  # unstable roll mode
        assert hq.roll_mode_level(math.inf, cls, category) == 4


DUTCH_ROLL_L1 = [  # category, classes, (zeta, zeta wn, wn) minimums at Level 1
    ("A", ("I", "IV"), (0.19, 0.35, 1.0)), ("A", ("II", "II-C", "II-L", "III"), (0.19, 0.35, 0.4)),
    ("B", ("I", "II", "II-C", "II-L", "III", "IV"), (0.08, 0.15, 0.4)),
    ("C", ("I", "II-C", "IV"), (0.08, 0.15, 1.0)), ("C", ("II", "II-L", "III"), (0.08, 0.10, 0.4)),
]
DUTCH_ROLL_L23 = [(0.02, 0.05, 0.4), (0.0, 0.0, 0.4)]  # Levels 2, 3 ("-" zeta wn read as 0)


@pytest.mark.parametrize("category, classes, l1", DUTCH_ROLL_L1)
def test_dutch_roll_level_at_each_boundary(category, classes, l1):
    rows = [l1] + DUTCH_ROLL_L23
    for cls in classes:
        for level, (zmin, zwmin, wmin) in enumerate(rows, start=1):
            # zeta boundary, with w_n = 5 rad/s so that zeta w_n and w_n meet this Level
            assert hq.dutch_roll_level(zmin, 5.0, cls, category) == level
            assert hq.dutch_roll_level(_worse_min(zmin), 5.0, cls, category) == level + 1
            # w_n boundary, with zeta = 0.9 (zeta w_n >= 0.36 meets every zeta and zeta w_n minimum): the
            # Level is the best one whose w_n minimum is met (rows share w_n minimums, e.g. 0.4 at Levels 1-3)
            for wn in (wmin, _worse_min(wmin)):
                expected = next((i for i, r in enumerate(rows, 1) if wn >= r[2]), 4)
                assert hq.dutch_roll_level(0.9, wn, cls, category) == expected
            assert hq.dutch_roll_level(0.9, wmin, cls, category) <= level
            assert hq.dutch_roll_level(0.9, _worse_min(wmin), cls, category) > level
            # zeta w_n boundary: zeta a power of two meeting this Level's zeta minimum, w_n = zwmin / zeta
            # above this Level's w_n minimum, so that the product is exactly zwmin (power-of-two scaling is
            # exact) and only the zeta w_n minimum fails just below
            if zwmin > 0:
                zeta = next(z for z in (0.5, 0.25, 0.125, 0.0625, 0.03125) if z >= zmin and zwmin / z > wmin)
                wn = zwmin / zeta
                assert zeta * wn == zwmin
                assert hq.dutch_roll_level(zeta, wn, cls, category) == level
                assert hq.dutch_roll_level(zeta, _worse_min(wn), cls, category) == level + 1
        assert hq.dutch_roll_level(-1e-12, 5.0, cls, category) == 4  # unstable Dutch roll


def test_dutch_roll_raise_when_wn2_phi_beta_above_20():
    # w_n = 1 rad/s: w_n^2 |phi/beta| = 20 exactly at |phi/beta| = 20 -> no raise; zeta w_n = 0.35 meets Level 1
    assert hq.dutch_roll_level(0.35, 1.0, "II", "A", phi_beta_ratio=20.0) == 1
    # just above 20: the minimum rises (by 0.014 x 3.6e-15), 0.35 no longer meets it
    assert hq.dutch_roll_level(0.35, 1.0, "II", "A", phi_beta_ratio=_worse_max(20.0)) == 2
    # |phi/beta| = 40: X = 40, minimums 0.35 + 0.014 * 20 = 0.63 (L1), 0.05 + 0.009 * 20 = 0.23 (L2),
    # 0 + 0.005 * 20 = 0.10 (L3); zeta = zeta w_n meets each zeta minimum
    for zw, level in ((0.63 + 1e-9, 1), (0.63 - 1e-9, 2), (0.23 + 1e-9, 2), (0.23 - 1e-9, 3), (0.10 + 1e-9, 3),
                      (0.10 - 1e-9, 4)):
        assert hq.dutch_roll_level(zw, 1.0, "II", "A", phi_beta_ratio=40.0) == level, zw
    crit = hq.dutch_roll_criteria(0.3, 1.0, "II", "A", phi_beta_ratio=40.0)
    assert crit["x_radps2"] == 40.0
    np.testing.assert_allclose([r[1] for r in crit["minimums"]], [0.63, 0.23, 0.10], rtol=0, atol=1e-15)
    # no ratio: no raise
    assert hq.dutch_roll_level(0.35, 1.0, "II", "A") == 1
    # Class III may be excepted from the w_n minimum
    assert hq.dutch_roll_level(0.9, 0.39, "III", "A") == 4
    assert hq.dutch_roll_level(0.9, 0.39, "III", "A", class_iii_wn_exempt=True) == 1


@pytest.mark.parametrize("category, limits", [("A", (12.0, 8.0, 4.0)), ("B", (20.0, 8.0, 4.0)),
                                              ("C", (12.0, 8.0, 4.0))])
def test_spiral_level_at_each_boundary(category, limits):
    for level, lim in enumerate(limits, start=1):
        assert hq.spiral_level(lim, category) == level
        assert hq.spiral_level(_worse_min(lim), category) == level + 1
    assert hq.spiral_level(None, category) == 1  # stable spiral
    assert hq.spiral_level(math.inf, category) == 1
    assert hq.spiral_level(1e-3, category) == 4


TIME_TO_BANK = [  # class, category, bank angle (deg), Level 1/2/3 maximum times (s)
    ("I", "A", 60.0, (1.3, 1.7, 2.6)), ("I", "B", 60.0, (1.7, 2.5, 3.4)), ("I", "C", 30.0, (1.3, 1.8, 2.6)),
    ("II-L", "A", 45.0, (1.4, 1.9, 2.8)), ("II-L", "B", 45.0, (1.9, 2.8, 3.8)),
    ("II-L", "C", 30.0, (1.8, 2.5, 3.6)), ("II", "A", 45.0, (1.4, 1.9, 2.8)),
]


@pytest.mark.parametrize("cls, category, bank_deg, limits", TIME_TO_BANK)
def test_time_to_bank_level_at_each_boundary(cls, category, bank_deg, limits):
    assert hq.time_to_bank_requirement(cls, category) == (bank_deg, limits)
    for level, lim in enumerate(limits, start=1):
        assert hq.time_to_bank_level(lim, cls, category) == level
        assert hq.time_to_bank_level(_worse_max(lim), cls, category) == level + 1
    assert hq.time_to_bank_level(math.nan, cls, category) == 4  # never reached


def test_time_delay_level_at_each_boundary():
    for level, lim in enumerate((0.10, 0.20, 0.25), start=1):
        assert hq.time_delay_level(lim) == level
        assert hq.time_delay_level(_worse_max(lim)) == level + 1
    assert hq.time_delay_level(0.0) == 1


def test_bad_class_category_and_values_raise_naming_what_was_expected():
    with pytest.raises(ValueError, match="class must be one of 'I', 'II', 'II-C', 'II-L', 'III', 'IV'"):
        hq.roll_mode_level(1.0, "V", "A")
    with pytest.raises(ValueError, match="category must be one of 'A', 'B', 'C'"):
        hq.dutch_roll_level(0.3, 2.0, "II", "D")
    with pytest.raises(ValueError, match="category"):
        hq.spiral_level(10.0, 1)
    with pytest.raises(ValueError, match="classes 'I' and 'II-L'"):
        hq.time_to_bank_level(1.0, "IV", "A")
    with pytest.raises(ValueError, match="tau_R_s must be a number"):
        hq.roll_mode_level(math.nan, "II", "A")
    with pytest.raises(ValueError, match="tau_s must be non-negative"):
        hq.time_delay_level(-0.01)
    with pytest.raises(ValueError, match="time_to_double_s must be positive"):
        hq.spiral_level(-3.0, "A")
    with pytest.raises(ValueError, match="wn_radps must be non-negative"):
        hq.dutch_roll_level(0.3, -2.0, "II", "A")
    assert hq.roll_mode_level(1.2, "ii-l", "c") == 1  # case and spaces are forgiven


# ------------------------------------------------------------------------------- open loop
def test_open_loop_modes_of_thesis_lateral_match_control_damp():
    m = load_linear_model(AIRCRAFT / "thesis_lateral.toml")
    wn, zeta, poles = control.damp(control.ss(m["A"], m["B"], m["C"], m["D"]), doprint=False)
    res = hq.open_loop_hq(m, "II", "A")
    modes = res["modes"]
    cplx = [i for i, p in enumerate(poles) if abs(p.imag) > 1e-9]
    real = sorted((i for i, p in enumerate(poles) if abs(p.imag) <= 1e-9), key=lambda i: abs(poles[i]))
    assert len(cplx) == 2 and len(real) == 2
    assert modes["dutch_roll_wn_radps"] == pytest.approx(wn[cplx[0]], rel=0, abs=1e-9)
    assert modes["dutch_roll_zeta"] == pytest.approx(zeta[cplx[0]], rel=0, abs=1e-9)
    assert modes["roll_tau_s"] == pytest.approx(1.0 / wn[real[1]], rel=0, abs=1e-9)
    assert modes["spiral_eigenvalue_ps"] == pytest.approx(poles[real[0]].real, rel=0, abs=1e-9)
    # |phi/beta| of the Dutch roll from the eigenvector (numpy's eig, independently indexed)
    ev, vec = np.linalg.eig(m["A"])
    k = int(np.argmax(ev.imag))
    assert res["phi_beta_ratio"] == pytest.approx(abs(vec[3, k]) / abs(vec[0, k]), rel=1e-12)
    # the Levels are the table functions of those numbers, the overall the worst
    assert res["levels"]["roll"] == hq.roll_mode_level(1.0 / wn[real[1]], "II", "A") == 1
    assert res["levels"]["dutch_roll"] == hq.dutch_roll_level(zeta[cplx[0]], wn[cplx[0]], "II", "A",
                                                               res["phi_beta_ratio"]) == 2
    assert res["levels"]["spiral"] == 1  # stable spiral
    assert res["level"] == 2


def test_hq_report_of_a_linear_aircraft_writes_md_and_csv(tmp_path):
    rep = hq.hq_report(AIRCRAFT / "global5000_lateral.toml", "II", "A", out_dir=tmp_path)
    assert rep.kind == "linear_model" and rep.level == 2
    assert rep.files == {"md": tmp_path / "hq.md", "csv": tmp_path / "hq.csv"}
    with (tmp_path / "hq.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["quantity"] for r in rows][:2] == ["roll-mode time constant tau_R", "Dutch roll damping zeta_d"]
    spiral = next(r for r in rows if r["quantity"] == "spiral time to double")
    assert float(spiral["value"]) == pytest.approx(math.log(2) / 0.0018101318879805144, rel=1e-9)
    assert spiral["level"] == "1"
    assert "Overall Level: **2**" in (tmp_path / "hq.md").read_text()


# ------------------------------------------------------------------------------- time to bank
def test_time_to_bank_on_a_ramp():
    t = np.arange(0.0, 3.0 + 1e-9, 0.01)
    phi = 0.2 - 0.5 * t  # phi(0) = 0.2 rad, bank change 0.5 t
    # 45 deg = 0.7854 rad is reached at t = 0.7854 / 0.5, between samples: interpolation is exact on a ramp
    assert hq.time_to_bank(t, phi, math.radians(45.0)) == pytest.approx(math.radians(45.0) / 0.5, abs=1e-12)
    assert hq.time_to_bank(t, phi, 0.5) == pytest.approx(1.0, abs=1e-12)  # on a sample
    assert math.isnan(hq.time_to_bank(t, phi, 2.0))  # 1.5 rad at most
    with pytest.raises(ValueError, match="target_rad must be positive"):
        hq.time_to_bank(t, phi, 0.0)


# ------------------------------------------------------------------------------- closed loop, through a run
def test_closed_loop_sweep_of_the_thesis_roll_channel():
    # p/p_cmd with p_cmd the pilot command before the roll filter 1/(0.3 s + 1); the MFSMC law tracks its
    # filter to about 1 % at low frequency, so below 1 rad/s the estimate is the filter's response (oracle)
    res = hq.closed_loop_hq_from_run(THESIS / "3_3_4_roll.toml", "p_radps", duration_s=60.0)
    fit = res["fit"]
    w, H = fit["w_radps"], fit["H"]
    low = w <= 1.0
    np.testing.assert_allclose(H[low], 1.0 / (0.3j * w[low] + 1.0), rtol=1e-2)
    assert res["channel"] == "aileron" and res["form"] == "first_order" and res["reference"] == "pilot"
    assert res["amplitude"] == pytest.approx(0.2 * 20.0) and res["amplitude_halvings"] == 0
    assert fit["cost"] < 10.0  # a very good fit by the spec's measure
    assert 0.15 < fit["T_R_s"] < 0.4 and fit["dc_gain"] == pytest.approx(1.0, abs=0.05)
    assert res["levels"] == {"roll_mode": 1, "time_delay": 1}


def test_sweep_amplitude_is_halved_until_no_actuator_saturates():
    # measured on this short sweep: at amplitude 4 the rudder reaches 2.72 rad (the aileron 0.85), at 2 it
    # reaches 1.36 rad: a position limit of 2 makes the first run saturate and the second not
    res = hq.closed_loop_hq_from_run(THESIS / "3_3_4_roll.toml", "aileron", ["actuator.position_limit=2.0"],
                                     duration_s=10.0, w_band_radps=(1.0, 10.0), n_freq=12)
    assert res["amplitude_halvings"] == 1 and res["amplitude"] == pytest.approx(2.0)
    assert res["saturated"] is None and res["sweep"]["amplitude"] == pytest.approx(2.0)


def test_the_overall_level_is_the_worst_mode_the_spiral_included():
    """The thesis model with its spiral eigenvalue moved to ln 2 / 6 s (time to double 6 s: Level 3 in Category
    A, the table's 12 / 8 / 4 s) and its other modes kept: the overall Level is 3, the spiral's.  Oracle: the
    eigendecomposition of A rebuilt with that one eigenvalue changed (numpy), and the table by hand."""
    from flightmfsmc.hq.open_loop import open_loop_hq

    model = load_linear_model(ROOT / "aircraft" / "thesis_lateral.toml")
    A = np.asarray(model["A"], dtype=float)
    lam, V = np.linalg.eig(A)
    real = np.flatnonzero(np.abs(lam.imag) < 1e-12)
    i = real[np.argmin(np.abs(lam[real].real))]          # the spiral: the real root nearest zero
    lam[i] = math.log(2) / 6.0
    A2 = (V @ np.diag(lam) @ np.linalg.inv(V)).real
    base = open_loop_hq(dict(model, A=A), "II", "A")
    out = open_loop_hq(dict(model, A=A2), "II", "A")
    assert out["modes"]["spiral_time_to_double_s"] == pytest.approx(6.0, rel=1e-6)
    assert out["levels"]["spiral"] == 3
    assert out["levels"]["roll"] == base["levels"]["roll"] and out["levels"]["dutch_roll"] == base["levels"]["dutch_roll"]
    assert max(base["levels"]["roll"], base["levels"]["dutch_roll"]) < 3 and out["level"] == 3


def test_time_to_bank_is_the_same_either_way_of_rolling():
    """Oracle: symmetry -- a bank ramp to the left reaches a bank change as soon as the same ramp to the right
    (0.2 + 0.5 t reaches a change of 0.3 rad at 0.6 s, by hand)."""
    t = np.linspace(0.0, 2.0, 2001)
    right = hq.time_to_bank(t, 0.2 + 0.5 * t, 0.3)
    left = hq.time_to_bank(t, 0.2 - 0.5 * t, 0.3)
    assert right == pytest.approx(0.6, abs=1e-9) and left == pytest.approx(right, abs=1e-12)


def test_the_class_iii_frequency_exemption_is_class_iii_only():
    """w_n 0.39 rad/s is below every Level's 0.4 rad/s: Level 4, unless the Class III exemption applies, which it
    does for Class III only (the table's footnote)."""
    from flightmfsmc.hq.criteria import dutch_roll_level

    assert dutch_roll_level(0.9, 0.39, "I", "A", class_iii_wn_exempt=True) == 4
    assert dutch_roll_level(0.9, 0.39, "III", "A", class_iii_wn_exempt=True) == 1


def test_the_time_delay_level_is_the_fitted_delays(monkeypatch):
    """The closed-loop Levels take the LOES fit's own time delay: a fit with tau 0.22 s is Level 3 by the table
    (0.10 / 0.20 / 0.25 s), whatever the run.  Oracle: the table by hand; the fit replaced by a known one."""
    from flightmfsmc.hq import experiments

    real = experiments.fit_roll_loes

    def fit(*a, **k):
        out = real(*a, **k)
        return dict(out, tau_s=0.22)

    monkeypatch.setattr(experiments, "fit_roll_loes", fit)
    res = hq.closed_loop_hq_from_run(THESIS / "3_3_4_roll.toml", "aileron", duration_s=10.0, w_band_radps=(1.0, 10.0),
                                     n_freq=12)
    assert res["levels"]["time_delay"] == 3 and res["level"] == 3


def test_time_to_bank_through_a_printed_numerator_filter_and_any_lead():
    """The roll-rate step is scaled by its filter's DC gain, K / w_n for the printed numerator: a printed filter of
    gain K w_n is the unity filter of gain K (the same transfer function), so both reach the bank angle at the
    same time; and the time is counted from the step, so a longer lead changes nothing.  Oracle: those
    identities, to 1 ms (one plant step)."""
    base = ["channels.aileron.command.filter=\"second_order\"", "channels.aileron.command.wn_radps=2.0",
            "channels.aileron.command.zeta=0.8"]
    unity = hq.closed_loop_time_to_bank(THESIS / "3_3_4_roll.toml", base + ["channels.aileron.command.gain=1.5"])
    printed = hq.closed_loop_time_to_bank(THESIS / "3_3_4_roll.toml", base + [
        "channels.aileron.command.gain=3.0", "channels.aileron.command.numerator=\"printed\""])
    later = hq.closed_loop_time_to_bank(THESIS / "3_3_4_roll.toml", base + ["channels.aileron.command.gain=1.5"],
                                        lead_s=1.0)
    assert math.isfinite(unity["time_s"]) and unity["time_s"] > 0
    assert printed["time_s"] == pytest.approx(unity["time_s"], abs=1e-3)
    assert later["time_s"] == pytest.approx(unity["time_s"], abs=1e-3)
