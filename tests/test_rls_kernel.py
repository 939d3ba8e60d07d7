"""The compiled RLS step (flightmfsmc.kernels.rls) against the numpy code it replaced.

Oracles:

* ``OldRLS``: ``IncrementalRLS`` before the kernel (its ``_project``, ``reset`` and ``update``
  verbatim, numpy products).  numpy hands ``theta @ phi``, ``P @ phi`` and ``phi @ Pphi`` to BLAS,
  which may sum in another order and fuse multiply-adds, so the kernel's products (summed in
  index order) can differ in the last bit each sample; the recursion is contracting (forgetting
  factor at most 1, P kept symmetric), so the differences stay at rounding level.  Tolerance:
  1e-9 relative to each quantity's scale over 3000 samples (measured: about 1e-12), the forgetting
  factor to 1e-12 absolute (it follows tr P).  The dead-zone decision and the update flag must
  agree exactly, and the signs of B_hat (the sign constraints).
* ``numpy.linalg.cond`` for the closed-form condition numbers of 1 x 1 (exact) and 2 x 2
  estimates.  Both carry the smallest singular value to an absolute error of about ``eps
  sigma_max``, i.e. a relative error of ``eps`` times the condition number in the result
  (measured up to 2.4e-10 at 1e6, the default ``cond_max``): tolerance ``1e-13 + 1e-14 cond``.
* The batch least-squares and convergence oracles of the identification are in
  ``tests/test_oracles_rls.py`` and ``tests/test_identification.py``.
"""
import math

import numpy as np
import pytest

from flightmfsmc.identification import IncrementalRLS


class OldRLS:
    """``IncrementalRLS`` before the kernel, constructed from the new one's constants."""

    def __init__(self, new):
        for k in ("m", "m_in", "n_states", "n_par", "dt", "B0", "P0", "lam_min", "trace_max", "min_excitation",
                  "max_abs", "signs", "min_abs", "cond_max", "square"):
            setattr(self, k, getattr(new, k))
        self.reset()

    def _project(self, B):
        np.clip(B, -self.max_abs, self.max_abs, out=B)
        pos, neg = self.signs > 0, self.signs < 0
        B[pos] = np.maximum(B[pos], self.min_abs)
        B[neg] = np.minimum(B[neg], -self.min_abs)
        return B

    def reset(self):
        self.theta = np.zeros((self.m, self.n_par))
        self.theta[:, :self.m_in] = self._project(self.B0.copy())
        self.P = np.eye(self.n_par) * self.P0
        self.prev = None
        self.B_law = self.theta[:, :self.m_in].copy()
        self.lam = 1.0
        self.err = np.zeros(self.m)
        self.updated = False

    def update(self, ydot, d, x=()):
        cur = np.concatenate((np.asarray(ydot, float), np.asarray(d, float), np.asarray(x, float)))
        prev, self.prev = self.prev, cur
        self.updated = False
        if prev is None:
            return self.B_law
        inc = (cur - prev) / self.dt
        z, phi = inc[:self.m], inc[self.m:]
        self.z, self.phi = z, phi
        theta = self.theta
        self.err = z - theta @ phi
        if np.max(np.abs(phi[:self.m_in])) < self.min_excitation:
            return self.B_law
        P = self.P
        tr = float(np.trace(P))
        lam = 1.0 - (1.0 - self.lam_min) * (1.0 - tr / self.trace_max)
        lam = min(1.0, max(self.lam_min, lam))
        Pphi = P @ phi
        gain = Pphi / (lam + phi @ Pphi)
        theta += np.outer(self.err, gain)
        P = (P - np.outer(gain, Pphi)) / lam
        self.P = 0.5 * (P + P.T)
        self._project(theta[:, :self.m_in])
        self.lam = lam
        self.updated = True
        B = theta[:, :self.m_in]
        if not np.all(np.isfinite(theta)):
            raise ArithmeticError("the effectiveness estimate became non-finite")
        if not self.square or np.linalg.cond(B) <= self.cond_max:
            self.B_law = B.copy()
        return self.B_law

    def diagnostics(self):
        return (list(self.B_law.ravel()) + [float(np.trace(self.P)), self.lam] + list(self.err)
                + [1.0 if self.updated else 0.0])


def _close(a, b, what, k):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert np.max(np.abs(a - b)) <= 1e-9 * scale, (what, k, a, b)


CASES = [dict(B0=[[2.0]], n_states=0),
         dict(B0=[[-3.0]], n_states=2, signs=[[-1.0]], min_abs=0.5, lam_min=0.98, trace_max=5e3),
         dict(B0=[[20.0, -3.0], [1.5, -8.0]], n_states=4, max_abs=25.0, lam_min=0.99, trace_max=1e4),
         dict(B0=[[0.0, 0.0], [0.0, 0.0]], n_states=0, signs=[[1.0, 0.0], [0.0, -1.0]], P0=1e2),
         dict(B0=[[1.0, 0.5, 0.1]], n_states=1, min_excitation=0.5),
         # the estimates run into the bounds on both sides: B_true [[-10, 8]] clipped to |B| <= 4
         dict(B0=[[-1.0, 1.0]], n_states=0, max_abs=4.0, B_true=[[-10.0, 8.0]])]


@pytest.mark.parametrize("kw", CASES)
def test_rls_kernel_follows_the_numpy_code_before_it(kw):
    kw = dict(kw)
    B0 = np.array(kw.pop("B0"))
    B_true = kw.pop("B_true", None)
    new = IncrementalRLS(0.005, B0, **kw)
    old = OldRLS(new)
    m, m_in, ns = new.m, new.m_in, new.n_states
    rng = np.random.default_rng(12)
    B_true = rng.normal(scale=5.0, size=(m, m_in)) if B_true is None else np.array(B_true)
    A_true = rng.normal(size=(m, ns))
    d, x = np.zeros(m_in), np.zeros(ns)
    flags = set()
    for k in range(3000):
        if rng.random() < 0.7:                      # some steps hold the inputs: the dead zone acts
            d = d + rng.normal(scale=0.01, size=m_in)
        x = 0.99 * x + rng.normal(scale=0.01, size=ns)
        ydot = B_true @ d + A_true @ x + rng.normal(scale=1e-3, size=m)
        args = (ydot.tolist(), d.tolist(), x.tolist())
        b_new, b_old = new.update(*args), old.update(*args)
        assert isinstance(new.updated, bool) and new.updated == old.updated, k   # the dead-zone decision: exact
        # lam follows tr P, which carries the products' last-bit differences: to rounding, as P
        assert abs(new.lam - old.lam) <= 1e-12, k
        flags.add(new.updated)
        _close(b_new, b_old, "B_law", k)
        _close(new.theta, old.theta, "theta", k)
        _close(new.P, old.P, "P", k)
        _close(new.err, old.err, "err", k)
        assert np.array_equal(np.sign(new.theta[:, :m_in]), np.sign(old.theta[:, :m_in])), k
    assert flags == {True, False}                   # updates and dead-zone samples both ran
    if "max_abs" in kw and kw["max_abs"] == 4.0:
        assert np.array_equal(new.B_law, [[-4.0, 4.0]])  # both bounds held
    _close(new.diagnostics(), old.diagnostics(), "diagnostics", -1)
    new.reset()
    assert new.prev is None and not new.updated and new.lam == 1.0


def test_rls_kernel_keeps_the_non_finite_check():
    rls = IncrementalRLS(0.005, [[2.0]], min_excitation=0.0)
    rls.update([0.0], [0.0])
    with pytest.raises(ArithmeticError, match="non-finite"):
        rls.update([math.inf], [1.0])


def test_closed_form_condition_numbers_match_numpy():
    rng = np.random.default_rng(13)
    one = IncrementalRLS(0.005, [[1.0]])
    two = IncrementalRLS(0.005, np.eye(2))
    for v in (3.0, -1e-12, 0.0):
        assert one._cond(np.array([[v]])) == np.linalg.cond(np.array([[v]]))
    for _ in range(2000):
        B = rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 3, size=(2, 2))
        c = np.linalg.cond(B)
        assert two._cond(B) == pytest.approx(c, rel=1e-13 + 1e-14 * c)
    assert two._cond(np.array([[1.0, 2.0], [2.0, 4.0]])) == math.inf
