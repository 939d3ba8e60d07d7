"""The compiled coupled-B MIMO law step (flightmfsmc.kernels.mimo) against the code it replaced.

Oracles:

* ``OldMimoLaw``: the plain-Python ``MimoMfsmcLaw`` before the kernel (its constants, ``reset`` and
  ``update`` verbatim, lists of floats).  The kernel does the same float operations in the same
  order, so commands, diagnostics and state must be equal bit for bit (tolerance: none) over
  random open-loop samples that drive both boundary-layer branches, every memory reading, both
  orders, both beta readings and both switchings, with ``B_hat`` changed between steps as an
  online identification does.
* Python's own division: a zero boundary layer under ``sat(s/phi)`` raised ``ZeroDivisionError``;
  the kernel returns a status and the wrapper raises the same error.

An independent matrix formulation of the law (numpy products, another summation order) is the
oracle of ``tests/test_mimo.py``.
"""
import numpy as np
import pytest

from conftest import closed_form_inverse, float_bits
from flightmfsmc.controllers.mfsmc_mimo import MimoMfsmcLaw, bhat_beta
from flightmfsmc.kernels.mimo import S_PHI

DT = 0.001
BU, BL = [[7.0, 5.0], [3.0, 4.0]], [[5.0, 3.0], [1.0, 2.0]]



class OldMimoLaw:
    """``MimoMfsmcLaw`` before the kernel: constants, ``reset``, ``set_B_hat`` and ``update`` verbatim, but for the
    inverse of ``B_hat`` (numpy's then, the closed form of 2 x 2 now)."""

    def __init__(self, dt, B_upp, B_low, order=1, lam=5.0, eta=0.1, sigma_u=0.2, memory="actuator1",
                 sign_preserving=False, beta_mode="matrix", boundary_layer="varying", phi_const=0.5,
                 switching="sat"):
        Bhat, beta = bhat_beta(B_upp, B_low, sign_preserving)
        m = Bhat.shape[0]
        self.m, self.dt, self.order = m, float(dt), order
        per = lambda v: [float(v)] * m if np.isscalar(v) else [float(x) for x in v]   # noqa: E731
        self.lam, self.eta, self.phi_const = per(lam), per(eta), per(phi_const)
        self.sigma_u = float(sigma_u)
        self.double_memory = memory in ("command2", "actuator2")
        self.use_actuator = memory.startswith("actuator")
        self.varying_bl = boundary_layer == "varying"
        self.use_sign = switching == "sign"
        self.B_hat0 = Bhat
        if beta_mode == "per_channel":
            b = beta.max(axis=1)
            beta = np.diag(b)
            abs_beta_1 = np.diag(np.abs(b - 1.0))
            abs_beta_sigma = np.diag(np.abs(b * (1.0 + self.sigma_u) - 1.0))
        else:
            abs_beta_1 = np.abs(beta - 1.0)
            abs_beta_sigma = np.abs(beta * (1.0 + self.sigma_u) - 1.0)
        self.abs_beta_1 = abs_beta_1.tolist()
        self.abs_beta_sigma = abs_beta_sigma.tolist()
        self.beta_eta = (beta @ np.asarray(self.eta)).tolist()
        self.beta_ii = [beta[i, i] for i in range(m)]
        self.reset()

    def reset(self):
        m = self.m
        self.e_int = [0.0] * m
        self.u1 = [0.0] * m
        self.u2 = [0.0] * m
        self.d_prev = None
        self.set_B_hat(self.B_hat0)
        self.phi = ([self.beta_ii[i] * self.beta_eta[i] / self.lam[i] for i in range(m)] if self.varying_bl
                    else list(self.phi_const))
        self.diag = [0.0] * (11 * m)

    def set_B_hat(self, B):
        B = np.asarray(B, dtype=float)
        self.B_hat = B.tolist()
        self.B_inv = closed_form_inverse(self.B_hat)   # the one change since: the 2 x 2 inverse in closed form


    def update(self, y, ydot, yddot, d, yd, ydotd, yddotd):
        m = self.m
        rm = range(m)
        lam = self.lam
        if self.order == 1:
            e1 = [y[i] - yd[i] for i in rm]
            e0 = list(self.e_int)
            e2 = [ydot[i] - ydotd[i] for i in rm]
        else:
            e0 = [y[i] - yd[i] for i in rm]
            e1 = [ydot[i] - ydotd[i] for i in rm]
            e2 = [yddot[i] - yddotd[i] for i in rm]
        s = [e1[i] + lam[i] * e0[i] for i in rm]
        sdot = [e2[i] + lam[i] * e1[i] for i in rm]
        if self.use_actuator:
            m2 = list(d)
            m1 = m2 if self.d_prev is None else self.d_prev
            self.d_prev = m2
        else:
            m1, m2 = self.u2, self.u1
        B = self.B_hat
        dm = [m2[j] - m1[j] for j in rm]
        eps = [sum(B[i][j] * dm[j] for j in rm) for i in rm]
        ab1, abs_, beta_eta = self.abs_beta_1, self.abs_beta_sigma, self.beta_eta
        a_e2 = [abs(v) for v in e2]
        a_le1 = [abs(lam[i] * e1[i]) for i in rm]
        a_eps = [abs(v) for v in eps]
        K = [sum(ab1[i][j] * (a_e2[j] + a_le1[j]) + abs_[i][j] * a_eps[j] for j in rm) + beta_eta[i]
             for i in rm]
        Kd = [sum(abs_[i][j] * a_eps[j] for j in rm) + beta_eta[i] for i in rm]
        phi, phidot, Kbar, sw = self.phi, [0.0] * m, list(K), [0.0] * m
        for i in rm:
            bi = self.beta_ii[i]
            if self.varying_bl:
                if Kd[i] >= lam[i] * phi[i] / bi:
                    phidot[i] = bi * Kd[i] - lam[i] * phi[i]
                    Kbar[i] = K[i] - phidot[i] / bi
                else:
                    phidot[i] = Kd[i] / bi - lam[i] * phi[i] / (bi * bi)
                    Kbar[i] = K[i] - bi * phidot[i]
            if self.use_sign:
                sw[i] = 1.0 if s[i] > 0 else (-1.0 if s[i] < 0 else 0.0)
            else:
                sw[i] = max(-1.0, min(1.0, s[i] / phi[i]))
        v = [-e2[i] - lam[i] * e1[i] - Kbar[i] * sw[i] for i in rm]
        Binv = self.B_inv
        if self.double_memory:
            mem = [2.0 * m2[i] - m1[i] for i in rm]
        else:
            mem = list(m2)
        u = [sum(Binv[i][j] * v[j] for j in rm) + mem[i] for i in rm]
        diag = []
        for i in rm:
            a_s = abs(s[i])
            ok = 1.0 if s[i] * sdot[i] <= (phidot[i] - self.eta[i]) * a_s else 0.0
            diag += [s[i], sdot[i], phi[i], phidot[i], K[i], Kbar[i], B[i][i], ok, eps[i], e0[i],
                     1.0 if a_s < phi[i] else 0.0]
        self.diag = diag
        self.phi = [phi[i] + self.dt * phidot[i] for i in rm]
        if self.order == 1:
            self.e_int = [e0[i] + self.dt * e1[i] for i in rm]
        self.u2, self.u1 = self.u1, u
        return u


CASES = [dict(order=1, memory="actuator1"),
         dict(order=2, memory="actuator2", beta_mode="per_channel"),
         dict(order=1, memory="command2", switching="sign"),
         dict(order=2, memory="command1", boundary_layer="constant", phi_const=[0.05, 0.2]),
         dict(order=1, memory="actuator2", sign_preserving=True, beta_mode="per_channel", switching="sign"),
         dict(order=2, memory="actuator1", boundary_layer="constant", phi_const=0.01)]


@pytest.mark.parametrize("kw", CASES, ids=lambda kw: "-".join(str(v) for v in kw.values()))
def test_mimo_kernel_bit_identical_to_the_code_before_it(kw):
    Bu = [[7.0, -5.0], [3.0, 4.0]] if kw.get("sign_preserving") else BU
    Bl = [[5.0, -3.0], [1.0, 2.0]] if kw.get("sign_preserving") else BL
    args = dict(kw, lam=[20.0, 10.0], eta=[4.0, 1.5], sigma_u=0.3)
    new, old = MimoMfsmcLaw(DT, Bu, Bl, **args), OldMimoLaw(DT, Bu, Bl, **args)
    rng = np.random.default_rng(5)
    branches = set()
    for k in range(600):
        smp = [list(a) for a in rng.normal(scale=(0.2, 1.0, 5.0, 0.3, 0.2, 1.0, 5.0), size=(2, 7)).T]
        if k == 300:                    # B_hat from an online source, between steps
            B = np.array(new.B_hat) * [[1.1, 0.9], [1.05, 1.2]]
            new.set_B_hat(B)
            old.set_B_hat(B)
        a, b = new.update(*smp), old.update(*smp)
        assert float_bits(a) == float_bits(b), k
        assert float_bits(new.diag) == float_bits(old.diag), k
        assert float_bits(new.phi + new.e_int + new.u1 + new.u2) == float_bits(old.phi + old.e_int + old.u1 + old.u2), k
        assert (new.d_prev is None) == (old.d_prev is None) and float_bits(new.d_prev or []) == float_bits(old.d_prev or [])
        branches.add(tuple(np.sign(np.array(old.diag)[[3, 14]]).tolist()))
    if kw.get("boundary_layer", "varying") == "varying":
        assert len(branches) > 1          # phidot of both signs: both branches of 3.208/3.209 ran


def test_mimo_dither_writes_the_command_memory():
    """The controller's dither writes u[k-1]; the command readings then use what was sent."""
    new = MimoMfsmcLaw(DT, BU, BL, memory="command2")
    old = OldMimoLaw(DT, BU, BL, memory="command2")
    smp = [[0.1, -0.2], [0.0, 0.3], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
    for _ in range(3):
        u = new.update(*smp)
        old.update(*smp)
        new.u1 = old.u1 = [u[0] + 0.01, u[1] - 0.02]
    assert float_bits(new.update(*smp)) == float_bits(old.update(*smp))


def test_mimo_zero_layer_raises_as_before():
    law = MimoMfsmcLaw(DT, BU, BL, boundary_layer="constant", phi_const=0.1)
    old = OldMimoLaw(DT, BU, BL, boundary_layer="constant", phi_const=0.1)
    law.state[S_PHI, 1] = 0.0
    old.phi[1] = 0.0
    smp = [[0.1, 0.1]] + [[0.0, 0.0]] * 6
    with pytest.raises(ZeroDivisionError):
        old.update(*smp)
    with pytest.raises(ZeroDivisionError, match="^float division by zero$"):
        law.update(*smp)
    # with the varying layer the code before the kernel divided by a numpy scalar (its phi came from
    # beta_ii, a numpy float64): a layer at exactly zero gave sat(s/0) = +-1 or nan with a warning
    # instead of the error; the kernel stops the run there as with a constant layer (deliberate)
    varying = MimoMfsmcLaw(DT, BU, BL)
    old_varying = OldMimoLaw(DT, BU, BL)
    varying.state[S_PHI, 1] = 0.0
    old_varying.phi[1] = np.float64(0.0)
    with np.errstate(all="ignore"):
        assert len(old_varying.update(*smp)) == 2          # no error before
    with pytest.raises(ZeroDivisionError, match="^float division by zero$"):
        varying.update(*smp)
    sign = MimoMfsmcLaw(DT, BU, BL, boundary_layer="constant", phi_const=0.1, switching="sign")
    sign.state[S_PHI, 1] = 0.0         # sign(s) divides by nothing
    assert np.isfinite(sign.update(*smp)).all()


def test_the_small_inverse_is_the_closed_form_and_inverts():
    """:func:`flightmfsmc.kernels.inverse.invert_small` (the MIMO law's B_hat inverse, in the law's class and in the
    compiled loop): bit for bit the plain-Python closed form, and against numpy's LAPACK inverse within
    ``4 eps cond(B)`` relative (the closed form's rounding error bound, cond up to 1e6 here); an exactly
    singular matrix returns 1 and leaves ``out``; a 3 x 3 returns 2 (the caller inverts)."""
    from flightmfsmc.kernels.inverse import invert_small

    rng = np.random.default_rng(3)
    out = np.zeros((2, 2))
    for k in range(400):
        B = rng.normal(0.0, 10.0, (2, 2))
        if k % 4 == 0:      # nearly singular: a row close to a multiple of the other
            B[1] = B[0] * rng.uniform(-2, 2) + rng.normal(0.0, 10.0 ** rng.uniform(-5, -1), 2)
        assert invert_small(B, out) == 0
        assert float_bits(out.ravel().tolist()) == float_bits(sum(closed_form_inverse(B.tolist()), []))
        cond = np.linalg.cond(B)
        if cond < 1e6:
            ref = np.linalg.inv(B)
            assert np.max(np.abs(out - ref)) <= 4 * np.finfo(float).eps * cond * np.max(np.abs(ref)), (B, cond)
    one = np.zeros((1, 1))
    assert invert_small(np.array([[4.0]]), one) == 0 and one[0, 0] == 0.25
    out[:] = 7.0
    assert invert_small(np.array([[1.0, 2.0], [2.0, 4.0]]), out) == 1 and np.all(out == 7.0)
    assert invert_small(np.eye(3), np.zeros((3, 3))) == 2
