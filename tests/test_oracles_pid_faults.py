"""PID clamping anti-windup by direction, and two effectiveness faults on one input, against hand arithmetic.

Oracles: the documented clamping rule written out step by step (the
integrator holds only while the unclipped output is beyond the limit *and*
the error would drive it further; while saturated, an error of the other sign
keeps integrating, ``I += K_i dt e``); and for faults, the product of the
factors (two losses of effectiveness of 50 % and 60 % leave 0.5 * 0.4 = 0.2,
the module docstring of flightmfsmc/faults.py), checked on the FaultSet and in
a run's log (``<input>_plant`` against ``<input>``, and the logged true gain
against the healthy one).
"""
import numpy as np
import pytest

from conftest import THESIS
from flightmfsmc.controllers.pid import PidLaw
from flightmfsmc.runner import run_scenario

DT = 0.01


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturated_integrator_keeps_integrating_in_the_unsaturating_direction(sign):
    # K_p = 1, K_i = 10, limit 1; feedforward ydot_d / b = 5 sign keeps the output saturated at sign * 1
    law = PidLaw(DT, 1.0, 10.0, 0.0, b=1.0, feedforward=True, limit=1.0, anti_windup=True)
    # 1) error towards the limit (e = 0.5 sign): raw = 5.5 sign beyond the limit, same direction: I holds
    for _ in range(5):
        assert law.update(0.0, 0.5 * sign, 5.0 * sign) == sign
        assert law.I == 0.0 and law.diag[5] == 1.0
    # 2) error away from the limit (e = -0.5 sign): raw = (5 - 0.5) sign + I, still beyond the limit, but
    #    the error would bring it back: the integrator must integrate, I_n = n K_i dt e = -0.05 n sign
    for n in range(1, 21):
        assert law.update(0.5 * sign, 0.0, 5.0 * sign) == sign      # raw = 4.5 sign - 0.05 (n-1) sign > 1
        assert law.diag[5] == 0.0
        assert law.I == pytest.approx(-0.05 * n * sign, rel=1e-12, abs=0)
    # 3) with the rule off the integrator integrates in both directions
    off = PidLaw(DT, 1.0, 10.0, 0.0, b=1.0, feedforward=True, limit=1.0, anti_windup=False)
    for _ in range(5):
        off.update(0.0, 0.5 * sign, 5.0 * sign)
    assert off.I == pytest.approx(5 * 0.05 * sign, rel=1e-12)


def test_unwinding_from_a_wound_up_integrator_starts_at_once():
    # integrator wound up (no feedforward): I = 3 with the limit 1; the error turns negative: the next step
    # must integrate (I falls by K_i dt |e| = 0.1 per step) although the output stays at the limit
    law = PidLaw(DT, 0.5, 10.0, 0.0, limit=1.0, anti_windup=True)
    law.I = 3.0
    for n in range(1, 11):
        u = law.update(1.0, 0.0, 0.0)                  # e = -1: raw = -0.5 + I > 1 while I > 1.5
        assert u == 1.0
        assert law.I == pytest.approx(3.0 - 0.1 * n, rel=1e-12)


FAULTS = ('faults=[{type="effectiveness", input="da_rad", t_s=0.1, factor=0.5}, '
          '{type="effectiveness", input="da_rad", t_s=0.2, factor=0.4}]')


def test_two_effectiveness_faults_on_one_input_multiply():
    out = run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.4", FAULTS])
    log = out.log
    assert out.summary["status"] == "ok"
    d, dp = log["da_rad"].to_numpy(), log["da_rad_plant"].to_numpy()
    k = log["k"].to_numpy()
    # a fault at t_s acts on the input held over [t_kf, t_kf+1]: rows k_f + 1 on (flightmfsmc/faults.py)
    factor = np.where(k <= 100, 1.0, np.where(k <= 200, 0.5, 0.5 * 0.4))
    moving = np.abs(d) > 1e-9
    assert moving[201:].all()                          # the aileron is deflected after the second fault
    # one multiplication of a double by the factor, and 0.5 * 0.4 rounds to the double nearest 0.2: exact up
    # to one rounding (1e-15 relative)
    np.testing.assert_allclose(dp[moving], factor[moving] * d[moving], rtol=1e-15, atol=0)
    col = next(c for c in log if c.startswith("aileron_b_true_"))
    b = log[col].iloc[0]
    # the logged true gain: the healthy gain times what the faults leave, from the controller step after each
    assert log[col].iloc[-1] == pytest.approx(0.2 * b, rel=1e-15)
    assert log[col].iloc[150] == pytest.approx(0.5 * b, rel=1e-15)


def test_two_effectiveness_faults_at_the_same_step_multiply_in_the_fault_set():
    from flightmfsmc.scenario import build, load

    same = FAULTS.replace("t_s=0.2", "t_s=0.1")
    cfg, path = load(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.2", same])
    faults = build(cfg, path).plant.instrumentation.faults
    faults.fire(100)
    assert faults.input_factor("da_rad") == pytest.approx(0.2, rel=1e-15)
    dp, ds = faults.transform([0.3, 0.1])
    assert dp == pytest.approx([0.3 * 0.2, 0.1], rel=1e-15) and ds == [0.3, 0.1]
