"""Online identification of B: exact recovery on synthetic data, the lateral model, bounds.

Oracles: a known linear map (synthetic increments generated here with exact
arithmetic of the model ydot = A x + B d), and the lateral model's own B read
from aircraft/thesis_lateral.toml.
"""
import numpy as np
import pytest

from conftest import AIRCRAFT, THESIS
from flightmfsmc.identification import Dither, IncrementalRLS
from flightmfsmc.plants.linear import load_linear_model
from flightmfsmc.runner import run_scenario

DT = 0.001


def test_recovers_a_known_constant_B_and_A_from_exact_increments():
    rng = np.random.default_rng(7)
    B = np.array([[36.49, -8.109], [0.4916, 2.827]])
    A = np.array([[-29.49, -3.017, 0.0201], [6.235, -0.0274, -0.4169]])
    rls = IncrementalRLS(DT, [[20.0, 0.0], [0.0, 5.0]], n_states=3, P0=1e4, lam_min=1.0, trace_max=1e9)
    for _ in range(400):
        x, d = rng.normal(size=3), rng.normal(size=2) * 0.1
        rls.update(A @ x + B @ d, d, x)
    # noise-free linear data: least squares is exact up to round-off and the P0 prior (1/P0 ~ 1e-4 weight
    # against ~4e8 of excitation), far below 1e-6
    np.testing.assert_allclose(rls.B_law, B, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rls.A_hat, A, rtol=0, atol=1e-6)


def test_dead_zone_freezes_the_estimate_without_excitation():
    rls = IncrementalRLS(DT, [[1.0]], n_states=0, min_excitation=1e-3)
    for k in range(100):
        rls.update([5.0 * k], [1e-9 * k])   # |delta d|/dt = 1e-6 < 1e-3
    assert rls.B_law[0, 0] == 1.0 and not rls.updated


def test_sign_and_magnitude_bounds_hold():
    rls = IncrementalRLS(DT, [[1.0]], signs=[[1.0]], max_abs=3.0, min_abs=0.1, lam_min=1.0)
    rng = np.random.default_rng(1)
    for _ in range(200):       # data of a negative gain: the estimate must stay at the margin
        d = rng.normal()
        rls.update([-2.0 * d], [d])
    assert rls.B_law[0, 0] == pytest.approx(0.1, abs=0)
    rls = IncrementalRLS(DT, [[1.0]], max_abs=3.0, lam_min=1.0)
    for _ in range(200):
        d = rng.normal()
        rls.update([10.0 * d], [d])
    assert rls.B_law[0, 0] == 3.0


def test_dither_is_seeded():
    a, b = Dither(0.01, 5, 2), Dither(0.01, 5, 2)
    a.reset(3)
    b.reset(3)
    sa = [a.next() for _ in range(50)]
    assert sa == [b.next() for _ in range(50)]
    b.reset(4)
    assert sa != [b.next() for _ in range(50)]
    assert all(abs(v) == 0.01 for row in sa for v in row)


@pytest.fixture(scope="module")
def lateral_B():
    return load_linear_model(AIRCRAFT / "thesis_lateral.toml")["B"][1:3, :]


@pytest.mark.parametrize("name", ["3_3_6_roll_online_B.toml", "3_3_6_yaw_online_B.toml"])
def test_online_identification_recovers_the_lateral_B_within_1_s(name, lateral_B):
    out = run_scenario(THESIS / name, ["run.t_final_s=1.0"])
    assert out.summary["status"] == "ok"
    log = out.log
    ch = [("pdot_radps2", "da_rad"), ("pdot_radps2", "dr_rad"), ("rdot_radps2", "da_rad"), ("rdot_radps2", "dr_rad")]
    est = np.array([log[f"B_hat_{o}_by_{i}"].iloc[-1] for o, i in ch]).reshape(2, 2)
    # the start is the appendix's B_hat: b12 with the wrong sign
    assert log["B_hat_pdot_radps2_by_dr_rad"].iloc[0] > 0 > lateral_B[0, 1]
    # issue target: every entry within 2 % of max|B| at t = 1 s
    tol = 0.02 * np.abs(lateral_B).max()
    assert np.all(np.abs(est - lateral_B) <= tol), (est, lateral_B)


def test_siso_laws_take_their_b_hat_from_the_identifier():
    out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=1.0", "controller.identification.enabled=true",
                       'controller.identification.states=["beta_rad", "p_radps", "r_radps", "phi_rad"]'])
    log = out.log
    b11 = load_linear_model(AIRCRAFT / "thesis_lateral.toml")["B"][1, 0]
    assert log["aileron_b_hat_radps2_per_rad"].iloc[-1] == pytest.approx(b11, rel=0.02)
    # wiring: the law's b_hat column (b_hat = g_hat c_b) is the identifier's diagonal entry, to round-off
    assert log["aileron_b_hat_radps2_per_rad"].iloc[-1] == pytest.approx(
        log["id_B_hat_pdot_radps2_by_da_rad"].iloc[-1], rel=1e-14)


def test_online_identification_recovers_B_from_a_half_size_guess(lateral_B):
    # the magnitude cap is absolute (max_abs_value), so a scaled initial guess does not cap the estimate
    half = ["controller.B_upp=[[21.89454, -4.8654], [0.29496, 1.69644]]",
            "controller.B_low=[[14.59636, -3.2436], [0.19664, 1.13096]]"]
    log = run_scenario(THESIS / "3_3_6_roll_online_B.toml", ["run.t_final_s=2.0", *half]).log
    assert log["B_hat_pdot_radps2_by_da_rad"].iloc[0] == pytest.approx(0.98 * 0.5 * lateral_B[0, 0], rel=1e-3)
    # 2 % of max|B| per entry at t = 2 s (the tolerance, given twice the time of the nominal start)
    tol = 0.02 * np.abs(lateral_B).max()
    for (o, i), true in zip([("pdot_radps2", "da_rad"), ("pdot_radps2", "dr_rad"), ("rdot_radps2", "da_rad"),
                             ("rdot_radps2", "dr_rad")], lateral_B.ravel()):
        assert abs(log[f"B_hat_{o}_by_{i}"].iloc[-1] - true) <= tol, (o, i)


@pytest.mark.parametrize("hold", [1, 5, 7])
def test_dither_levels_in_blocks_are_the_step_by_step_stream(hold):
    """``levels(n)`` (what the compiled loop's engine draws between chunks) against the dither written here step
    by step on its own generator (a new +-amplitude level per input every ``hold`` steps from one uniform draw
    each, held between): bit for bit over blocks of uneven sizes mixed with ``next()``."""
    d = Dither(0.02, hold, 2)
    d.reset(11)
    rng, level, want = np.random.default_rng(11), [0.0, 0.0], []
    for k in range(200):
        if k % hold == 0:
            level = [0.02 * (-1.0 if u < 0.5 else 1.0) for u in rng.random(2)]
        want.append(level)
    got = []
    for n in (1, 13, 0, 6, 50, 1, 129):
        got += d.levels(n).tolist() if n != 1 else [d.next()]
    assert got == want
    assert Dither(0.0, hold, 2).levels(3).tolist() == [[0.0, 0.0]] * 3      # amplitude 0: no dither
