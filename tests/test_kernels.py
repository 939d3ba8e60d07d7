"""The compiled kernels against the code they replaced, scipy, and themselves without JIT.

Oracles:

* :class:`OldLaw`, :func:`old_actuator_step`, :func:`old_affine` and the filter loops below are the
  pure-Python implementations of the SISO MFSMC law, the actuator, the linear plant's unrolled
  affine maps and the command filters as they were before the kernels (copied from the commit
  before ``flightmfsmc/kernels`` existed).  The wrappers must reproduce them bit for bit on random
  inputs for every variant of the law (orders, memory readings, boundary layers, switching, the
  thesis estimator with both signs, the three inside-layer modes and both forgetting laws).
* ``scipy.signal.cont2discrete`` / ``dlsim`` for the linear plant and ``scipy.signal.lfilter`` for
  the first-order filter (another implementation of the same recursions): 1e-12 relative.
* The same kernels run as plain Python (``NUMBA_DISABLE_JIT=1``, in a subprocess): bit for bit
  equal to the compiled ones (the MIMO law step included), and the law tests pass there.
"""
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from flightmfsmc.actuators import Actuator
from flightmfsmc.commands import FirstOrderFilter, SecondOrderFilter
from flightmfsmc.controllers.mfsmc import INSIDE_LAYER, SisoMfsmcLaw
from flightmfsmc.plants.linear import LinearPlant

ROOT = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- the code before the kernels
class OldLaw:
    """``SisoMfsmcLaw`` before the kernels: constants, ``reset`` and ``update`` verbatim."""

    def __init__(self, dt, order=1, lam=5.0, eta=0.1, sigma_u=0.2, g_upp=0.1, g_low=0.1,
                 b_upp0=1.0, b_low0=1.0, memory="actuator1", boundary_layer="varying",
                 phi_const=0.1, switching="sat", estimator=True, estimator_sign="printed",
                 inside_layer="as_is", P0=5.0, lambda0=2.0, k0=500.0, forgetting="bounded"):
        self.dt = float(dt)
        self.order, self.lam, self.eta, self.sigma_u = order, float(lam), float(eta), float(sigma_u)
        self.g_upp, self.g_low = float(g_upp), float(g_low)
        self.b_upp0, self.b_low0 = float(b_upp0), float(b_low0)
        self.memory = memory
        self.varying_bl = boundary_layer == "varying"
        self.phi_const = float(phi_const)
        self.use_sign = switching == "sign"
        self.estimator = bool(estimator)
        self.est_sign = -1.0 if estimator_sign == "printed" else 1.0
        self.inside_layer = inside_layer
        self.P0, self.lambda0, self.k0 = float(P0), float(lambda0), float(k0)
        self.bounded_forgetting = forgetting == "bounded"
        # running beta = sqrt(b_upp/b_low) = sqrt((1+g_upp)/(1-g_low)) is constant
        self.beta = math.sqrt((1.0 + g_upp) / (1.0 - g_low))
        # b_hat = sqrt(b_upp b_low) = g_hat sqrt((1+g_upp)(1-g_low))
        self.c_b = math.sqrt((1.0 + g_upp) * (1.0 - g_low))
        self.double_memory = memory in ("command2", "actuator2")
        self.use_actuator = memory.startswith("actuator")
        # constants of update(), unpacked once per step (attribute loads dominate its cost)
        self._const = (self.lam, self.dt, self.beta, self.c_b, abs(self.beta * (1.0 + self.sigma_u) - 1.0),
                       abs(self.beta - 1.0), self.beta * self.eta, self.eta, order == 1, self.use_actuator,
                       self.double_memory, self.varying_bl, self.use_sign, self.estimator, self.est_sign,
                       INSIDE_LAYER.index(inside_layer), self.lambda0, self.k0, self.bounded_forgetting)
        self.reset()


    def reset(self):
        """Recreate all state: integral, memory, boundary layer, estimator."""
        g0 = math.copysign(math.sqrt(self.b_upp0 * self.b_low0), self.b_upp0)
        beta0 = math.sqrt(self.b_upp0 / self.b_low0)
        self.g_hat = g0
        self.P = self.P0
        self.e_int = 0.0
        self.m1 = self.m2 = 0.0
        self.d_prev = None
        # 3.153 with K_d(0) = beta0 eta (appendix Kd0 = gammaD*N, phi0 = gammaD*Kd0/lambda)
        self.phi = beta0 * beta0 * self.eta / self.lam if self.varying_bl else self.phi_const
        self.diag = [0.0] * 13

    def update(self, y, ydot, yddot, d, yd, ydotd, yddotd):
        """One step of the law.

        Parameters
        ----------
        y, ydot, yddot : float
            Measured output and its derivatives (``yddot`` used by order 2 only).
        d : float
            Applied actuator position now (used by the ``actuator`` readings).
        yd, ydotd, yddotd : float
            Desired output and derivatives.

        Returns
        -------
        float
            The actuator command ``u[k]``.
        """
        (lam, dt, beta, c_b, c_eps, c_beta1, beta_eta, eta, order1, use_act, double, varying, use_sign,
         estimate, est_sign, inside_mode, lambda0, k0, bounded) = self._const
        if order1:
            e1 = y - yd
            e0 = self.e_int
            e2 = ydot - ydotd
        else:
            e0 = y - yd
            e1 = ydot - ydotd
            e2 = yddot - yddotd
        s = e1 + lam * e0                      # 3.237 / 3.101
        sdot = e2 + lam * e1                   # 3.238 / 3.102
        if use_act:
            m2 = d
            m1 = d if self.d_prev is None else self.d_prev
            self.d_prev = d
        else:
            m1, m2 = self.m1, self.m2
        b_hat = self.g_hat * c_b
        eps_hat = b_hat * (m2 - m1)            # 3.99
        a_eps = c_eps * abs(eps_hat)           # |beta(1 + sigma_u) - 1| |eps_hat|
        K = c_beta1 * (abs(e2) + abs(lam * e1)) + a_eps + beta_eta   # 3.149
        Kd = a_eps + beta_eta                                        # 3.150 (beta_d = beta)
        phi = self.phi
        if varying:
            # branch test as derived in 3.139-3.146 (printed 3.151/3.152 swap it)
            if Kd >= lam * phi / beta:
                phidot = beta * Kd - lam * phi
                Kbar = K - phidot / beta
            else:
                phidot = Kd / beta - lam * phi / (beta * beta)
                Kbar = K - beta * phidot
        else:
            phidot = 0.0
            Kbar = K
        if use_sign:
            sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        else:
            sw = s / phi
            if sw > 1.0:
                sw = 1.0
            elif sw < -1.0:
                sw = -1.0
        memory = 2.0 * m2 - m1 if double else m2
        u = (-e2 - lam * e1 - Kbar * sw) / b_hat + memory                          # 3.148
        abs_s = abs(s)
        margin = (phidot - eta) * abs_s
        ok = 1.0 if s * sdot <= margin else 0.0                                   # 3.231
        inside = abs_s < phi
        P = self.P
        lam_f = lambda0 * (1.0 - abs(P) / k0) if bounded else lambda0
        self.diag = [s, sdot, phi, phidot, K, Kbar, b_hat, P, lam_f, ok, eps_hat, e0, 1.0 if inside else 0.0]
        if estimate:
            e_l = margin - s * sdot                                               # 3.232
            if inside and inside_mode:
                e_l = 0.0 if inside_mode == 1 else -e_l                           # 3.234 (negate)
            self.g_hat += est_sign * dt * P * abs_s * e_l                         # 3.230, W = |s| (3.235)
            self.P = P + dt * (lam_f * P - P * P * abs_s * abs_s)                 # 3.236
        self.phi = phi + dt * phidot
        if order1:
            self.e_int = e0 + dt * e1
        self.m1, self.m2 = m2, u
        return u


def old_actuator_step(self_d, u, alpha, ms, lim):
    d = self_d
    inc = alpha * (u - d)
    if inc > ms:
        inc = ms
    elif inc < -ms:
        inc = -ms
    d += inc
    if d > lim:
        d = lim
    elif d < -lim:
        d = -lim
    return d


def _affine_source(name, M, N):
    """Python source of ``name(x, d) -> M x + N d`` unrolled, exact zeros skipped."""
    lines = [f"def {name}(x, d):"]
    terms_all = []
    def term(v, ref):
        v = float(v)
        return ref if v == 1.0 else (f"-{ref}" if v == -1.0 else f"{v!r} * {ref}")

    for i in range(M.shape[0]):
        terms = [term(v, f"x[{j}]") for j, v in enumerate(M[i]) if v != 0.0]
        terms += [term(v, f"d[{j}]") for j, v in enumerate(N[i]) if v != 0.0]
        terms_all.append(" + ".join(terms) if terms else "0.0")
    lines.append("    return [" + ", ".join(terms_all) + "]")
    return "\n".join(lines)


def old_affine(M, N):
    namespace = {}
    exec(_affine_source("f", M, N), namespace)
    return namespace["f"]


def old_first_order_run(y, g, tau, a, b, u, udot):
    out = []
    for uk, udk in zip(u, udot):
        ydot = (g * uk - y) / tau
        out.append((y, ydot, (g * udk - ydot) / tau))
        y = a * y + b * uk
    return out, y


def old_second_order_run(y, ydot, wn, zeta, g, a, b, u):
    w2, c = wn * wn, 2.0 * zeta * wn
    a0, a1, a2, a3 = a
    b0, b1 = b
    out = []
    for uk in u:
        out.append((y, ydot, w2 * (g * uk - y) - c * ydot))
        y, ydot = a0 * y + a1 * ydot + b0 * uk, a2 * y + a3 * ydot + b1 * uk
    return out, (y, ydot)


def _bits(v):
    v = np.asarray(v, dtype=float)
    return np.where(np.isnan(v), 0, v.view(np.int64)).tolist(), np.isnan(v).tolist()


# ---------------------------------------------------------------- the law
VARIANTS = [dict(order=o, memory=m, boundary_layer=bl, switching=sw, estimator=est, estimator_sign=sg,
                 inside_layer=il, forgetting=fg)
            for o, m, bl, sw in itertools.product((1, 2), ("command2", "command1", "actuator2", "actuator1"),
                                                  ("varying", "constant"), ("sat", "sign"))
            for est, sg, il, fg in ((False, "printed", "as_is", "bounded"), (True, "printed", "as_is", "bounded"),
                                    (True, "reversed", "zero", "constant"), (True, "printed", "negate", "bounded"))]


def _law_inputs(n, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 0.05, (n, 7))
    x[n // 3: n // 3 + 20] *= 40.0          # outside the layer for a while
    x[:, [0, 4]] = np.cumsum(x[:, [0, 4]], axis=0) * 0.1
    return x


@pytest.mark.parametrize("kw", VARIANTS, ids=lambda kw: "-".join(str(v) for v in kw.values()))
def test_law_bit_identical_to_the_code_before_the_kernels(kw):
    params = dict(lam=7.0, eta=0.3, sigma_u=0.2, g_upp=0.25, g_low=0.15, b_upp0=2.4, b_low0=1.6, phi_const=0.05,
                  P0=4.0, lambda0=2.0, k0=50.0, **kw)
    new, old = SisoMfsmcLaw(0.002, **params), OldLaw(0.002, **params)
    for law in (new, old):
        law.reset()
    assert new.phi == old.phi and new.g_hat == old.g_hat and new.P == old.P
    for k, row in enumerate(_law_inputs(600, 11).tolist()):
        try:
            b = old.update(*row)
        except ZeroDivisionError:
            with pytest.raises(ZeroDivisionError):
                new.update(*row)
            break
        a = new.update(*row)
        assert _bits([a]) == _bits([b]), k
        assert _bits(new.diag) == _bits(old.diag), k
        assert new.d_prev is None if old.d_prev is None else _bits([new.d_prev]) == _bits([old.d_prev])
        assert _bits([new.g_hat, new.P, new.phi, new.e_int, new.m1, new.m2]) == \
            _bits([old.g_hat, old.P, old.phi, old.e_int, old.m1, old.m2]), k


def test_law_division_by_a_zero_layer_raises_as_before():
    kw = dict(boundary_layer="constant", phi_const=0.1, estimator=False)
    law = SisoMfsmcLaw(0.001, **kw)
    law.phi = 0.0
    with pytest.raises(ZeroDivisionError, match="^float division by zero$"):
        law.update(0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    law = SisoMfsmcLaw(0.001, **kw)
    law.g_hat = 0.0
    with pytest.raises(ZeroDivisionError, match="^float division by zero$"):
        law.update(0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------- actuator
@pytest.mark.parametrize("tau,rate,pos", [(0.0, math.inf, math.inf), (0.08, 2.0, 0.3), (0.02, math.inf, 0.1)])
def test_actuator_bit_identical_to_the_code_before_the_kernels(tau, rate, pos):
    a = Actuator(0.001, tau, rate, pos, d0=0.05)
    d = 0.05
    for u in np.random.default_rng(2).normal(0.0, 0.5, 2000):
        d = old_actuator_step(d, u, a.alpha, a.max_step, a.position_limit)
        assert _bits([a.step(u)]) == _bits([d])


# ---------------------------------------------------------------- linear plant
def _model(seed=4):
    rng = np.random.default_rng(seed)
    A = rng.normal(0.0, 1.0, (4, 4)) - 2.0 * np.eye(4)
    A[3] = [0.0, 1.0, 0.0, 0.0]
    B = rng.normal(0.0, 1.0, (4, 2))
    B[3] = 0.0
    C = np.vstack([np.eye(4), A[1:2], [[0.0, -1.0, 0.0, 0.0]]])
    D = np.vstack([np.zeros((4, 2)), B[1:2], [[0.0, 0.0]]])
    return A, B, C, D


def test_plant_bit_identical_to_the_unrolled_code_before_the_kernels():
    A, B, C, D = _model()
    p = LinearPlant(A, B, C, D, 0.01, list("abcd"), ["u1", "u2"], list("abcd") + ["bdot", "m"], x0=[0.1, -0.2, 0, 0])
    step, out = old_affine(p.Ad, p.Bd), old_affine(C, D)
    y = p.reset()
    x = [0.1, -0.2, 0.0, 0.0]
    assert _bits(y) == _bits(out(x, [0.0, 0.0]))
    for d in np.random.default_rng(5).normal(0.0, 1.0, (500, 2)).tolist():
        x = step(x, d)
        y = p.step(d)
        assert _bits(p.x) == _bits(x) and _bits(y) == _bits(out(x, d))


def test_affine_map_bit_identical_to_the_unrolled_code_on_every_row_shape():
    """The affine map's two loops (state terms, then input terms) against the unrolled code before the kernels
    (each row summed left to right, zero coefficients skipped), bit for bit: rows with state terms only, input
    terms only, both, and none; inputs and states with signed zeros and infinities (a ``0 * inf`` term would
    be ``nan``: skipping the zero coefficients keeps it out).  Catches a term counted in the wrong loop, a loop
    bound off by one, or a row without terms that is not ``0.0``."""
    from flightmfsmc.kernels.linear import affine_terms, linear_output

    rng = np.random.default_rng(11)
    M, N = rng.normal(0.0, 1.0, (6, 4)), rng.normal(0.0, 1.0, (6, 3))
    M[1] = 0.0                  # inputs only
    N[2] = 0.0                  # states only
    M[3] = N[3] = 0.0           # no term
    M[4, [0, 2]] = N[4, 1] = 0.0
    M[5, 1:] = N[5, :2] = 0.0   # one term of each
    cnt, src, coef = affine_terms(M[None], N[None])
    assert cnt[0, :, 0].tolist() == [4, 0, 4, 0, 2, 1] and cnt[0, :, 1].tolist() == [7, 3, 4, 0, 4, 2]
    f = old_affine(M, N)
    values = [0.0, -0.0, 1.5, -2.25, math.inf, -math.inf, 1e-300]
    y = np.zeros((1, 6))
    for _ in range(300):
        x, d = rng.choice(values, 4), rng.choice(values, 3)
        linear_output(cnt, src, coef, x[None].copy(), d[None].copy(), y, 0)
        assert _bits(y[0]) == _bits(f(x.tolist(), d.tolist()))


def test_plant_against_scipy_zoh_and_dlsim():
    A, B, C, D = _model()
    dt = 0.01
    p = LinearPlant(A, B, C, D, dt, list("abcd"), ["u1", "u2"], list("abcd") + ["bdot", "m"], x0=[0.1, -0.2, 0, 0])
    Ad, Bd, *_ = signal.cont2discrete((A, B, C, D), dt, method="zoh")
    np.testing.assert_allclose(p.Ad, Ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(p.Bd, Bd, rtol=1e-12, atol=1e-14)
    u = np.random.default_rng(5).normal(0.0, 1.0, (300, 2))
    # the plant applies d over [t_k, t_{k+1}] and reports y(t_{k+1}) = C x[k+1] + D d: dlsim with the input
    # shifted by one sample for the state, D d taken with the same d
    _, _, xs = signal.dlsim((Ad, Bd, C, D, dt), u, x0=[0.1, -0.2, 0, 0])
    p.reset()
    ys = np.array([p.step(d) for d in u.tolist()])
    x_next = xs @ Ad.T + u @ Bd.T
    expect = x_next @ C.T + u @ D.T
    np.testing.assert_allclose(ys, expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())


# ---------------------------------------------------------------- filters
def test_first_order_filter_bit_identical_and_against_lfilter():
    f = FirstOrderFilter(1.5, 0.3, 0.001)
    rng = np.random.default_rng(8)
    u = np.repeat(rng.normal(0.0, 1.0, 40), 50)
    udot = rng.normal(0.0, 0.1, u.size)
    f.reset(0.2)
    got = f.run(u.tolist(), udot.tolist())
    want, y_end = old_first_order_run(1.5 * 0.2, 1.5, 0.3, f._a, f._b, u.tolist(), udot.tolist())
    assert _bits(got) == _bits(want) and f.y == y_end
    # y[k+1] = a y[k] + b u[k], y[0] = K u0: lfilter([0, b], [1, -a]) with the initial condition y[0]
    y_lf = signal.lfilter([0.0, f._b], [1.0, -f._a], u, zi=[1.5 * 0.2])[0]
    np.testing.assert_allclose(np.array(got)[:, 0], y_lf, rtol=1e-12, atol=1e-13)
    # step() and run() agree
    g = FirstOrderFilter(1.5, 0.3, 0.001)
    g.reset(0.2)
    assert _bits([g.step(a, b) for a, b in zip(u[:100], udot[:100])]) == _bits(got[:100])


def test_chatter_lowpass_bit_identical_to_lfilter_whole_and_in_chunks():
    """The chatter metric's low-pass (kernels.filters.lowpass_run) is lfilter's recursion: oracle
    scipy.signal.lfilter([1 - a], [1, -a]) with the same initial state, bit for bit (the same float
    operations), over one call and over uneven chunks carried by the state; a non-finite sample
    propagates as lfilter propagates it."""
    from flightmfsmc.kernels.filters import lowpass_run
    from flightmfsmc.metrics import lowpass_first_order

    rng = np.random.default_rng(9)
    a = math.exp(-2.0 * math.pi * 5.0 * 0.001)
    u = np.concatenate([np.sign(rng.normal(size=3000)) * 0.2, rng.normal(size=2000)])
    want, zf = signal.lfilter([1.0 - a], [1.0, -a], u, zi=[a * u[0]])
    assert _bits(lowpass_first_order(u, 0.001)) == _bits(want)
    got, z = [], a * u[0]
    for lo, hi in [(0, 1), (1, 1000), (1000, 1000), (1000, 4321), (4321, 5000)]:
        out = np.empty(hi - lo)
        z = lowpass_run(a, 1.0 - a, z, u[lo:hi], out)
        got += out.tolist()
    assert _bits(got) == _bits(want) and _bits([z]) == _bits(zf)
    bad = u[:50].copy()
    bad[20] = math.inf
    out = np.empty(50)
    lowpass_run(a, 1.0 - a, 0.0, bad, out)
    assert _bits(out) == _bits(signal.lfilter([1.0 - a], [1.0, -a], bad, zi=[0.0])[0])


@pytest.mark.parametrize("numerator", ["unity", "printed"])
def test_second_order_filter_bit_identical_and_against_scipy(numerator):
    f = SecondOrderFilter(2.0, 0.8, 1.3, numerator, 0.001)
    u = np.repeat(np.random.default_rng(9).normal(0.0, 1.0, 30), 70)
    f.reset(0.5)
    got = f.run(u.tolist(), [0.0] * u.size)
    want, end = old_second_order_run(f.dc_gain * 0.5, 0.0, 2.0, 0.8, f.dc_gain, f._a, f._b, u.tolist())
    assert _bits(got) == _bits(want) and (f.y, f.ydot) == end
    wn, g = 2.0, f.dc_gain
    sys_c = tuple(np.array(m, dtype=float) for m in ([[0.0, 1.0], [-wn * wn, -2 * 0.8 * wn]], [[0.0], [g * wn * wn]],
                                                     [[1.0, 0.0]], [[0.0]]))
    Ad, Bd, *_ = signal.cont2discrete(sys_c, 0.001, method="zoh")
    _, y_sp, _ = signal.dlsim((Ad, Bd, [[1.0, 0.0]], [[0.0]], 0.001), u, x0=[g * 0.5, 0.0])
    np.testing.assert_allclose(np.array(got)[:, 0], y_sp[:, 0], rtol=1e-12, atol=1e-12)
    h = SecondOrderFilter(2.0, 0.8, 1.3, numerator, 0.001)
    h.reset(0.5)
    assert _bits([h.step(a) for a in u[:100]]) == _bits(got[:100])


# ---------------------------------------------------------------- the same code without JIT
_PROBE = r"""
import json, sys
import numpy as np
from flightmfsmc.kernels import JIT_DISABLED
from flightmfsmc.kernels.mfsmc import law_parameters, law_initial_state, siso_mfsmc_step, N_DIAG
from flightmfsmc.kernels.actuator import actuator_step
from flightmfsmc.kernels.linear import affine_terms, linear_step
from flightmfsmc.kernels.filters import first_order_run, second_order_run
from flightmfsmc.controllers.mfsmc_mimo import MimoMfsmcLaw
rng = np.random.default_rng(1)
out = {"jit_disabled": JIT_DISABLED, "law": [], "mimo": [], "act": [], "plant": [], "f1": [], "f2": []}
for order, mem, var, sign, est in [(1, "actuator1", True, False, True), (2, "command2", False, False, True),
                                   (1, "actuator2", True, True, False), (2, "command1", True, False, True)]:
    p = law_parameters(0.001, order, 6.0, 0.2, 0.2, 0.2, 0.2, mem, var, sign, est, -1.0, 2, 2.0, 50.0, True)
    p = np.vstack([p, p])
    st = np.vstack([law_initial_state(6.0, 0.2, 2.0, 1.5, 4.0, var, 0.05)] * 2)
    diag = np.zeros((2, N_DIAG))
    for row in rng.normal(0.0, 0.1, (300, 7)):
        u, status = siso_mfsmc_step(p, st, diag, 1, *row)
        out["law"] += [float(u), int(status)] + diag.ravel().tolist() + st.ravel().tolist()
for order, mem, var, sign in [(1, "actuator1", "varying", "sat"), (2, "command2", "constant", "sign")]:
    law = MimoMfsmcLaw(0.001, [[7.0, 5.0], [3.0, 4.0]], [[5.0, 3.0], [1.0, 2.0]], order=order, lam=[20.0, 10.0],
                       eta=[4.0, 1.5], memory=mem, boundary_layer=var, switching=sign)
    for row in rng.normal(0.0, 0.3, (300, 7, 2)):
        out["mimo"] += law.update(*row) + law.diag + law.state.ravel().tolist()
d = 0.0
for u in rng.normal(0.0, 1.0, 300):
    d = actuator_step(d, u, 0.01, 0.003, 0.4)
    out["act"].append(float(d))
Ad, Bd = rng.normal(0, 0.3, (4, 4)), rng.normal(0, 1, (4, 2))
Ad[0, 1] = Bd[1, 0] = 0.0
C, D = np.vstack([np.eye(4), Ad[:1]]), np.vstack([np.zeros((4, 2)), Bd[:1]])
Ad, Bd, C, D = (np.stack([M, M]) for M in (Ad, Bd, C, D))
terms = affine_terms(Ad, Bd) + affine_terms(C, D)
x, xn, y = np.ones((2, 4)), np.zeros((2, 4)), np.zeros((2, 5))
for dd in rng.normal(0, 1, (300, 2)):
    linear_step(*terms, x, np.stack([dd, dd]), xn, y, 1)
    x, xn = xn, x
    out["plant"] += y.ravel().tolist()
u = rng.normal(0, 1, 300)
r = np.empty((300, 3))
out["f1"] = [float(first_order_run(0.3, u, u * 0.1, 1.2, 0.3, 0.99, 0.012, r))] + r.ravel().tolist()
y2 = second_order_run(0.3, 0.0, u, 4.0, 3.2, 1.0, 0.999, 0.001, -0.004, 0.996, 0.00002, 0.004, r)
out["f2"] = [float(v) for v in y2] + r.ravel().tolist()
json.dump({k: (v if isinstance(v, bool) else [float(a).hex() for a in v]) for k, v in out.items()}, sys.stdout)
"""


def _probe(disable):
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable else "0")
    res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, cwd=ROOT,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_compiled_and_plain_python_kernels_are_bit_identical():
    jit, plain = _probe(False), _probe(True)
    assert jit.pop("jit_disabled") is False and plain.pop("jit_disabled") is True
    for key in jit:
        assert jit[key] == plain[key], key


def test_law_tests_pass_without_jit():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "tests/test_mfsmc_law.py", "tests/test_actuator.py", "tests/test_commands.py",
                          "tests/test_kernels.py", "tests/test_mimo_kernel.py", "tests/test_baseline_kernels.py",
                          "tests/test_rls_kernel.py", "tests/test_discretize_plants.py", "-k",
                          "not without_jit and not plain_python"],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]


def test_a_changed_kernel_source_drops_the_whole_cache(tmp_path, monkeypatch):
    """numba's cache notices edits to a function's own file only; the closed loop inlines the others.
    Oracle: the files on disk: an edit of any source removes every cache file, no edit removes none."""
    import numba

    from flightmfsmc.kernels.jit import SOURCES_STAMP, drop_stale_cache

    monkeypatch.setattr(numba.config, "CACHE_DIR", "")      # numba then caches in the sources' __pycache__
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "b.py").write_text("y = 2\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    for name in ("a.f-1.py311.nbi", "a.f-1.py311.1.nbc", "b.g-1.py311.nbi"):
        (cache / name).write_bytes(b"code")
    assert drop_stale_cache(tmp_path) == 3 and (cache / SOURCES_STAMP).is_file()     # no stamp yet: stale
    (cache / "b.g-1.py311.nbi").write_bytes(b"code")                                   # numba caches again
    assert drop_stale_cache(tmp_path) == 0 and (cache / "b.g-1.py311.nbi").exists()   # sources unchanged
    (tmp_path / "a.py").write_text("x = 3\n")                                          # an edit of another file
    assert drop_stale_cache(tmp_path) == 1 and not list(cache.glob("*.nb?"))


def test_the_cache_dropped_is_where_numba_caches(tmp_path, monkeypatch):
    """With ``NUMBA_CACHE_DIR`` set numba caches a directory's functions in ``<dir name>_<sha1 of its absolute
    path>`` under it, not in ``__pycache__`` (numba's documented rule, computed here with hashlib): a changed
    source drops the files there (before, only ``__pycache__`` was looked at and an edit of an inlined
    kernel left the closed loop's old build in use).  Oracle: the files on disk."""
    import hashlib

    import numba

    from flightmfsmc.kernels.jit import SOURCES_STAMP, drop_stale_cache, numba_cache_dir

    src, root = tmp_path / "kernels", tmp_path / "numba_cache"
    src.mkdir()
    (src / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(root))
    where = root / f"kernels_{hashlib.sha1(str(src.resolve()).encode()).hexdigest()}"
    assert numba_cache_dir(src) == where
    drop_stale_cache(src)
    (where / "a.f-1.py311.1.nbc").write_bytes(b"code")
    (src / "__pycache__").mkdir()
    (src / "__pycache__" / "a.f-1.py311.1.nbc").write_bytes(b"other")
    assert drop_stale_cache(src) == 0 and (where / SOURCES_STAMP).is_file()
    (src / "a.py").write_text("x = 2\n")
    assert drop_stale_cache(src) == 1 and not list(where.glob("*.nb?"))
    assert (src / "__pycache__" / "a.f-1.py311.1.nbc").exists()      # not numba's cache here: left alone


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no dispatchers without the JIT")
def test_no_two_compiled_builds_share_a_cache_entry():
    """numba's on-disk cache names an entry after the function's file, qualified name and first line,
    not after its options: two dispatchers of one Python function (a serial and a parallel build)
    load one machine code, and the parallel sweep engine ran on one thread that way.  Oracle: every
    dispatcher of the kernel package, grouped by that cache name, is alone in its group."""
    import importlib
    import pkgutil

    import numba.core.registry

    import flightmfsmc.kernels as pkg

    seen = {}
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher):
                code = obj.py_func.__code__
                key = (code.co_filename, obj.py_func.__qualname__, code.co_firstlineno)
                seen.setdefault(key, set()).add(id(obj))
    assert seen, "no compiled kernel found"
    shared = {k: len(v) for k, v in seen.items() if len(v) > 1}
    assert not shared, f"dispatchers sharing one cache entry: {shared}"
    from flightmfsmc.kernels.closed_loop import closed_loop_chunk, closed_loop_chunk_parallel
    assert closed_loop_chunk_parallel.targetoptions.get("parallel") is True
    assert not closed_loop_chunk.targetoptions.get("parallel")


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no dispatchers without the JIT")
def test_every_kernel_is_compiled_without_reference_counting():
    """numba's reference counting of arrays (NRT) puts an atomic incref/decref call pair per array argument
    around an inlined step with a branch (its pruning pass does not reach across branches): 6 such calls
    per SISO law step took the law from 12 to 49 ns and the batched loop from about 8,300 to 5,300
    run-s per s on one thread (benchmarks/bench_sweep.py).  The kernels allocate nothing, so they are
    compiled with ``_nrt=False``.  Oracle: the target options of every dispatcher of the kernel package
    (a kernel decorated with bare ``numba.njit`` would fail)."""
    import importlib
    import pkgutil

    import numba.core.registry

    import flightmfsmc.kernels as pkg

    found = with_nrt = 0
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, numba.core.registry.CPUDispatcher):
                found += 1
                with_nrt += obj.targetoptions.get("_nrt", True) is not False
    assert found > 20 and with_nrt == 0, (found, with_nrt)


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no dispatchers without the JIT")
def test_one_build_of_the_loop_serves_every_law_fault_and_sensor():
    """numba compiles a function once per distinct argument types (about 20 s for the closed loop); the
    loop's optional blocks are therefore always arrays (absent ones empty), so the SISO law, PID, the MIMO
    law, LQR, INDI, SMC, faults, sensors, Dryden turbulence, zero tuning and their combinations on linear
    plants all call one
    build of the per-run loop.  Oracle: the dispatcher's own list of builds, counted over the runs of this
    test (a block passed as ``None`` again, or a builder making an array of another dtype, number of
    dimensions or layout, adds a build; :func:`check_block` refuses the second before it gets there)."""
    import inspect

    from flightmfsmc.kernels import closed_loop as cl
    from flightmfsmc.runner import run_scenario

    sc = ROOT / "scenarios"
    cases = [(sc / "thesis/3_3_4_roll.toml", []), (sc / "thesis/3_3_6_roll.toml", []),
             (sc / "baselines/3_3_4_roll_pid.toml", []), (sc / "baselines/3_3_4_roll_lqr.toml", []),
             (sc / "baselines/3_3_4_roll_indi.toml", []), (sc / "baselines/3_3_4_roll_smc.toml", []),
             (sc / "robustness/thesis_roll_aileron_loss.toml", []),
             (sc / "robustness/thesis_roll_gyro_noise.toml", []),
             (sc / "baselines/3_3_4_roll_lqr.toml", ['faults=[{type="stuck", input="dr_rad", t_s=0.1}]',
                                                     "sensors.p_radps={quantum=1e-3}"]),
             (sc / "thesis/ablation/3_3_4_roll_zero_tuning.toml", []),
             (sc / "robustness/thesis_roll_turbulence_moderate.toml", [])]
    i_ptr = list(inspect.signature(cl._run_chunk.py_func).parameters).index("plant_step")
    builds = set()
    for path, ov in cases:
        out = run_scenario(path, ["run.t_final_s=0.3", *ov])
        assert out.engine == "compiled", (path.name, out.engine)
        builds |= {sig for sig in cl._run_chunk.signatures if str(sig[i_ptr]) == "none"}
    assert len(builds) == 1, [str(b) for b in builds]


def test_check_block_passes_the_declared_layouts_and_names_what_differs():
    """:func:`check_block` against :data:`BLOCK_LAYOUTS` (the oracle: the declared kinds and dimensions):
    an absent block is what it returns for ``None`` and passes; one array of another dtype, dimension count
    or memory layout, or a block of another length, is a TypeError naming the block and the array."""
    from flightmfsmc.kernels.closed_loop import BLOCK_LAYOUTS, absent_block, check_block

    for name, layout in BLOCK_LAYOUTS.items():
        empty = check_block(name, None)
        assert empty is absent_block(name) and len(empty) == len(layout.split())
        assert all(a.size == 0 for a in empty)
        assert check_block(name, empty) is empty
    good = tuple(np.zeros((2,) * int(t[1]), dtype=np.int64 if t[0] == "i" else float)
                 for t in BLOCK_LAYOUTS["lqr"].split())
    assert check_block("lqr", good) is good
    for i, bad in [(0, np.zeros((2, 2, 2), dtype=np.float32)), (5, np.zeros(2)), (1, np.zeros((2, 2))),
                   (0, np.zeros((2, 2, 2))[:, ::-1])]:
        wrong = good[:i] + (bad,) + good[i + 1:]
        with pytest.raises(TypeError, match=rf"array {i} of the loop's block 'lqr'"):
            check_block("lqr", wrong)
    with pytest.raises(TypeError, match="'lqr' has 11 arrays, expected 12"):
        check_block("lqr", good[:-1])
