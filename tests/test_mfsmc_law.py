"""The SISO MFSMC law against a hand-built linear closed loop, and the stability finding of the memory readings.

Inside a constant boundary layer, with beta = 1 (g_upp = g_low = 0) and
sigma_u = 0, the second-order law is linear:
u = (-e2 - lambda e1 - (eta/phi) s)/b_hat + memory.  On the plant xddot = b d
with a first-order actuator and exact ZOH, one step is z[k+1] = T z[k] with
z = [x, v, d, u[k-1], u[k-2], d[k-1]].  T is written out here by hand from the
equations as the project implements them (README, "The method"), independently of the package.
"""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from flightmfsmc.actuators import Actuator
from flightmfsmc.commands import NoFilter, Reference, SignalSum
from flightmfsmc.controllers.mfsmc import MfsmcSiso, SisoMfsmcLaw
from flightmfsmc.plants.linear import LinearPlant
from flightmfsmc.simulation import Channel, simulate

DT, LAM, ETA, PHI = 0.001, 5.0, 0.1, 0.1


def loop_matrix(reading, tau, b, b_hat):
    Ad_Bd = expm(np.array([[0, 1, 0], [0, 0, b], [0, 0, 0]], dtype=float) * DT)
    Ad, Bd = Ad_Bd[:2, :2], Ad_Bd[:2, 2]
    alpha = 1.0 if tau == 0 else 1 - math.exp(-DT / tau)
    ks = ETA / PHI
    u = np.zeros(6)
    u[0] = -ks * LAM / b_hat               # -(eta/phi) lambda x
    u[1] = -(LAM + ks) / b_hat             # -(lambda + eta/phi) v
    u[2] = -b / b_hat                      # -e2 = -b d[k]
    u += {"command2": [0, 0, 0, 2, -1, 0], "command1": [0, 0, 0, 1, 0, 0],
          "actuator2": [0, 0, 2, 0, 0, -1], "actuator1": [0, 0, 1, 0, 0, 0]}[reading]
    d_next = alpha * u
    d_next[2] += 1 - alpha
    T = np.zeros((6, 6))
    T[0:2] = np.outer(Bd, d_next)
    T[0:2, 0:2] += Ad
    T[2] = d_next
    T[3] = u
    T[4, 3] = 1.0
    T[5, 2] = 1.0
    return T


def run_package(reading, tau, b, b_hat, n, x0):
    plant = LinearPlant([[0, 1], [0, 0]], [[0], [b]], [[1, 0], [0, 1], [0, 0]], [[0], [0], [b]], DT,
                        ["x_m", "v_mps"], ["d_rad"], ["x_m", "v_mps", "a_mps2"], x0=[x0, 0.0])
    params = dict(order=2, lam=LAM, eta=ETA, sigma_u=0.0, g_upp=0.0, g_low=0.0, b_upp0=b_hat, b_low0=b_hat,
                  memory=reading, boundary_layer="constant", phi_const=PHI, estimator=False)
    ctrl = MfsmcSiso(DT, [dict(name="c", y="x_m", ydot="v_mps", yddot="a_mps2", input="d_rad", params=params)],
                     ["x_m", "v_mps", "a_mps2", "d_rad"])
    ch = Channel("c", Reference(SignalSum([]), NoFilter(DT)), "d_rad", "x_m", "v_mps", "a_mps2")
    return simulate(plant, [Actuator(DT, tau)], ctrl, [ch], n * DT).log


@pytest.mark.parametrize("reading", ["command2", "command1", "actuator2", "actuator1"])
@pytest.mark.parametrize("tau,b,b_hat", [(0.1, 3.0, 2.2), (0.0, 1.0, 1.0), (0.05, 2.0, 3.0)])
def test_law_equals_hand_built_linear_loop(reading, tau, b, b_hat):
    n, x0 = 400, 1e-6
    log = run_package(reading, tau, b, b_hat, n, x0)
    T = loop_matrix(reading, tau, b, b_hat)
    z = np.array([x0, 0, 0, 0, 0, 0], dtype=float)
    xs = []
    for _ in range(len(log)):
        xs.append(z[0])
        z = T @ z
    inside = (log["c_inside_layer_flag"] > 0.5).to_numpy()
    # the law is linear only inside the layer: compare up to the first sample outside it
    m = len(inside) if inside.all() else int(np.argmin(inside))
    assert m >= 100
    x = log["x_m"].to_numpy()[:m]
    xs = np.array(xs[:m])
    # same arithmetic in another order: agreement to round-off relative to the largest |x|
    scale = max(np.abs(xs).max(), np.abs(x).max())
    np.testing.assert_allclose(x, xs, rtol=0, atol=1e-9 * scale)


def test_spectral_radius_finding_of_the_spec():
    """The printed memory term is unstable with and without lag; the actuator1 reading is not."""
    rho = {(r, tau): max(abs(np.linalg.eigvals(loop_matrix(r, tau, 1.0, 1.0))))
           for r in ("command2", "command1", "actuator2", "actuator1") for tau in (0.05, 0.08, 0.1, 0.0)}
    for tau in (0.05, 0.08, 0.1):
        assert 1.09 <= rho[("command2", tau)] <= 1.17  # spec: 1.09-1.17 per step for tau = 0.05-0.1 s
        assert rho[("actuator1", tau)] < 1.0
        assert rho[("actuator2", tau)] < 1.0
    assert rho[("command2", 0.0)] > 1.0 and rho[("actuator2", 0.0)] > 1.0  # no lag: printed law again
    assert rho[("actuator1", 0.0)] < 1.0


@pytest.mark.parametrize("g,branch", [(0.1, "thin"), (0.3, "thick")])
def test_varying_boundary_layer_initial_value_and_branches(g, branch):
    """phi(0) = beta0^2 eta / lambda (3.153); the branch test as derived in 3.139-3.146."""
    lam, eta = 5.0, 0.5
    law = SisoMfsmcLaw(DT, order=1, lam=lam, eta=eta, g_upp=g, g_low=g, b_upp0=43.8, b_low0=29.2,
                       estimator=False)
    beta0 = math.sqrt(43.8 / 29.2)
    assert law.phi == pytest.approx(beta0 ** 2 * eta / lam, rel=1e-15)
    law.update(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s, sdot, phi, phidot, K, Kbar, b_hat, *_ = law.diag
    beta = math.sqrt((1 + g) / (1 - g))
    Kd = beta * eta  # eps_hat = 0 at rest
    if branch == "thick":  # beta > beta0: K_d >= lambda phi / beta
        assert Kd >= lam * phi / beta
        assert phidot == pytest.approx(beta * Kd - lam * phi, rel=1e-14)
        assert Kbar == pytest.approx(K - phidot / beta, rel=1e-14)
    else:
        assert Kd < lam * phi / beta
        assert phidot == pytest.approx(Kd / beta - lam * phi / beta ** 2, rel=1e-14)
        assert Kbar == pytest.approx(K - beta * phidot, rel=1e-14)
    assert b_hat == pytest.approx(math.sqrt(43.8 * 29.2) * math.sqrt((1 + g) * (1 - g)), rel=1e-15)


def test_thesis_estimator_update_matches_equations():
    law = SisoMfsmcLaw(DT, order=1, lam=5.0, eta=0.1, g_upp=0.1, g_low=0.1, b_upp0=2.0, b_low0=2.0,
                       estimator=True, estimator_sign="printed", P0=5.0, lambda0=2.0, k0=500.0)
    g0, P0 = law.g_hat, law.P
    law.update(0.3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # e1 = 0.3, e2 = 1.0, e0 = 0
    s, sdot, phi, phidot = law.diag[:4]
    e_l = (phidot - 0.1) * abs(s) - s * sdot                          # 3.232
    assert law.g_hat == pytest.approx(g0 - DT * P0 * abs(s) * e_l, rel=1e-15)   # printed sign
    lam_f = 2.0 * (1 - P0 / 500.0)                                     # 3.236
    assert law.P == pytest.approx(P0 + DT * (lam_f * P0 - P0 ** 2 * s ** 2), rel=1e-15)


@pytest.mark.parametrize("kw,msg", [
    (dict(memory="command3"), "memory must be one of"),
    (dict(order=3), "order must be 1 or 2"),
    (dict(b_upp0=1.0, b_low0=-1.0), "one sign"),
    (dict(P0=600.0, k0=500.0), r"\|P0\| <= k0"),
    (dict(lam=0.0), "lambda must be positive"),
])
def test_law_validation(kw, msg):
    with pytest.raises(ValueError, match=msg):
        SisoMfsmcLaw(DT, **kw)
