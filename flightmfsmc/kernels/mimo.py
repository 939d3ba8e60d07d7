"""The coupled-B MIMO model-free sliding mode control law step (thesis 3.205-3.210), compiled.

``m`` channels, one controller step, on float arrays: the scalar constants ``p`` (layout ``P_*``),
the per-channel constants ``ch`` (``C_*`` rows of length ``m``), the coefficient matrices ``mat``
(``M_*``, each ``m x m``: ``|beta - 1|``, ``|beta (1 + sigma_u) - 1|``, ``B_hat`` and its inverse),
the state ``st`` (``S_*`` rows), the step's inputs ``inp`` (``I_*`` rows: measured and desired
outputs and derivatives, applied positions), a scratch array ``work`` (``N_WORK`` rows) and the
outputs ``u`` (the commands) and ``diag`` (11 values per channel, the order of
``flightmfsmc.controllers.mfsmc_mimo.PER_CHANNEL``).  The float operations are those of the law as
the project derived it (docs/method.md, MIMO section), in the order of the plain-Python law it
replaced, so logs are unchanged bit for bit.  Orders and memory readings are those of the SISO law
(:mod:`.mfsmc`).  ``B_hat`` and its inverse are written by the caller (an online identification
changes them between steps, with :func:`.inverse.invert_small`); this module does no linear algebra
beyond products.  Units: those of the channels' signals, seconds, 1/s for ``lambda``.  Imports
nothing of the package.
"""
from __future__ import annotations

import numpy as np

from .jit import kernel
from .mfsmc import STEP_OK, STEP_ZERO_DIVISION, memory_flags

__all__ = ["P_DT", "P_ORDER1", "P_USE_ACT", "P_DOUBLE", "P_VARYING", "P_USE_SIGN", "N_PARAMS",
           "C_LAM", "C_ETA", "C_BETA_II", "C_BETA_ETA", "N_CH", "M_AB1", "M_ABS", "M_B", "M_BINV", "N_MAT",
           "S_E_INT", "S_U1", "S_U2", "S_D_PREV", "S_PHI", "S_HAS_D_PREV", "N_STATE",
           "I_Y", "I_YDOT", "I_YDDOT", "I_D", "I_YD", "I_YDOTD", "I_YDDOTD", "N_INPUT", "N_WORK", "N_DIAG",
           "D_PHI", "D_B_HAT", "D_OK", "D_INSIDE",
           "mimo_parameters", "mimo_mfsmc_step"]

# scalar constants (p)
P_DT, P_ORDER1, P_USE_ACT, P_DOUBLE, P_VARYING, P_USE_SIGN = range(6)
N_PARAMS = 6
# per-channel constants (ch[row, i]): lambda (1/s), eta, beta_ii, (beta eta)_i
C_LAM, C_ETA, C_BETA_II, C_BETA_ETA = range(4)
N_CH = 4
# matrices (mat[row, i, j])
M_AB1, M_ABS, M_B, M_BINV = range(4)
N_MAT = 4
# state (st[row, i]): error integral, u[k-1], u[k-2], d[k-1], phi, 1.0 once d[k-1] exists
S_E_INT, S_U1, S_U2, S_D_PREV, S_PHI, S_HAS_D_PREV = range(6)
N_STATE = 6
# inputs of a step (inp[row, i])
I_Y, I_YDOT, I_YDDOT, I_D, I_YD, I_YDOTD, I_YDDOTD = range(7)
N_INPUT = 7
# scratch rows: e0, e1, e2, s, sdot, m1, m2, eps, phidot, Kbar, v
_W_E0, _W_E1, _W_E2, _W_S, _W_SDOT, _W_M1, _W_M2, _W_EPS, _W_PHIDOT, _W_KBAR, _W_V = range(11)
N_WORK = 11
# diagnostics per channel (diag[N_DIAG i + j]): s, sdot, phi, phidot, K, Kbar, B_hat_ii, sliding_ok, eps_hat,
# e0, inside
N_DIAG = 11
D_PHI, D_B_HAT, D_OK, D_INSIDE = 2, 6, 7, 10


def mimo_parameters(dt, order, memory, varying, use_sign):
    """The scalar constants ``p`` of :func:`mimo_mfsmc_step` (plain Python, no validation).

    Parameters
    ----------
    dt : float
        Controller step (s).
    order : {1, 2}
    memory : str
        ``command2``, ``command1``, ``actuator2`` or ``actuator1``.
    varying, use_sign : bool
        Varying boundary layers (3.208-3.210) and ``sign(s)`` switching.
    """
    p = np.empty(N_PARAMS)
    p[P_DT] = dt
    p[P_ORDER1] = 1.0 if order == 1 else 0.0
    p[P_USE_ACT], p[P_DOUBLE] = memory_flags(memory)
    p[P_VARYING] = 1.0 if varying else 0.0
    p[P_USE_SIGN] = 1.0 if use_sign else 0.0
    return p


@kernel
def mimo_mfsmc_step(p, ch, mat, st, inp, work, u, diag):
    """One step of the coupled-B law for all ``m`` channels; returns a status.

    Parameters
    ----------
    p : (N_PARAMS,) float
        :func:`mimo_parameters`.
    ch : (N_CH, m) float
        ``lambda`` (1/s), ``eta``, ``beta_ii`` and ``(beta eta)_i`` per channel.
    mat : (N_MAT, m, m) float
        ``|beta - 1|`` and ``|beta (1 + sigma_u) - 1|`` (elementwise; diagonal for the per-channel
        reading), ``B_hat`` and ``B_hat^-1``.
    st : (N_STATE, m) float
        State, advanced in place.
    inp : (N_INPUT, m) float
        ``y, ydot, yddot`` measured (``yddot`` read by order 2 only), ``d`` applied positions,
        ``y_d, ydot_d, yddot_d`` desired.
    work : (N_WORK, m) float
        Scratch.
    u : (m,) float
        The commands ``u[k]`` (written).
    diag : (N_DIAG m,) float
        Per channel: ``s, sdot, phi, phidot, K, Kbar, B_hat_ii, sliding_ok, eps_hat, e0, inside``.

    Returns
    -------
    int
        ``STEP_OK``, or ``STEP_ZERO_DIVISION`` when a boundary layer is exactly zero under
        ``sat(s/phi)`` (the commands are then not written).
    """
    m = u.shape[0]
    lam = ch[C_LAM]
    order1 = p[P_ORDER1] != 0.0
    for i in range(m):
        if order1:
            work[_W_E1, i] = inp[I_Y, i] - inp[I_YD, i]
            work[_W_E0, i] = st[S_E_INT, i]
            work[_W_E2, i] = inp[I_YDOT, i] - inp[I_YDOTD, i]
        else:
            work[_W_E0, i] = inp[I_Y, i] - inp[I_YD, i]
            work[_W_E1, i] = inp[I_YDOT, i] - inp[I_YDOTD, i]
            work[_W_E2, i] = inp[I_YDDOT, i] - inp[I_YDDOTD, i]
        work[_W_S, i] = work[_W_E1, i] + lam[i] * work[_W_E0, i]          # 3.237 / 3.101, per channel
        work[_W_SDOT, i] = work[_W_E2, i] + lam[i] * work[_W_E1, i]
    # the memory term's readings: applied positions d[k], d[k-1] or commands u[k-1], u[k-2]
    if p[P_USE_ACT] != 0.0:
        has_prev = st[S_HAS_D_PREV, 0] != 0.0
        for i in range(m):
            d = inp[I_D, i]
            work[_W_M2, i] = d
            work[_W_M1, i] = st[S_D_PREV, i] if has_prev else d
            st[S_D_PREV, i] = d
            st[S_HAS_D_PREV, i] = 1.0
    else:
        for i in range(m):
            work[_W_M1, i] = st[S_U2, i]
            work[_W_M2, i] = st[S_U1, i]
    B = mat[M_B]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += B[i, j] * (work[_W_M2, j] - work[_W_M1, j])
        work[_W_EPS, i] = acc                                              # B_hat (m2 - m1)
    ab1, abs_ = mat[M_AB1], mat[M_ABS]
    beta_eta, beta_ii = ch[C_BETA_ETA], ch[C_BETA_II]
    varying = p[P_VARYING] != 0.0
    use_sign = p[P_USE_SIGN] != 0.0
    for i in range(m):
        acc_k = 0.0
        acc_d = 0.0
        for j in range(m):
            a_eps = abs(work[_W_EPS, j])
            acc_k += ab1[i, j] * (abs(work[_W_E2, j]) + abs(lam[j] * work[_W_E1, j])) + abs_[i, j] * a_eps
            acc_d += abs_[i, j] * a_eps
        K = acc_k + beta_eta[i]                                            # 3.206
        Kd = acc_d + beta_eta[i]                                           # 3.207 (beta_d = beta)
        phi = st[S_PHI, i]
        phidot = 0.0
        Kbar = K
        if varying:
            bi = beta_ii[i]
            # per-channel branch test as derived (3.208/3.209 with the branches the right way round)
            if Kd >= lam[i] * phi / bi:
                phidot = bi * Kd - lam[i] * phi
                Kbar = K - phidot / bi
            else:
                phidot = Kd / bi - lam[i] * phi / (bi * bi)
                Kbar = K - bi * phidot
        s = work[_W_S, i]
        if use_sign:
            sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        else:
            if phi == 0.0:
                return STEP_ZERO_DIVISION
            x = s / phi
            x = x if x < 1.0 else 1.0                                     # min(1, x): 1 for nan, as Python's
            sw = x if x > -1.0 else -1.0
        work[_W_PHIDOT, i] = phidot
        work[_W_KBAR, i] = Kbar
        work[_W_V, i] = -work[_W_E2, i] - lam[i] * work[_W_E1, i] - Kbar * sw
        a_s = abs(s)
        b = N_DIAG * i
        diag[b] = s
        diag[b + 1] = work[_W_SDOT, i]
        diag[b + 2] = phi
        diag[b + 3] = phidot
        diag[b + 4] = K
        diag[b + 5] = Kbar
        diag[b + 6] = B[i, i]
        diag[b + 7] = 1.0 if s * work[_W_SDOT, i] <= (phidot - ch[C_ETA, i]) * a_s else 0.0
        diag[b + 8] = work[_W_EPS, i]
        diag[b + 9] = work[_W_E0, i]
        diag[b + 10] = 1.0 if a_s < phi else 0.0
    Binv = mat[M_BINV]
    double = p[P_DOUBLE] != 0.0
    dt = p[P_DT]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += Binv[i, j] * work[_W_V, j]
        mem = 2.0 * work[_W_M2, i] - work[_W_M1, i] if double else work[_W_M2, i]
        u[i] = acc + mem                                                   # 3.205
        st[S_PHI, i] = st[S_PHI, i] + dt * work[_W_PHIDOT, i]
        if order1:
            st[S_E_INT, i] = work[_W_E0, i] + dt * work[_W_E1, i]
        st[S_U2, i] = st[S_U1, i]
        st[S_U1, i] = u[i]
    return STEP_OK
