"""The coupled-B MIMO law: reduction to the SISO law, B_hat construction, conditioning, targets.

Oracles: the SISO law (a second implementation of the same equations, written
per channel with scalars), the closed form of the elementwise square roots,
the issue's targets (numbers written here), and the divergence of the
printed memory term.
"""
import math

import numpy as np
import pytest

from conftest import THESIS
from flightmfsmc.actuators import Actuator
from flightmfsmc.commands import FirstOrderFilter, NoFilter, Reference, SignalSum, Sine, Step
from flightmfsmc.controllers.mfsmc import MfsmcSiso
from flightmfsmc.controllers.mfsmc_mimo import MfsmcMimo, MimoMfsmcLaw, bhat_beta
from flightmfsmc.errors import ScenarioError
from flightmfsmc.plants.examples import Example331, Example333, InputGain
from flightmfsmc.runner import run_scenario
from flightmfsmc.scenario import build, load
from flightmfsmc.simulation import Channel, simulate

DT = 0.001


def _siso_vs_mimo(order, memory, boundary_layer):
    b, gu, gl, bu0, bl0 = 2.0, 0.2, 0.1, 2.6, 1.4
    # SISO: beta = sqrt((1+gu)/(1-gl)) must equal beta0 = sqrt(bu0/bl0) for phi(0) to agree
    bu0 = bl0 * (1 + gu) / (1 - gl)
    g0 = math.sqrt(bu0 * bl0)
    params = dict(order=order, lam=5.0, eta=0.3, sigma_u=0.2, g_upp=gu, g_low=gl, b_upp0=bu0, b_low0=bl0,
                  memory=memory, boundary_layer=boundary_layer, phi_const=0.2, estimator=False)
    if order == 2:
        plant_cls, sig = Example331, dict(y="x_nd", ydot="xdot_ndps", yddot="xddot_ndps2")
        ref = lambda: Reference(SignalSum([Sine(1.0, math.pi / 2)]), NoFilter(DT))  # noqa: E731
    else:
        plant_cls, sig = Example333, dict(y="x_ndps", ydot="xdot_ndps2", yddot=None)
        ref = lambda: Reference(SignalSum([Step(1.0)]), FirstOrderFilter(1.0, 0.3, DT))  # noqa: E731
    plant = plant_cls(DT, [InputGain(value=b)], [0.0] * len(plant_cls.state_names))
    meas = list(plant.output_names) + list(plant.input_names)
    ch = dict(name="c", input="u_nd", **sig)
    siso = MfsmcSiso(DT, [dict(ch, params=params)], meas)
    law = MimoMfsmcLaw(DT, [[(1 + gu) * g0]], [[(1 - gl) * g0]], order=order, lam=5.0, eta=0.3, sigma_u=0.2,
                       memory=memory, boundary_layer=boundary_layer, phi_const=0.2)
    mimo = MfsmcMimo(DT, [ch], meas, law)
    logs = []
    for ctrl in (siso, mimo):
        chan = Channel("c", ref(), "u_nd", sig["y"], sig["ydot"], sig["yddot"])
        logs.append(simulate(plant_cls(DT, [InputGain(value=b)], [0.0] * len(plant_cls.state_names)),
                             [Actuator(DT, 0.1)], ctrl, [chan], 3.0).log)
    return logs


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("memory", ["actuator1", "command1", "actuator2"])
@pytest.mark.parametrize("boundary_layer", ["varying", "constant"])
def test_mimo_with_one_channel_reproduces_the_siso_law(order, memory, boundary_layer):
    siso, mimo = _siso_vs_mimo(order, memory, boundary_layer)
    # same length: both complete, or both stop at the same step (command1 with a constant layer diverges
    # here, as found for command1 with an actuator lag)
    assert len(siso) == len(mimo) > 900
    # compare while the loop is bounded (|u| < 1e3): the same equations summed in another order differ
    # by round-off only, 1e-12 of the largest value
    rows = np.flatnonzero(np.abs(siso["u_nd_cmd"].to_numpy()) >= 1e3)
    n = rows[0] if rows.size else len(siso)
    assert n > 400
    for col in ("u_nd_cmd", "c_s_", "c_phi_", "c_Kbar_"):
        a = next(c for c in siso.columns if c.startswith(col))
        x, y = siso[a].to_numpy()[:n], mimo[a].to_numpy()[:n]
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12 * max(1.0, np.abs(x).max()))


def test_bhat_and_beta_are_the_elementwise_roots_and_lose_signs():
    Bu, Bl = [[7.0, -5.0], [3.0, 4.0]], [[5.0, -3.0], [1.0, 2.0]]
    Bhat, beta = bhat_beta(Bu, Bl)
    np.testing.assert_allclose(Bhat, [[math.sqrt(35), math.sqrt(15)], [math.sqrt(3), math.sqrt(8)]], rtol=1e-15)
    np.testing.assert_allclose(beta, [[math.sqrt(7 / 5), math.sqrt(5 / 3)], [math.sqrt(3), math.sqrt(2)]],
                               rtol=1e-15)
    Bhat_s, _ = bhat_beta(Bu, Bl, sign_preserving=True)
    assert Bhat_s[0, 1] == -math.sqrt(15)


def test_initial_boundary_layer_is_3_210():
    Bu, Bl = np.array([[7.0, 5.0], [3.0, 4.0]]), np.array([[5.0, 3.0], [1.0, 2.0]])
    law = MimoMfsmcLaw(DT, Bu, Bl, order=2, lam=[20.0, 10.0], eta=[4.0, 2.0])
    beta = np.sqrt(Bu / Bl)
    expected = np.diag(beta) / np.array([20.0, 10.0]) * (beta @ np.array([4.0, 2.0]))
    np.testing.assert_allclose(law.phi, expected, rtol=1e-14)


@pytest.mark.parametrize("Bu,Bl", [([[2.0, 4.0], [1.0, 2.0]], [[2.0, 4.0], [1.0, 2.0]]),          # singular
                                   ([[1.0, 1.0], [1.0, 1.0 + 1e-10]], [[1.0, 1.0], [1.0, 1.0 + 1e-10]])])
def test_singular_or_ill_conditioned_bhat_is_rejected(Bu, Bl):
    with pytest.raises(ValueError, match="condition number"):
        MimoMfsmcLaw(DT, Bu, Bl)


def test_singular_bhat_in_a_scenario_names_the_file_and_the_condition_number():
    path = THESIS / "3_3_6_roll.toml"
    cfg, _ = load(path, ["controller.B_upp=[[1.0, 2.0], [2.0, 4.0]]", "controller.B_low=[[1.0, 2.0], [2.0, 4.0]]"])
    with pytest.raises(ScenarioError, match=r"3_3_6_roll\.toml.*condition number"):
        build(cfg, path)


def test_bounds_of_opposite_sign_are_rejected():
    with pytest.raises(ValueError, match="one sign"):
        bhat_beta([[1.0, 1.0], [1.0, 1.0]], [[1.0, -1.0], [1.0, 1.0]])


# issue targets: max_error_pct on both channels, and chatter index
MIMO_TARGETS = [("3_3_5_const_bl.toml", 1.0), ("3_3_5_var_bl.toml", 1.0), ("3_3_6_roll.toml", 1.0),
                ("3_3_6_yaw.toml", 1.0)]


@pytest.mark.parametrize("name,target", MIMO_TARGETS)
def test_mimo_scenarios_track_within_target(name, target):
    s = run_scenario(THESIS / name).summary
    assert s["status"] == "ok", s["reason"]
    assert set(s["channels"]) and len(s["channels"]) == 2
    for out, m in s["channels"].items():
        assert m["max_error_pct"] <= target, (out, m["max_error_pct"])
        assert m["chatter_index"] <= 1.5, (out, m["chatter_index"])


@pytest.mark.parametrize("name", ["3_3_5_const_bl_as_printed.toml", "3_3_6_roll_as_printed.toml"])
def test_printed_mimo_memory_term_diverges(name):
    s = run_scenario(THESIS / name, ["run.t_final_s=1.0"]).summary
    assert s["status"] == "stopped" and 0.0 < s["t_stop_s"] < 1.0


def _oracle(Bu, Bl, lam, eta, sigma, order, memory, beta_mode, samples, dt=DT):
    """The MIMO law in numpy matrix form (3.205-3.210), written here independently."""
    Bu, Bl, lam, eta = (np.asarray(v, float) for v in (Bu, Bl, lam, eta))
    Bhat, beta = np.sqrt(Bu * Bl), np.sqrt(Bu / Bl)
    if beta_mode == "per_channel":
        b = beta.max(axis=1)
        Beta, A1, AS = np.diag(b), np.diag(np.abs(b - 1)), np.diag(np.abs(b * (1 + sigma) - 1))
    else:
        Beta, A1, AS = beta, np.abs(beta - 1), np.abs(beta * (1 + sigma) - 1)
    bii = np.diag(Beta)
    phi = bii / lam * (Beta @ eta)                  # 3.210
    eint, dprev, u1, u2 = np.zeros(2), None, np.zeros(2), np.zeros(2)
    out = []
    for y, yd1, yd2, d, r0, r1, r2 in samples:
        if order == 1:
            e0, e1, e2 = eint, y - r0, yd1 - r1
        else:
            e0, e1, e2 = y - r0, yd1 - r1, yd2 - r2
        s = e1 + lam * e0
        if memory.startswith("actuator"):
            m2, m1 = d, (d if dprev is None else dprev)
            dprev = d
        else:
            m2, m1 = u1, u2
        eps = Bhat @ (m2 - m1)
        K = A1 @ np.abs(e2) + A1 @ np.abs(lam * e1) + AS @ np.abs(eps) + Beta @ eta     # 3.206
        Kd = AS @ np.abs(eps) + Beta @ eta                                              # 3.207
        up = Kd >= lam * phi / bii
        phidot = np.where(up, bii * Kd - lam * phi, Kd / bii - lam * phi / bii ** 2)
        Kbar = np.where(up, K - phidot / bii, K - bii * phidot)
        mem = 2 * m2 - m1 if memory.endswith("2") else m2
        u = np.linalg.solve(Bhat, -e2 - lam * e1 - Kbar * np.clip(s / phi, -1, 1)) + mem   # 3.205
        out.append(u)
        phi = phi + dt * phidot
        eint = eint + dt * e1
        u2, u1 = u1, u
    return np.array(out)


@pytest.mark.parametrize("beta_mode", ["matrix", "per_channel"])
@pytest.mark.parametrize("order,memory", [(1, "actuator1"), (2, "actuator2"), (2, "command1"), (1, "command2")])
def test_two_channel_law_matches_an_independent_matrix_implementation(beta_mode, order, memory):
    Bu, Bl = [[7.0, 5.0], [3.0, 4.0]], [[5.0, 3.0], [1.0, 2.0]]
    lam, eta = [20.0, 10.0], [4.0, 1.5]
    rng = np.random.default_rng(11)
    # open-loop samples (no plant): each argument drawn at random, so every term and both branches act
    samples = [tuple(rng.normal(scale=sc, size=2) for sc in (0.2, 1.0, 5.0, 0.3, 0.2, 1.0, 5.0))
               for _ in range(400)]
    law = MimoMfsmcLaw(DT, Bu, Bl, order=order, lam=lam, eta=eta, sigma_u=0.2, memory=memory, beta_mode=beta_mode)
    got = np.array([law.update(*(list(a) for a in smp)) for smp in samples])
    want = _oracle(Bu, Bl, lam, eta, 0.2, order, memory, beta_mode, samples)
    # one step's rounding (a 2x2 solve against an explicit inverse, other summation order), relative
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    assert not np.allclose(got[:, 0], got[:, 1])   # the channels differ: no accidental symmetry


def test_second_order_mimo_identifies_on_the_acceleration():
    s = run_scenario(THESIS / "3_3_5_const_bl.toml", ["run.t_final_s=2.0", "controller.identification.enabled=true",
                     'controller.identification.states=["x1_nd", "x1dot_ndps", "x2_nd", "x2dot_ndps"]']).summary
    # B(t) = B0 + sin(3t) varies and the plant is nonlinear: the online B_hat must still let the law track
    assert s["status"] == "ok", s["reason"]
    assert all(m["max_error_pct"] <= 1.0 for m in s["channels"].values()), s["channels"]
