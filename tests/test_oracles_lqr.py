"""The LQR's static feedforward against the closed-loop DC gain of the design model, built here.

Oracles: the design model rebuilt in this file (scipy's expm for the exact ZOH
of the lateral model's beta, p, r rows, the actuator lag ``d[k+1] = (1-a) d[k]
+ a u[k]`` per plant step, ``q`` plant steps composed by matrix powers), its
gain from python-control's ``dlqr`` on that model, and the defining property
of the feedforward written differently from the library's ``N_u + K_z N_z``:
with the integrators left out, the loop ``u = F y_d - K_z z`` must have unit DC
gain from ``y_d`` to ``y``, so ``F = (Cy (I - Phi + Gamma K_z)^{-1} Gamma)^{-1}``
with the DC gain taken by ``control.dcgain``.  A run's logged feedforward
(``<channel>_u_ff_rad``) must be that ``F`` times the logged references.
"""
import math

import control
import numpy as np
import pytest
from scipy.linalg import expm

from conftest import AIRCRAFT, SCENARIOS
from flightmfsmc.plants.linear import load_linear_model
from flightmfsmc.runner import run_scenario
from flightmfsmc.scenario import build, load

LQR = SCENARIOS / "baselines" / "3_3_4_roll_lqr.toml"
H, TAU = 0.001, 0.08
LAT = load_linear_model(AIRCRAFT / "thesis_lateral.toml")
STATES = [0, 1, 2]                          # beta, p, r (3_3_4_roll_lqr.toml leaves phi out)
Q = np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 1e4, 1e4])
R = np.eye(2)


def _design_model(q):
    """(Phi, Gamma, Cy) of z = [beta, p, r, d_a, d_r] at the controller step q H, built here."""
    n = len(STATES)
    A = LAT["A"][np.ix_(STATES, STATES)]
    B = LAT["B"][STATES, :]
    E = expm(np.block([[A, B], [np.zeros((2, n + 2))]]) * H)
    Ad, Bd = E[:n, :n], E[:n, n:]
    a = 1.0 - math.exp(-H / TAU)
    # x[k+1] = Ad x + Bd d[k+1], d[k+1] = (1 - a) d + a u
    M = np.block([[Ad, (1 - a) * Bd], [np.zeros((2, n)), (1 - a) * np.eye(2)]])
    N = np.vstack([a * Bd, a * np.eye(2)])
    Phi = np.linalg.matrix_power(M, q)
    Gamma = sum(np.linalg.matrix_power(M, i) for i in range(q)) @ N
    Cy = np.zeros((2, n + 2))
    Cy[0, 1] = Cy[1, 2] = 1.0
    return Phi, Gamma, Cy


def _oracle_F(q):
    Phi, Gamma, Cy = _design_model(q)
    dtc = q * H
    Phi_a = np.block([[Phi, np.zeros((5, 2))], [dtc * Cy, np.eye(2)]])
    Gamma_a = np.vstack([Gamma, np.zeros((2, 2))])
    K, _, _ = control.dlqr(Phi_a, Gamma_a, Q, R)
    Kz = np.asarray(K)[:, :5]
    # the loop without its integrators: z[k+1] = (Phi - Gamma Kz) z + Gamma F y_d, y = Cy z
    G = control.dcgain(control.ss(Phi - Gamma @ Kz, Gamma, Cy, np.zeros((2, 2)), dtc))
    return np.linalg.inv(np.atleast_2d(G)), Phi, Gamma, Cy, Kz


@pytest.mark.parametrize("q", [1, 4])
def test_lqr_feedforward_gives_the_design_loop_unit_dc_gain(q):
    F_oracle, Phi, Gamma, Cy, Kz = _oracle_F(q)
    cfg, path = load(LQR, [f"run.controller_every={q}"])
    d = build(cfg, path).controller.design
    # the same model built two ways (round-off ~1e-16 on Phi, Gamma); F (entries 1 to 13 rad per rad/s) comes
    # from a Riccati solution and a DC-gain inverse whose condition is ~3e3: measured 6e-13 relative apart, so
    # 1e-8 relative is a margin of 1e4, and far below what a wrong F changes (its terms N_u and K_z N_z are
    # of the same order, so a sign or a dropped term moves F by tens of percent)
    np.testing.assert_allclose(d["Phi"], Phi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d["Gamma"], Gamma, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d["F"], F_oracle, rtol=1e-8, atol=1e-10 * np.abs(F_oracle).max())
    # the steady state the feedforward puts the design model at: z = Phi z + Gamma u, Cy z = y_d, u = F y_d - Kz z
    yd = np.array([0.7, -0.2])
    z = np.linalg.solve(np.eye(5) - Phi + Gamma @ Kz, Gamma @ F_oracle @ yd)
    np.testing.assert_allclose(Cy @ z, yd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(d["N_z"] @ yd, z, rtol=1e-8, atol=1e-12)


def test_logged_feedforward_is_F_times_the_references():
    q = 4
    F_oracle = _oracle_F(q)[0]
    log = run_scenario(LQR, [f"run.controller_every={q}", "run.t_final_s=0.5"], figures=False).log
    refs = np.vstack([log["p_radps_ref"].to_numpy(), log["r_radps_ref"].to_numpy()])
    ff = np.vstack([log["aileron_u_ff_rad"].to_numpy(), log["rudder_u_ff_rad"].to_numpy()])
    # ff = F y_d at each controller step and held: the references are held too, so every row holds it
    expected = F_oracle @ refs
    assert np.abs(refs[0]).max() > 10.0                       # the roll step of 20 is well under way
    np.testing.assert_allclose(ff, expected, rtol=0, atol=1e-8 * np.abs(expected).max())
