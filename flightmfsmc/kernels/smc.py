"""The model-based sliding mode rate-law step of one channel (``flightmfsmc.controllers.smc``), compiled.

One channel, one controller step, on float arrays indexed by a row (one array holds the laws of
many channels and runs): the constants ``p`` (``P_*``, built by :func:`smc_parameters`), the
model row ``f`` (the ``f_hat`` coefficients on the law's measured states, padded with zeros), the
state ``st`` (the error integral) and the diagnostics ``diag`` (``N_DIAG`` values: ``e``,
``int e``, ``s``, ``sdot``, ``phi``, ``K``, ``f_hat``, the sliding-condition and inside-layer
flags).  With ``e = y - y_d``, ``s = e + lambda int(e)`` (3.237)::

    v   = ydot_d - f_hat . x - lambda e               (3.36 for the rate law)
    K   = beta (F + eta) + (beta - 1) |v - dist|      (Slotine and Li 7.29)
    w   = v - K sat(s / phi)                          (3.24 with a constant layer, Kbar = K)

and returns ``w`` (the rate derivative asked of the inputs); the controller turns the channels'
``w`` into commands.  The float operations are those of the plain-Python law it replaced, in the
same order.  Units: the channel's, seconds, 1/s for ``lambda``.  Imports nothing of the package.
"""
from __future__ import annotations

import numpy as np

from .jit import kernel

__all__ = ["P_DT", "P_LAM", "P_ETA", "P_F", "P_PHI", "P_BETA", "P_USE_SIGN", "N_PARAMS", "S_E_INT", "N_STATE",
           "N_DIAG", "smc_parameters", "smc_step"]

P_DT, P_LAM, P_ETA, P_F, P_PHI, P_BETA, P_USE_SIGN = range(7)
N_PARAMS = 7
S_E_INT = 0
N_STATE = 1
N_DIAG = 9


def smc_parameters(dt, lam, eta, F, phi, beta, use_sign):
    """The constants array ``p`` of :func:`smc_step` (plain Python, no validation).

    Parameters
    ----------
    dt : float
        Controller step (s).
    lam, eta, F, phi : float
        Surface slope (1/s), reaching rate and model-error bound (units of ydot), layer (units of s).
    beta : float
        Gain margin of the effectiveness uncertainty.
    use_sign : bool
        ``sign(s)`` instead of ``sat(s/phi)``.
    """
    p = np.empty(N_PARAMS)
    p[P_DT], p[P_LAM], p[P_ETA], p[P_F], p[P_PHI], p[P_BETA] = dt, lam, eta, F, phi, beta
    p[P_USE_SIGN] = 1.0 if use_sign else 0.0
    return p


@kernel
def smc_step(p, f, st, diag, row, y, ydot, x, yd, ydotd, dist):
    """One step of the SMC law of row ``row``; returns ``w`` (units of ydot).

    Parameters
    ----------
    p, f, st, diag : (N, N_PARAMS), (N, n_f), (N, N_STATE), (N, N_DIAG) float
        Constants, model rows (``n_f`` at least the row's count of states), states and diagnostics
        of N laws.
    y, ydot : float
        Measured output and its derivative.
    x : (n_x,) float
        The law's measured states, as many as the row has coefficients (``f[row, :n_x]`` is read).
    yd, ydotd : float
        Desired output and its derivative.
    dist : float
        Known input disturbance (units of ydot) the caller subtracts from ``w``; the gain bound uses
        the full equivalent control ``v - dist``.
    """
    pr = p[row]
    fr = f[row]
    lam = pr[P_LAM]
    e = y - yd
    e_int = st[row, S_E_INT]
    s = e + lam * e_int
    sdot = ydot - ydotd + lam * e
    f_hat = 0.0
    for i in range(x.shape[0]):
        f_hat += fr[i] * x[i]
    v = ydotd - f_hat - lam * e
    beta = pr[P_BETA]
    K = beta * (pr[P_F] + pr[P_ETA]) + (beta - 1.0) * abs(v - dist)
    phi = pr[P_PHI]
    if pr[P_USE_SIGN] != 0.0:
        sw = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    else:
        q = s / phi
        q = q if q < 1.0 else 1.0                     # min(1, q): 1 for nan, as Python's
        sw = q if q > -1.0 else -1.0
    a_s = abs(s)
    d = diag[row]
    d[0] = e
    d[1] = e_int
    d[2] = s
    d[3] = sdot
    d[4] = phi
    d[5] = K
    d[6] = f_hat
    d[7] = 1.0 if s * sdot <= -pr[P_ETA] * a_s else 0.0          # 3.14 (3.21 with phidot = 0)
    d[8] = 1.0 if a_s < phi else 0.0
    st[row, S_E_INT] = e_int + pr[P_DT] * e
    return v - K * sw
