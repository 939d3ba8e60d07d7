"""Incremental RLS with bounded-gain forgetting, step by step against a reference written here.

Oracle: a second, hand-written implementation of the documented recursion
(flightmfsmc/identification.py, class docstring), in plain numpy with the
covariance update in the algebraically equivalent but differently computed
form ``P = (I - k phi^T) P / lam``, and the forgetting factor written out as
``lam = clip(1 - (1 - lam_min)(1 - tr P / trace_max), lam_min, 1)``.  The data
are chosen so that forgetting is on and ``tr P`` moves over most of
``[0, trace_max]`` (so ``lam`` sweeps from near ``lam_min`` to its clip at 1),
with stretches of weak excitation (the dead zone) and of excitation in one
direction only (which lets ``P`` grow in the others).
"""
import numpy as np
import pytest

from flightmfsmc.identification import IncrementalRLS

DT = 0.01


class ReferenceRLS:
    """The documented recursion, written independently of the library."""

    def __init__(self, dt, B0, n_states, P0, lam_min, trace_max, min_excitation):
        B0 = np.asarray(B0, float)
        self.dt, self.m, self.m_in = dt, B0.shape[0], B0.shape[1]
        self.n = self.m_in + n_states
        self.theta = np.hstack([B0, np.zeros((self.m, n_states))])
        self.P = P0 * np.eye(self.n)
        self.lam_min, self.trace_max, self.min_excitation = lam_min, trace_max, min_excitation
        self.prev = None
        self.lam = 1.0

    def update(self, ydot, d, x):
        cur = (np.asarray(ydot, float), np.asarray(d, float), np.asarray(x, float))
        prev, self.prev = self.prev, cur
        if prev is None:
            return False
        z = (cur[0] - prev[0]) / self.dt
        phi = np.concatenate([(cur[1] - prev[1]) / self.dt, (cur[2] - prev[2]) / self.dt])
        e = z - self.theta @ phi
        if np.max(np.abs(phi[:self.m_in])) < self.min_excitation:
            return False
        lam = 1.0 - (1.0 - self.lam_min) * (1.0 - np.trace(self.P) / self.trace_max)
        lam = float(np.clip(lam, self.lam_min, 1.0))
        k = self.P @ phi / (lam + phi @ self.P @ phi)
        self.theta = self.theta + np.outer(e, k)
        self.P = (np.eye(self.n) - np.outer(k, phi)) @ self.P / lam
        self.P = 0.5 * (self.P + self.P.T)
        self.lam = lam
        return True


def _data(n=600, seed=3):
    """Increments of ydot = A x + B d + small noise, with three regimes of excitation."""
    rng = np.random.default_rng(seed)
    B = np.array([[3.0, -0.8], [0.4, 1.5]])
    A = np.array([[-2.0], [0.7]])
    d, x = np.zeros(2), np.zeros(1)
    out = []
    for k in range(n):
        if k < 200:                          # rich excitation: tr P falls, lam near lam_min
            d = d + rng.normal(size=2) * 0.02
            x = x + rng.normal(size=1) * 0.02
        elif k < 400:                        # only the first input moves: P grows in the other directions
            d = d + np.array([rng.normal() * 0.02, 0.0])
            x = x
        else:                                # alternate weak (dead zone) and rich samples
            s = 1e-6 if k % 3 == 0 else 0.02
            d = d + rng.normal(size=2) * s
            x = x + rng.normal(size=1) * s
        ydot = A @ x + B @ d + rng.normal(size=2) * 1e-4
        out.append((ydot, d.copy(), x.copy()))
    return out


def test_rls_with_bounded_gain_forgetting_follows_the_reference_recursion_step_by_step():
    P0, lam_min, trace_max, min_exc = 10.0, 0.9, 200.0, 1e-3
    B0 = [[1.0, 0.0], [0.0, 1.0]]
    lib = IncrementalRLS(DT, B0, n_states=1, P0=P0, lam_min=lam_min, trace_max=trace_max, min_excitation=min_exc)
    ref = ReferenceRLS(DT, B0, 1, P0, lam_min, trace_max, min_exc)
    lams, traces, n_updates = [], [], 0
    for ydot, d, x in _data():
        lib.update(ydot, d, x)
        upd = ref.update(ydot, d, x)
        n_updates += upd
        assert lib.updated == upd
        # the same recursion in double precision, only the order of operations differs: round-off of a few
        # ulp per step, amplified by at most the condition of P over the 600 steps; 1e-9 relative leaves a
        # margin of ~4e4 over what was measured (3e-14 on P, 1e-15 on theta) and is far below what a wrong
        # gain, covariance or forgetting factor changes (> 1e-3 relative within a few steps)
        scale_P = max(1.0, np.abs(ref.P).max())
        np.testing.assert_allclose(lib.P, ref.P, rtol=0, atol=1e-9 * scale_P)
        np.testing.assert_allclose(lib.theta, ref.theta, rtol=0, atol=1e-9 * max(1.0, np.abs(ref.theta).max()))
        if upd:
            assert lib.lam == pytest.approx(ref.lam, rel=0, abs=1e-12)
            lams.append(ref.lam)
            traces.append(np.trace(ref.P))
    # the data exercised what the test is about: many updates, a dead zone, lam over most of [lam_min, 1]
    assert 400 < n_updates < 599
    assert min(lams) < lam_min + 0.2 * (1 - lam_min)
    assert max(lams) > lam_min + 0.8 * (1 - lam_min)
    assert max(traces) > 0.5 * trace_max
    # and the estimate is the data's B (noise 1e-4 against increments of ~2 per step: well within 1 %)
    np.testing.assert_allclose(lib.B_law, [[3.0, -0.8], [0.4, 1.5]], rtol=0, atol=0.03)


def test_one_step_of_the_recursion_by_hand():
    # P0 = 2, phi = [1/dt], z = [5/dt]: scalar closed form, lam = 1 - 0.2 (1 - 2/10) = 0.84
    lib = IncrementalRLS(DT, [[1.0]], P0=2.0, lam_min=0.8, trace_max=10.0)
    lib.update([0.0], [0.0])
    lib.update([5.0], [1.0])
    phi, z, lam = 1.0 / DT, 5.0 / DT, 0.84
    k = 2.0 * phi / (lam + phi * 2.0 * phi)
    b = 1.0 + k * (z - phi)
    P = (2.0 - k * phi * 2.0) / lam
    assert lib.lam == pytest.approx(lam, rel=1e-15)
    assert lib.B_law[0, 0] == pytest.approx(b, rel=1e-14)
    assert lib.P[0, 0] == pytest.approx(P, rel=1e-12)
