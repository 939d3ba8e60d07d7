"""A run whose controller steps every 4 plant steps: held commands, references and ``rms_u_rate``.

Oracles: the closed-form step response of the roll command filter
``K/(tau s + 1)``, ``y_d(t) = A K (1 - exp(-(t - t0)/tau))``, evaluated at the
controller steps ``t_j = 4 j dt`` and held between them (the references are
sampled once per controller step, flightmfsmc/simulation.py); the physical
fact that a zero-order-held command changes only at controller steps; and
``rms_u_rate`` recomputed from the log's full-rate command in a different
form: every change of a held command is a jump at a controller step, so the
RMS of ``(u_j - u_{j-1}) / (4 dt)`` over the controller steps is
``sqrt(sum of the squared jumps / number of controller steps) / (4 dt)``.
"""
import math

import numpy as np
import pytest

from conftest import THESIS
from flightmfsmc.runner import run_scenario

DT, EVERY, T_FINAL, T0, TRANSIENT = 0.001, 4, 2.0, 0.5, 0.8
AMP, K, TAU = 20.0, 1.0, 0.3        # 3_3_4_roll.toml: roll step of 20 through 1/(0.3 s + 1)


@pytest.fixture(scope="module")
def run():
    return run_scenario(THESIS / "3_3_4_roll.toml", [f"run.controller_every={EVERY}", f"run.t_final_s={T_FINAL}",
                                                    f"run.transient_s={TRANSIENT}",
                                                    f"channels.aileron.command.signals.0.t_start_s={T0}"])


def test_commands_are_held_between_controller_steps(run):
    log = run.log
    assert run.summary["status"] == "ok" and len(log) == round(T_FINAL / DT) + 1
    k = log["k"].to_numpy()
    held = EVERY * (k // EVERY)
    for col in ("da_rad_cmd", "dr_rad_cmd"):
        u = log[col].to_numpy()
        np.testing.assert_array_equal(u, u[held])            # exactly the value of the last controller step
        assert np.count_nonzero(np.diff(u)) > 100            # and it does move (not a trivially constant command)


def test_references_are_the_filter_closed_form_at_the_controller_steps_and_held(run):
    log = run.log
    k = log["k"].to_numpy()
    tc = EVERY * (k // EVERY) * DT                            # time of the controller step that set row k
    on = tc >= T0 - 1e-12                                     # T0 = 125 controller steps: the step is on the grid
    y = np.where(on, AMP * K * (1.0 - np.exp(-(tc - T0) / TAU)), 0.0)
    ydot = np.where(on, AMP * K / TAU * np.exp(-(tc - T0) / TAU), 0.0)
    # exact ZOH discretization of the filter: equal to the closed form up to round-off (20 * 1e-15 per step,
    # 375 controller steps); 1e-10 leaves room for that and is 1e4 below one controller step's change of y_d
    np.testing.assert_allclose(log["p_radps_ref"].to_numpy(), y, rtol=0, atol=1e-10)
    np.testing.assert_allclose(log["pdot_radps2_ref"].to_numpy(), ydot, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(log["r_radps_ref"].to_numpy(), 0.0)
    # the command began at t0, not at the controller step with index t0/dt (the grid of plant steps)
    first = np.flatnonzero(log["p_radps_ref"].to_numpy() != 0.0)[0]
    assert log["t_s"].iloc[first] == pytest.approx(T0 + EVERY * DT, abs=1e-12)   # y_d(t0) = 0, then > 0


def test_rms_u_rate_is_per_controller_step(run):
    log = run.log
    t, k = log["t_s"].to_numpy(), log["k"].to_numpy()
    for y, col in (("p_radps", "da_rad_cmd"), ("r_radps", "dr_rad_cmd")):
        u = log[col].to_numpy()
        jumps = np.diff(u)                                    # jumps[r - 1] = u[r] - u[r - 1]
        rows = np.arange(1, len(u))
        assert np.all(jumps[rows % EVERY != 0] == 0.0)        # held: it changes only at controller steps
        ctrl = (rows % EVERY == 0) & (t[rows] >= TRANSIENT)   # controller steps after the transient window
        n_ctrl = int(ctrl.sum())
        expected = math.sqrt(np.sum(jumps[ctrl] ** 2) / n_ctrl) / (EVERY * DT)
        m = run.summary["channels"][y]
        # the same sum in another order: 1e-12 relative is round-off; ignoring controller_every (dt and all
        # rows) would give exactly half, sqrt(EVERY) / EVERY of it
        assert m["rms_u_rate"] == pytest.approx(expected, rel=1e-12), y
        assert m["max_abs_u_rate_after_transient"] == pytest.approx(np.max(np.abs(jumps[ctrl])) / (EVERY * DT),
                                                                    rel=1e-12), y
    assert k[-1] % EVERY == 0
