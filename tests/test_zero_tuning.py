"""Zero-tuning MFSMC: identification from nothing, signs, bounds from the data, the thesis targets.

Oracles: the thesis model's B read from its file (and scaled by the plant's B_scale), ordinary
least squares (numpy.linalg.lstsq) for the standard errors the bounds come from, the issue's
numbers for the thesis targets (2x the tuned 3.3.4 errors), and the documented excitation.
"""
import json
import math

import numpy as np
import pytest

from conftest import AIRCRAFT, SCENARIOS, THESIS
from flightmfsmc.cli import main
from flightmfsmc.identification import IncrementalRLS
from flightmfsmc.plants.linear import load_linear_model
from flightmfsmc.runner import run_scenario
from flightmfsmc.scenario import read_scenario
from flightmfsmc.zero_tuning import ZT_SCHEMA, ZeroTuning

ROLL = SCENARIOS / "any/roll_step.toml"
B_THESIS = load_linear_model(AIRCRAFT / "thesis_lateral.toml")["B"][1:3]     # rows p, r; columns da, dr


def _mimo(path):
    doc = read_scenario(path)
    doc["controller"] = {"type": "mfsmc_mimo", "zero_tuning": {"enabled": True}}
    return doc


@pytest.mark.parametrize("scale", [[1.0, 1.0], [1.0, -1.0], [-0.25, 4.0]])
def test_siso_identifies_magnitude_and_sign_within_2pct_by_1s(scale):
    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=1.0", f"plant.B_scale={scale}"])
    rec = out.summary["zero_tuning"]
    assert rec["t_engaged_s"] == pytest.approx(0.5)
    for ch, b_true in (("aileron", B_THESIS[0, 0] * scale[0]), ("rudder", B_THESIS[1, 1] * scale[1])):
        b = rec["channels"][ch]["b_identified"]
        assert math.copysign(1, b) == math.copysign(1, b_true)
        assert b == pytest.approx(b_true, rel=0.02)          # the 2 % by 1 s
        col = [c for c in out.log.columns if c.startswith(f"{ch}_b_hat_")][0]
        assert out.log[col].iloc[-1] == pytest.approx(b_true, rel=0.02)   # what the law divides by at 1 s


def test_mimo_identifies_the_whole_matrix_with_the_coupling_sign():
    out = run_scenario(_mimo(ROLL), ["plant.aircraft=thesis_lateral", "run.t_final_s=1.0"], source=ROLL)
    B = np.array(out.summary["zero_tuning"]["B_identified"])
    assert B[0, 1] < 0                                     # b12 = -8.11: the sign the thesis's sqrt loses
    np.testing.assert_allclose(B, B_THESIS, rtol=0, atol=0.02 * np.abs(B_THESIS).max())


def test_excitation_is_the_documented_doublet_and_is_logged():
    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=1.0"])
    log = out.log
    t = log["t_s"].to_numpy()
    flag = log["zt_excitation_flag"].to_numpy()
    assert np.all(flag[t < 0.5 - 1e-9] == 1.0) and np.all(flag[t >= 0.5 - 1e-9] == 0.0)
    # 50 controller steps, 25 per input: +a for 8, -a for 8, then 0; a = 3 % of 1 input unit (no travel known)
    da, dr = log["da_rad_cmd"].to_numpy(), log["dr_rad_cmd"].to_numpy()
    k = np.round(t / 0.01).astype(int)
    for j, (this, other) in enumerate(((da, dr), (dr, da))):
        base = 25 * j
        assert np.all(this[(k >= base) & (k < base + 8)] == 0.03)
        assert np.all(this[(k >= base + 8) & (k < base + 16)] == -0.03)
        assert np.all(this[(k >= base + 16) & (k < base + 25)] == 0.0)
        assert np.all(other[(k >= base) & (k < base + 25)] == 0.0)


def test_excitation_amplitude_follows_the_aircrafts_travel():
    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=0.2", "actuator.position_limit=0.35"])
    assert out.log["da_rad_cmd"].max() == pytest.approx(0.03 * 0.35, rel=1e-12)


def _identified(noise, seed):
    """Noisy samples of a known incremental model fed to the RLS (no forgetting, from B = 0) and to zero tuning:
    ``(cfg, zt, idt, dt, X, Z)``; ``noise`` the per-output standard deviation."""
    rng = np.random.default_rng(seed)
    dt, n = 0.01, 400
    B = np.array([[3.0, 0.4], [0.1, -1.2]])
    A = np.array([[-2.0, 0.5], [0.3, -0.4]])
    idt = IncrementalRLS(dt, np.zeros((2, 2)), n_states=2, P0=1e8, lam_min=1.0, trace_max=1e12, min_excitation=0.0)
    cfg = {k: v.default for k, v in ZT_SCHEMA.items()}
    zt = ZeroTuning(cfg, dt, [0.03, 0.03], [3.0, 2.0], [1.0, 1.0], ["u1", "u2"], ["y1", "y2"])
    X = rng.normal(size=(n, 4))
    Z = X @ np.hstack([B, A]).T + rng.normal(scale=noise, size=(n, 2))
    # feed the increments through the identifier's own interface: cumulative sums make the increments X, Z
    cum = np.vstack([np.zeros((1, 6)), np.cumsum(np.hstack([Z, X]) * dt, axis=0)])
    for row in cum:
        idt.update(row[:2], row[2:4], row[4:])
        zt.observe(idt)
    return cfg, zt, idt, dt, X, Z


def _ls_standard_errors(X, Z):
    """numpy's least squares of Z on X: the coefficients and the standard errors of the input columns."""
    n, p = X.shape
    coef, res, *_ = np.linalg.lstsq(X, Z, rcond=None)
    return coef, np.sqrt(np.outer(res / (n - p), np.diag(np.linalg.inv(X.T @ X))))[:, :2]


def test_standard_errors_match_ordinary_least_squares():
    # RLS (no forgetting) from B = 0 converges to the LS fit, and the bounds' sigma must be the LS standard
    # errors sqrt(s^2 (X^T X)^-1_jj)
    cfg, zt, idt, dt, X, Z = _identified([0.05, 0.02], 1)
    Bhat, G, sigma = zt.uncertainty(idt)
    coef, se = _ls_standard_errors(X, Z)
    np.testing.assert_allclose(Bhat, coef[:2].T, rtol=0, atol=1e-4)     # RLS from a huge P0 is LS to rounding
    np.testing.assert_allclose(sigma, se, rtol=0.02)                   # P0 = 1e8 leaves 1e-8 of prior in P


def test_gains_follow_the_command_filters_and_the_clock():
    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral"])
    ch = out.summary["zero_tuning"]["channels"]
    # 3 x bandwidth: 1/tau = 1/0.3 (roll), w_n = 2 (yaw); steady layer 5 % of the command magnitude, the
    # filtered 10 deg/s pulse's peak (the rudder, commanded 0, takes the aileron's)
    assert ch["aileron"]["lambda"] == pytest.approx(3 / 0.3)
    assert ch["rudder"]["lambda"] == pytest.approx(3 * 2.0)
    peak = 0.17453 * (1 - math.exp(-3.0 / 0.3))
    for c in ch.values():
        beta2 = (1 + c["uncertainty"]) / (1 - c["uncertainty"])
        assert c["phi_steady"] == pytest.approx(0.05 * peak, rel=1e-3)   # the filter is sampled at 10 ms
        assert c["eta"] == pytest.approx(c["lambda"] * c["phi_steady"] / beta2, rel=1e-12)
        assert c["uncertainty"] == pytest.approx(0.2)    # noise-free data: the floor g_min
    capped = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=0.6",
                                 "channels.aileron.command.tau_s=0.05"]).summary["zero_tuning"]["channels"]
    assert capped["aileron"]["lambda"] == pytest.approx(0.2 / 0.01)   # 3/0.05 = 60 capped at 0.2 / dt


@pytest.mark.parametrize("name,targets", [("ablation/3_3_4_roll_zero_tuning.toml", {"p_radps": 1.02, "r_radps": 0.70}),
                                          ("ablation/3_3_4_yaw_zero_tuning.toml", {"p_radps": 5.4, "r_radps": 2.7})])
def test_thesis_cases_within_twice_the_tuned_errors(name, targets):
    s = run_scenario(THESIS / name).summary
    assert s["status"] == "ok", s["reason"]
    for y, target in targets.items():
        assert s["channels"][y]["max_error_pct"] <= target, (y, s["channels"][y]["max_error_pct"])


def test_reversed_rudder_tracks_with_zero_tuning():
    s = run_scenario(THESIS / "ablation/3_3_4_yaw_zero_tuning.toml", ["plant.B_scale=[1,-1]"]).summary
    assert s["status"] == "ok"
    assert s["zero_tuning"]["channels"]["rudder"]["b_identified"] < 0
    assert all(m["max_error_pct"] <= 5.0 for m in s["channels"].values())


def test_reversed_rudder_with_fixed_bounds_exits_2_before_the_run(capsys, tmp_path):
    code = main(["run", str(THESIS / "3_3_4_yaw.toml"), "--set", "plant.B_scale=[1,-1]", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2
    assert "controller.rudder.b_upp0" in err and "dr_rad" in err and "-2.827" in err
    assert not (tmp_path / "r").exists()


def test_an_input_that_does_not_act_stops_with_its_name(tmp_path):
    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "plant.B_scale=[1,0]"], out_dir=tmp_path / "r",
                       figures=False)
    s = out.summary
    assert s["status"] == "stopped"
    assert "dr_rad" in s["reason"] and "rdot_radps2" in s["reason"] and "not identified" in s["reason"]
    assert s["t_stop_s"] == pytest.approx(0.49)
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["verdict"] == "warnings"
    assert (tmp_path / "r" / "log.csv").is_file()


def test_mimo_zero_tuning_tracks_on_a_jsbsim_aircraft():
    s = run_scenario(_mimo(ROLL), ["plant.aircraft=global5000"], source=ROLL).summary
    assert s["status"] == "ok"
    assert s["channels"]["p_radps"]["max_error_pct"] <= 5.0
    assert s["verdict"] == "clean", s["warnings"]


def test_zero_tuning_refuses_the_thesis_estimator_too():
    from flightmfsmc.errors import ScenarioError

    with pytest.raises(ScenarioError, match="controller.aileron.estimator.enabled"):
        run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "controller.aileron.estimator.enabled=true"])


def test_settings_zero_tuning_would_ignore_are_refused():
    """A gain or bound given with zero tuning on would be overwritten when the law engages: an error naming it,
    as is a regressor state the plant does not measure."""
    from flightmfsmc.errors import ScenarioError
    from flightmfsmc.scenario import build, load

    roll = SCENARIOS / "any/roll_step.toml"
    for ovr, key in ((["controller.aileron.lambda=20.0"], "controller.aileron.lambda"),
                     (["controller.rudder.b_upp0=2.0"], "controller.rudder.b_upp0"),
                     (['controller.zero_tuning.states=["beta", "phi"]'], "controller.zero_tuning")):
        cfg, path = load(roll, ["plant.aircraft=thesis_lateral", "run.t_final_s=0.1", *ovr])
        with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
            build(cfg, path)
    cfg, path = load(roll, ["plant.aircraft=thesis_lateral", "run.t_final_s=0.1",
                            'controller.zero_tuning.states=["beta_rad", "phi_rad"]'])
    assert build(cfg, path).controller is not None        # measured names are fine


def test_bounds_are_k_standard_errors_and_the_forgetting_horizon_is_memory_s():
    """G = clip(k sigma/|B|, g_min, g_max) with sigma the least-squares standard errors (n - p degrees of
    freedom): noisy enough on one output that one entry lies inside (g_min, g_max), so the factor k and the
    clip are both seen.  Oracle: numpy's lstsq on the same samples; tolerance 1e-4 relative (RLS from P0 = 1e8
    is least squares to rounding; the n - p correction alone is 5e-3).  The forgetting factor forgets a sample
    to 1/e after memory_s (oracle: that definition)."""
    cfg, zt, idt, dt, X, Z = _identified([0.05, 0.3], 2)
    Bhat, G, sigma = zt.uncertainty(idt)
    coef, se = _ls_standard_errors(X, Z)
    np.testing.assert_allclose(sigma, se, rtol=1e-4)
    want = np.clip(cfg["sigma_factor"] * se / np.abs(coef[:2].T), cfg["min_uncertainty"], cfg["max_uncertainty"])
    inside = (want > cfg["min_uncertainty"]) & (want < cfg["max_uncertainty"])
    assert inside.sum() >= 1          # the test sees k, not only the clip
    np.testing.assert_allclose(G, want, rtol=1e-4)
    assert zt.forgetting() ** (cfg["memory_s"] / dt) == pytest.approx(math.exp(-1.0), rel=1e-9)


def test_meta_records_the_gains_zero_tuning_flew(tmp_path):
    """meta.json's scenario holds the controller keys' defaults (zero tuning refuses them as input); the gains
    flown are recorded beside it.  Oracle: the bandwidth rule, lambda = 3 / tau = 3 / 0.3 s on the aileron."""
    import json

    out = run_scenario(ROLL, ["plant.aircraft=thesis_lateral", "run.t_final_s=1.0"], out_dir=tmp_path / "r",
                       figures=False)
    meta = json.loads((tmp_path / "r" / "meta.json").read_text())
    flown = meta["flown_controller"]
    assert flown["derived_by"] == "zero tuning"
    assert flown["channels"]["aileron"]["lambda"] == pytest.approx(3 / 0.3)
    assert flown["channels"] == json.loads(json.dumps(out.summary["zero_tuning"]["channels"]))
