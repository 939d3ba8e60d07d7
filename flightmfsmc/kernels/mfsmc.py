"""The SISO model-free sliding mode control law step (thesis 3.148-3.153, 3.228-3.237), compiled.

One channel, one controller step, on three float arrays: the law's constants ``p`` (layout
``P_*``, built by :func:`law_parameters`), its state ``st`` (layout ``S_*``, initial values by
:func:`law_initial_state`) and its diagnostics ``diag`` (13 values, the order of
``flightmfsmc.controllers.mfsmc.SisoMfsmcLaw.diagnostic_names``).  The float operations are
those of the law as the project derived it (docs/method.md), in the same order.

Orders: 1 is the rate law, ``s = e + lambda int(e)`` (3.237), 2 the second-order law,
``s = edot + lambda e`` (3.101).  Memory readings (the term added to the equivalent control):
``command2`` ``2 u[k-1] - u[k-2]`` (printed 3.148), ``command1`` ``u[k-1]``, ``actuator2``
``2 d[k] - d[k-1]``, ``actuator1`` ``d[k]``.  The thesis estimator of ``g_hat`` (3.228-3.236,
online identification of the input gain with bounded forgetting ``lambda_f = lambda0 (1 -
|P|/k0)``) runs when switched on.  Units: those of the channel's signals (rad, rad/s, rad/s^2 for
a rate channel), seconds, 1/s for ``lambda`` and ``lambda_f``.  Imports nothing of the package.
"""
from __future__ import annotations

import math

import numpy as np

from .jit import inline_kernel

__all__ = ["P_LAM", "P_DT", "P_BETA", "P_C_B", "P_C_EPS", "P_C_BETA1", "P_BETA_ETA", "P_ETA", "P_ORDER1",
           "P_USE_ACT", "P_DOUBLE", "P_VARYING", "P_USE_SIGN", "P_ESTIMATE", "P_EST_SIGN", "P_INSIDE_MODE",
           "P_LAMBDA0", "P_K0", "P_BOUNDED", "N_PARAMS", "S_G_HAT", "S_P", "S_E_INT", "S_M1", "S_M2",
           "S_D_PREV", "S_HAS_D_PREV", "S_PHI", "N_STATE", "N_DIAG", "D_B_HAT", "D_PHI", "D_OK", "D_INSIDE",
           "STEP_OK", "STEP_ZERO_DIVISION", "memory_flags", "law_parameters", "law_initial_state", "siso_mfsmc_step"]

# constants (p)
P_LAM, P_DT, P_BETA, P_C_B, P_C_EPS, P_C_BETA1, P_BETA_ETA, P_ETA = 0, 1, 2, 3, 4, 5, 6, 7
P_ORDER1, P_USE_ACT, P_DOUBLE, P_VARYING, P_USE_SIGN, P_ESTIMATE, P_EST_SIGN = 8, 9, 10, 11, 12, 13, 14
P_INSIDE_MODE, P_LAMBDA0, P_K0, P_BOUNDED = 15, 16, 17, 18
N_PARAMS = 19
# state (st)
S_G_HAT, S_P, S_E_INT, S_M1, S_M2, S_D_PREV, S_HAS_D_PREV, S_PHI = 0, 1, 2, 3, 4, 5, 6, 7
N_STATE = 8
# diagnostics (diag): s, sdot, phi, phidot, K, Kbar, b_hat, P, lambda_f, ok, eps_hat, e0, inside
N_DIAG = 13
D_B_HAT, D_PHI, D_OK, D_INSIDE = 6, 2, 9, 12
# status of a step
STEP_OK, STEP_ZERO_DIVISION = 0, 1


def memory_flags(memory):
    """``(use_actuator, double)`` of a memory reading, as 1.0/0.0: the ``actuator*`` readings take the
    applied positions, the ``*2`` readings the two-step term ``2 m[k-1] - m[k-2]`` (3.148)."""
    return (1.0 if memory.startswith("actuator") else 0.0,
            1.0 if memory in ("command2", "actuator2") else 0.0)


def law_parameters(dt, order, lam, eta, sigma_u, g_upp, g_low, memory, varying, use_sign, estimator,
                   est_sign, inside_mode, lambda0, k0, bounded):
    """The constants array ``p`` of :func:`siso_mfsmc_step` (plain Python, no validation).

    Parameters
    ----------
    dt : float
        Controller step (s).
    order : {1, 2}
    lam, eta, sigma_u, g_upp, g_low : float
        ``lambda`` (1/s), ``eta`` (units of ``e2``), the memory-error bound (3.100) and the bound fractions.
    memory : str
        ``command2``, ``command1``, ``actuator2`` or ``actuator1``.
    varying, use_sign, estimator : bool
        Varying boundary layer (3.153), ``sign(s)`` switching, the thesis estimator (3.228-3.236).
    est_sign : float
        ``-1.0`` (the printed sign of 3.230) or ``+1.0``.
    inside_mode : int
        ``e_l`` inside the layer: 0 as is, 1 zero, 2 negated (3.233-3.234).
    lambda0, k0 : float
        Maximum forgetting rate (1/s) and gain bound; ``bounded``: ``lambda_f = lambda0 (1 - |P|/k0)`` (3.236).
    """
    beta = math.sqrt((1.0 + g_upp) / (1.0 - g_low))            # sqrt(b_upp/b_low), constant
    c_b = math.sqrt((1.0 + g_upp) * (1.0 - g_low))             # b_hat = g_hat c_b
    p = np.empty(N_PARAMS)
    p[P_LAM], p[P_DT], p[P_BETA], p[P_C_B] = lam, dt, beta, c_b
    p[P_C_EPS] = abs(beta * (1.0 + sigma_u) - 1.0)
    p[P_C_BETA1] = abs(beta - 1.0)
    p[P_BETA_ETA] = beta * eta
    p[P_ETA] = eta
    p[P_ORDER1] = 1.0 if order == 1 else 0.0
    p[P_USE_ACT], p[P_DOUBLE] = memory_flags(memory)
    p[P_VARYING] = 1.0 if varying else 0.0
    p[P_USE_SIGN] = 1.0 if use_sign else 0.0
    p[P_ESTIMATE] = 1.0 if estimator else 0.0
    p[P_EST_SIGN] = est_sign
    p[P_INSIDE_MODE] = float(inside_mode)
    p[P_LAMBDA0], p[P_K0] = lambda0, k0
    p[P_BOUNDED] = 1.0 if bounded else 0.0
    return p


def law_initial_state(lam, eta, b_upp0, b_low0, P0, varying, phi_const):
    """The state array ``st`` at reset: ``g_hat(0) = sqrt(b_upp0 b_low0)`` (sign of ``b_upp0``), ``P0``,
    zero integral and memory, no previous ``d``, ``phi(0) = beta0^2 eta/lambda`` (3.153 with
    ``K_d(0) = beta0 eta``, ``beta0 = sqrt(b_upp0/b_low0)``) or ``phi_const``."""
    st = np.zeros(N_STATE)
    st[S_G_HAT] = math.copysign(math.sqrt(b_upp0 * b_low0), b_upp0)
    st[S_P] = P0
    beta0 = math.sqrt(b_upp0 / b_low0)
    st[S_PHI] = beta0 * beta0 * eta / lam if varying else phi_const
    return st


@inline_kernel
def siso_mfsmc_step(p, st, diag, i, y, ydot, yddot, d, yd, ydotd, yddotd):
    """One controller step of the SISO MFSMC law, law ``i`` of the arrays (row ``i``).

    Parameters
    ----------
    p : ndarray, shape (L, N_PARAMS)
        Constants (:func:`law_parameters`), one row per law.
    st : ndarray, shape (L, N_STATE)
        State, row ``i`` advanced in place: ``g_hat``, estimator gain ``P``, error integral (order 1),
        command memory ``u[k-2], u[k-1]``, previous applied position, its presence flag, boundary layer ``phi``.
    diag : ndarray, shape (L, N_DIAG)
        Row ``i`` written: ``s, sdot, phi, phidot, K, Kbar, b_hat, P, lambda_f, ok, eps_hat, e0, inside``.
    i : int
        The law (a single law: arrays of one row and ``i = 0``; rows, not slices, so a loop over many
        laws creates no array views).
    y, ydot, yddot : float
        Measured output and its derivatives (``yddot`` read by order 2 only).
    d : float
        Applied actuator position now (read by the ``actuator`` readings).
    yd, ydotd, yddotd : float
        Desired output and derivatives.

    Returns
    -------
    tuple
        ``(u, status)``: the command ``u[k]`` (3.148) and :data:`STEP_OK`, or
        :data:`STEP_ZERO_DIVISION` (``u`` is ``nan``) when the law would divide by a boundary layer
        or a ``b_hat`` of exactly zero (the Python law raised ``ZeroDivisionError`` there).
    """
    lam = p[i, P_LAM]
    dt = p[i, P_DT]
    beta = p[i, P_BETA]
    eta = p[i, P_ETA]
    order1 = p[i, P_ORDER1] != 0.0
    if order1:
        e1 = y - yd
        e0 = st[i, S_E_INT]
        e2 = ydot - ydotd
    else:
        e0 = y - yd
        e1 = ydot - ydotd
        e2 = yddot - yddotd
    s = e1 + lam * e0                      # 3.237 / 3.101
    sdot = e2 + lam * e1                   # 3.238 / 3.102
    if p[i, P_USE_ACT] != 0.0:
        m2 = d
        m1 = st[i, S_D_PREV] if st[i, S_HAS_D_PREV] != 0.0 else d
        st[i, S_D_PREV] = d
        st[i, S_HAS_D_PREV] = 1.0
    else:
        m1 = st[i, S_M1]
        m2 = st[i, S_M2]
    b_hat = st[i, S_G_HAT] * p[i, P_C_B]
    eps_hat = b_hat * (m2 - m1)            # 3.99
    a_eps = p[i, P_C_EPS] * abs(eps_hat)      # |beta(1 + sigma_u) - 1| |eps_hat|
    K = p[i, P_C_BETA1] * (abs(e2) + abs(lam * e1)) + a_eps + p[i, P_BETA_ETA]   # 3.149
    Kd = a_eps + p[i, P_BETA_ETA]                                            # 3.150 (beta_d = beta)
    phi = st[i, S_PHI]
    varying = p[i, P_VARYING] != 0.0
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
    if p[i, P_USE_SIGN] != 0.0:
        sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    else:
        if phi == 0.0:
            return math.nan, STEP_ZERO_DIVISION
        sw = s / phi
        if sw > 1.0:
            sw = 1.0
        elif sw < -1.0:
            sw = -1.0
    memory = 2.0 * m2 - m1 if p[i, P_DOUBLE] != 0.0 else m2
    if b_hat == 0.0:
        return math.nan, STEP_ZERO_DIVISION
    u = (-e2 - lam * e1 - Kbar * sw) / b_hat + memory                       # 3.148
    abs_s = abs(s)
    margin = (phidot - eta) * abs_s
    ok = 1.0 if s * sdot <= margin else 0.0                                 # 3.231
    inside = abs_s < phi
    P = st[i, S_P]
    lambda0 = p[i, P_LAMBDA0]
    lam_f = lambda0 * (1.0 - abs(P) / p[i, P_K0]) if p[i, P_BOUNDED] != 0.0 else lambda0
    diag[i, 0] = s
    diag[i, 1] = sdot
    diag[i, 2] = phi
    diag[i, 3] = phidot
    diag[i, 4] = K
    diag[i, 5] = Kbar
    diag[i, 6] = b_hat
    diag[i, 7] = P
    diag[i, 8] = lam_f
    diag[i, 9] = ok
    diag[i, 10] = eps_hat
    diag[i, 11] = e0
    diag[i, 12] = 1.0 if inside else 0.0
    if p[i, P_ESTIMATE] != 0.0:
        e_l = margin - s * sdot                                             # 3.232
        inside_mode = p[i, P_INSIDE_MODE]
        if inside and inside_mode != 0.0:
            e_l = 0.0 if inside_mode == 1.0 else -e_l                       # 3.234 (negate)
        st[i, S_G_HAT] = st[i, S_G_HAT] + p[i, P_EST_SIGN] * dt * P * abs_s * e_l    # 3.230, W = |s| (3.235)
        st[i, S_P] = P + dt * (lam_f * P - P * P * abs_s * abs_s)              # 3.236
    st[i, S_PHI] = phi + dt * phidot
    if order1:
        st[i, S_E_INT] = e0 + dt * e1
    st[i, S_M1] = m2
    st[i, S_M2] = u
    return u, STEP_OK
