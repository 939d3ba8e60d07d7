"""Turn coordination: the yaw-rate reference against the kinematics of a turn, and in the closed loop.

Oracles: the steady coordinated turn (turn rate g tan(phi)/V, body yaw rate its projection
omega cos(phi)), the exact time derivative of the term along a bank ramp (finite differences),
the thesis model's own A matrix (read from its file here), and the sideslip that a flat turn
builds on a nonlinear aircraft (physics: coordination must remove most of it).
"""
import math

import numpy as np
import pytest

from conftest import AIRCRAFT, SCENARIOS
from flightmfsmc.coordination import G_MPS2, build
from flightmfsmc.plants.linear import load_linear_model
from flightmfsmc.runner import run_scenario


class _Nonlinear:
    """A plant with no linear model: the nonlinear form applies."""
    state_names = ()


NAMES = ["phi_rad", "theta_rad", "vt_mps", "p_radps", "q_radps", "r_radps", "beta_rad", "betadot_radps"]


def _y(phi=0.0, theta=0.0, vt=100.0, p=0.0, q=0.0, r=0.0, beta=0.0, betadot=0.0):
    return [phi, theta, vt, p, q, r, beta, betadot]


@pytest.mark.parametrize("phi_deg,v", [(30.0, 100.0), (-45.0, 60.0), (10.0, 230.0)])
def test_steady_level_turn_yaw_rate(phi_deg, v):
    # level coordinated turn: omega = g tan(phi) / V, body yaw rate r = omega cos(phi); phidot = 0 (p = q = 0 at theta = 0)
    c = build("turn", _Nonlinear(), NAMES)
    phi = math.radians(phi_deg)
    a, b = c.term(_y(phi=phi, vt=v))
    omega = G_MPS2 * math.tan(phi) / v
    assert a == pytest.approx(omega * math.cos(phi), rel=1e-12)   # exact identity: the same rate two ways
    assert b == 0.0


def test_derivative_matches_finite_differences_along_a_bank_ramp():
    # phi(t) = phi0 + p t at constant theta, V, q = r = 0: phidot = p exactly, so b must be da/dt
    c = build("turn", _Nonlinear(), NAMES)
    p, theta, v = 0.2, 0.08, 150.0
    for phi0 in (-0.6, 0.0, 0.4):
        h = 1e-6
        a_plus, _ = c.term(_y(phi=phi0 + p * h, theta=theta, vt=v, p=p))
        a_minus, _ = c.term(_y(phi=phi0 - p * h, theta=theta, vt=v, p=p))
        _, b = c.term(_y(phi=phi0, theta=theta, vt=v, p=p))
        assert b == pytest.approx((a_plus - a_minus) / (2 * h), rel=1e-6)   # central difference, O(h^2) error


def test_linear_form_uses_the_models_own_g_over_v():
    m = load_linear_model(AIRCRAFT / "thesis_lateral.toml")

    class P:
        A = m["A"]
        state_names = tuple(m["states"])

    names = list(m["outputs"])
    c = build("turn", P(), names)
    y = [0.01, 0.2, -0.05, 0.3, 0.0, 0.0]             # beta, p, r, phi, pdot, rdot
    a, b = c.term(y)
    # from the file: row beta, column phi is 0.0510; row phi is phidot = p + 0.0631 r
    assert a == pytest.approx(0.0510 * 0.3, rel=1e-12)
    assert b == pytest.approx(0.0510 * (0.2 + 0.0631 * -0.05), rel=1e-12)
    k = build("sideslip", P(), names, k_beta=2.0)
    a2, b2 = k.term(y)
    assert a2 == pytest.approx(a + 2.0 * 0.01, rel=1e-12)
    betadot = -0.2316 * 0.01 + 0.0633 * 0.2 - 0.9956 * -0.05 + 0.0510 * 0.3   # row beta of A (inputs left out)
    assert b2 == pytest.approx(b + 2.0 * betadot, rel=1e-12)


def test_missing_airspeed_is_named():
    with pytest.raises(ValueError, match="vt_mps"):
        build("turn", _Nonlinear(), ["phi_rad", "p_radps"])


def test_logged_reference_is_the_coordination_of_the_measured_bank():
    # thesis model, rudder commanded 0: r_ref must be 0.0510 * phi of the same row (the loop adds it online)
    out = run_scenario(SCENARIOS / "any/roll_step.toml", ["plant.aircraft=thesis_lateral", "run.t_final_s=3.0"])
    log = out.log
    np.testing.assert_allclose(log["r_radps_ref"], 0.0510 * log["phi_rad"], rtol=0, atol=1e-15)
    assert log["phi_rad"].abs().max() > 0.1          # the aircraft did bank


@pytest.fixture(scope="module")
def c172p_turns():
    base = ["plant.aircraft=c172p"]
    coord = run_scenario(SCENARIOS / "any/roll_step.toml", base).summary
    flat = run_scenario(SCENARIOS / "any/roll_step.toml", base + ["channels.rudder.command.coordination=none"]).summary
    return coord, flat


def test_coordination_removes_the_sideslip_of_a_flat_turn(c172p_turns):
    coord, flat = c172p_turns
    assert coord["status"] == "ok" and flat["status"] == "ok"
    # measured: 0.4 deg coordinated; holding r = 0 in the bank the c172p slips several degrees
    assert coord["beta_max_deg"] < 1.0
    assert flat["beta_max_deg"] > 3.0 * coord["beta_max_deg"]


def test_coordination_only_on_the_yaw_rate_and_its_gain_only_with_sideslip_hold():
    from flightmfsmc.errors import ScenarioError
    from flightmfsmc.scenario import build, load

    roll = SCENARIOS / "any/roll_step.toml"
    base = ["plant.aircraft=thesis_lateral", "run.t_final_s=0.1"]
    with pytest.raises(ScenarioError, match=r"channels\.aileron\.command\.coordination"):
        build(*load(roll, base + ['channels.aileron.command.coordination="turn"']))
    with pytest.raises(ScenarioError, match=r"channels\.rudder\.command\.sideslip_gain_ps"):
        build(*load(roll, base + ["channels.rudder.command.sideslip_gain_ps=7.0"]))
    build(*load(roll, base + ['channels.rudder.command.coordination="sideslip"',
                              "channels.rudder.command.sideslip_gain_ps=7.0"]))
