"""The compiled baseline law steps (flightmfsmc.kernels.pid, .smc, .lqr, .indi) against the code they replaced.

Oracles: ``OldPidLaw``, ``OldSmcLaw``, ``OldLqrUpdate`` and ``OldIndiUpdate``, the plain-Python
``PidLaw.update``, ``SmcLaw.update``, ``LqrController.update`` and ``IndiController.update`` before
the kernels (constants, ``reset`` and ``update`` verbatim; LQR on random gains, INDI with
``B_hat`` changed between steps).  The kernels do the same float
operations in the same order, so commands, diagnostics and state must be equal bit for bit
(tolerance: none) over random samples that saturate the command both ways, clamp and release the
integrator, and cross the boundary layer.  The closed-form PID and SMC oracles (integrator ramps,
clamping, the SMC's sliding condition) are in ``tests/test_oracles_pid_faults.py`` and
``tests/test_baselines.py``.
"""
import math

import numpy as np
import pytest

from conftest import closed_form_inverse, float_bits
from flightmfsmc.controllers.pid import PidLaw
from flightmfsmc.controllers.smc import SmcLaw

DT = 0.001


class OldPidLaw:
    """``PidLaw`` before the kernel (no validation)."""

    def __init__(self, dt, K_p, K_i, K_d=0.0, T_f=0.01, b=1.0, feedforward=False, limit=math.inf, anti_windup=True):
        self.dt, self.K_p, self.K_i, self.K_d, self.T_f = float(dt), float(K_p), float(K_i), float(K_d), float(T_f)
        self.b, self.feedforward = float(b), bool(feedforward)
        self.limit, self.anti_windup = float(limit), bool(anti_windup)
        self.I, self.D, self.y_prev, self.diag = 0.0, 0.0, None, [0.0] * 6

    def update(self, y, yd, ydotd):
        e = yd - y
        dt = self.dt
        if self.K_d != 0.0:
            dy = 0.0 if self.y_prev is None else y - self.y_prev
            self.D = (self.T_f * self.D - self.K_d * dy) / (self.T_f + dt)
        self.y_prev = y
        P = self.K_p * e
        ff = ydotd / self.b if self.feedforward else 0.0
        raw = P + self.I + self.D + ff
        lim = self.limit
        u = lim if raw > lim else (-lim if raw < -lim else raw)
        clamped = raw != u and self.anti_windup and (raw > 0) == (self.K_i * e > 0)
        self.diag = [-e, self.I, P, self.D, ff, 1.0 if clamped else 0.0]
        if not clamped:
            self.I += self.K_i * dt * e
        return u


class OldSmcLaw:
    """``SmcLaw`` before the kernel (no validation)."""

    def __init__(self, dt, f, lam=5.0, eta=1.0, F=0.0, b_uncertainty=0.0, phi=0.1, switching="sat"):
        self.dt, self.f = float(dt), [float(v) for v in f]
        self.lam, self.eta, self.F, self.phi = float(lam), float(eta), float(F), float(phi)
        self.beta = 1.0 / (1.0 - b_uncertainty)
        self.use_sign = switching == "sign"
        self.e_int, self.diag = 0.0, [0.0] * 9

    def update(self, y, ydot, x, yd, ydotd, dist=0.0):
        lam = self.lam
        e = y - yd
        s = e + lam * self.e_int
        sdot = ydot - ydotd + lam * e
        f_hat = sum(c * v for c, v in zip(self.f, x))
        v = ydotd - f_hat - lam * e
        beta = self.beta
        K = beta * (self.F + self.eta) + (beta - 1.0) * abs(v - dist)
        phi = self.phi
        if self.use_sign:
            sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        else:
            sw = max(-1.0, min(1.0, s / phi))
        a_s = abs(s)
        ok = 1.0 if s * sdot <= -self.eta * a_s else 0.0
        self.diag = [e, self.e_int, s, sdot, phi, K, f_hat, ok, 1.0 if a_s < phi else 0.0]
        self.e_int += self.dt * e
        return v - K * sw


PID_CASES = [dict(K_p=2.0, K_i=8.0),
             dict(K_p=-1.5, K_i=-20.0, K_d=0.3, T_f=0.02, b=-4.0, feedforward=True, limit=0.4),
             dict(K_p=3.0, K_i=50.0, K_d=-0.1, limit=0.2, anti_windup=False),
             dict(K_p=0.5, K_i=0.0, feedforward=True, b=2.5, limit=0.05)]


@pytest.mark.parametrize("kw", PID_CASES)
def test_pid_kernel_bit_identical_to_the_code_before_it(kw):
    new, old = PidLaw(DT, **kw), OldPidLaw(DT, **kw)
    rng = np.random.default_rng(3)
    clamped = set()
    for k, (y, yd, ydd) in enumerate(rng.normal(scale=(0.2, 0.3, 2.0), size=(800, 3))):
        yd = yd + (1.0 if k < 400 else -1.0)           # long one-signed errors: the integrator clamps
        assert float_bits([new.update(y, yd, ydd)]) == float_bits([old.update(y, yd, ydd)]), k
        assert float_bits(new.diag) == float_bits(old.diag), k
        assert float_bits([new.I, new.D, new.y_prev]) == float_bits([old.I, old.D, old.y_prev]), k
        clamped.add(old.diag[5])
    if kw.get("limit", math.inf) < 1.0 and kw.get("anti_windup", True) and kw["K_i"] != 0.0:
        assert clamped == {0.0, 1.0}                   # both the clamped and the free integrator ran


SMC_CASES = [dict(f=[-1.2, 0.4], lam=5.0, eta=1.0),
             dict(f=[0.3, -2.0, 0.7], lam=12.0, eta=0.5, F=2.0, b_uncertainty=0.4, phi=0.02),
             dict(f=[], lam=3.0, eta=2.0, switching="sign"),
             dict(f=[1.0], lam=8.0, eta=0.0, b_uncertainty=0.9, phi=1e-3)]


@pytest.mark.parametrize("kw", SMC_CASES)
def test_smc_kernel_bit_identical_to_the_code_before_it(kw):
    new, old = SmcLaw(DT, **kw), OldSmcLaw(DT, **kw)
    rng = np.random.default_rng(4)
    inside = set()
    n = len(kw["f"])
    for k in range(800):
        y, ydot, yd, ydotd, dist = rng.normal(scale=(0.05, 1.0, 0.05, 1.0, 3.0))
        x = list(rng.normal(size=n))
        assert float_bits([new.update(y, ydot, x, yd, ydotd, dist)]) == float_bits([old.update(y, ydot, x, yd, ydotd, dist)]), k
        assert float_bits(new.diag) == float_bits(old.diag), k
        assert float_bits([new.e_int]) == float_bits([old.e_int]), k
        inside.add(old.diag[8])
    assert inside == {0.0, 1.0}                        # inside and outside the boundary layer
    new.reset()
    assert new.e_int == 0.0 and new.diag == [0.0] * 9


# ---------------------------------------------------------------- LQR and INDI (controller level)
class OldLqrUpdate:
    """``LqrController.update`` before the kernel, on the controller's gains as lists."""

    def __init__(self, ctrl):
        self.Kz, self.Ki, self.F = ctrl.Kz.tolist(), ctrl.Ki.tolist(), ctrl.F.tolist()
        self.iz, self.iy, self.m, self.dt, self.b_design = ctrl.iz, ctrl.iy, ctrl.m, ctrl.dt, ctrl.b_design
        self.xi, self._diag = [0.0] * self.m, []

    def update(self, y, r):
        rm = range(self.m)
        z = [y[i] for i in self.iz]
        e = [y[self.iy[i]] - r[i][0] for i in rm]
        xi = self.xi
        u, diag = [], []
        for i in rm:
            ff = sum(f * c[0] for f, c in zip(self.F[i], r))
            ui = ff - sum(k * v for k, v in zip(self.Kz[i], z)) - sum(k * v for k, v in zip(self.Ki[i], xi))
            u.append(ui)
            diag += [e[i], xi[i], ff, self.b_design[i]]
        self._diag = diag
        self.xi = [xi[i] + self.dt * e[i] for i in rm]
        return u

    def diagnostics(self):
        return list(self._diag)


class OldIndiUpdate:
    """``IndiController.update`` before the kernel (fixed ``B_hat``, no dither), on the controller's constants."""

    def __init__(self, ctrl, B_hat):
        self.c = ctrl                       # its constants only (gains, indices, dt); B_hat is the oracle's own
        self.e_int = [0.0] * ctrl.m
        self.set_B_hat(B_hat)

    def set_B_hat(self, B):
        B = np.asarray(B, dtype=float)
        self.B_hat = B.tolist()
        self.B_inv = closed_form_inverse(self.B_hat)    # since: the 2 x 2 inverse in closed form (numpy's before)

    def diagnostics(self):
        return list(self._diag)

    def update(self, y, r):
        c = self.c
        rm = range(c.m)
        d = [y[i] for i in c.iu]
        ydot = [y[i] for i in c.iyd]
        e = [y[c.iy[i]] - r[i][0] for i in rm]
        ei = self.e_int
        nu = [r[i][1] - c.K_p[i] * e[i] - c.K_i[i] * ei[i] for i in rm]
        dn = [nu[i] - ydot[i] for i in rm]
        Binv = self.B_inv
        u = [d[i] + sum(Binv[i][j] * dn[j] for j in rm) for i in rm]
        B = self.B_hat
        diag = []
        for i in rm:
            diag += [e[i], ei[i], nu[i], B[i][i]]
        diag += [v for row in B for v in row]
        self._diag = diag
        self.e_int = [ei[i] + c.dt * e[i] for i in rm]
        return u


MEAS = ["p_radps", "r_radps", "pdot_radps2", "rdot_radps2", "da_rad", "dr_rad", "beta_rad", "phi_rad"]
SPECS = [dict(name="aileron", y="p_radps", ydot="pdot_radps2", input="da_rad"),
         dict(name="rudder", y="r_radps", ydot="rdot_radps2", input="dr_rad")]


def test_lqr_kernel_bit_identical_to_the_code_before_it():
    from flightmfsmc.controllers.lqr import LqrController

    rng = np.random.default_rng(6)
    design = {"K_z": rng.normal(size=(2, 5)), "K_i": rng.normal(size=(2, 2)), "F": rng.normal(size=(2, 2))}
    ctrl = LqrController(DT, SPECS, MEAS, design, ["beta_rad", "p_radps", "r_radps", "phi_rad", "da_rad"], [3.0, -1.5])
    old = OldLqrUpdate(ctrl)
    for k in range(500):
        y = list(rng.normal(size=len(MEAS)))
        r = [list(rng.normal(size=3)) for _ in range(2)]
        assert float_bits(ctrl.update(y, r)) == float_bits(old.update(y, r)), k
        assert float_bits(ctrl.diagnostics()) == float_bits(old.diagnostics()), k
        assert float_bits(ctrl.xi) == float_bits(old.xi), k
    ctrl.reset()
    assert ctrl.xi == [0.0, 0.0] and ctrl.diagnostics() == [0.0] * 8


def test_indi_kernel_bit_identical_to_the_code_before_it():
    from flightmfsmc.controllers.indi import IndiController

    rng = np.random.default_rng(7)
    B0 = [[20.0, -3.0], [1.5, -8.0]]
    ctrl = IndiController(DT, SPECS, MEAS, B0, [8.8, 5.0], [29.0, 3.0])
    old = OldIndiUpdate(ctrl, B0)
    for k in range(500):
        if k == 250:                      # B_hat from an online source, between steps
            ctrl.set_B_hat([[18.0, -2.0], [1.0, -9.0]])
            old.set_B_hat([[18.0, -2.0], [1.0, -9.0]])
        y = list(rng.normal(size=len(MEAS)))
        r = [list(rng.normal(size=3)) for _ in range(2)]
        assert float_bits(ctrl.update(y, r)) == float_bits(old.update(y, r)), k
        assert float_bits(ctrl.diagnostics()) == float_bits(old.diagnostics()), k
        assert float_bits(ctrl.e_int) == float_bits(old.e_int), k


def test_pid_feedforward_refuses_a_zero_effectiveness():
    """The old code raised ZeroDivisionError on ydot_d / b at the first step; the kernel would return inf
    (numpy's error model), so the law refuses b = 0 with the feedforward when it is built."""
    with pytest.raises(ZeroDivisionError):
        OldPidLaw(DT, 1.0, 1.0, b=0.0, feedforward=True).update(0.0, 0.1, 0.2)
    with pytest.raises(ValueError, match="feedforward"):
        PidLaw(DT, 1.0, 1.0, b=0.0, feedforward=True)
    assert PidLaw(DT, 1.0, 1.0, b=0.0, feedforward=False).update(0.0, 0.1, 0.2) == pytest.approx(0.1)
