"""The PI/PID rate-loop step of one channel (the baseline of ``flightmfsmc.controllers.pid``), compiled.

One channel, one controller step, on three float arrays indexed by a row (so one array holds the
laws of many channels and runs): the constants ``p`` (layout ``P_*``, built by
:func:`pid_parameters`), the state ``st`` (``S_*``: integrator, filtered derivative, the previous
output) and the diagnostics ``diag`` (``N_DIAG`` values: ``-e``, ``I``, ``P``, ``D``, ``u_ff`` and
the clamping flag).  The law, with ``e = y_d - y`` and backward differences at the step ``dt``::

    D   = (T_f D - K_d (y - y_prev)) / (T_f + dt)     (derivative on the output, first-order filter)
    u   = sat_L(K_p e + I + D + ydot_d / b)           (feedforward when switched on)
    I  += K_i dt e                                    (unless clamped: saturated and growing)

The float operations are those of the plain-Python law it replaced, in the same order.  Units: the
channel's (input units per unit of ``y`` for ``K_p``), seconds.  Imports nothing of the package.
"""
from __future__ import annotations

import numpy as np

from .jit import inline_kernel

__all__ = ["P_DT", "P_KP", "P_KI", "P_KD", "P_TF", "P_B", "P_FF", "P_LIMIT", "P_ANTI_WINDUP", "N_PARAMS",
           "S_I", "S_D", "S_Y_PREV", "S_HAS_Y_PREV", "N_STATE", "N_DIAG", "pid_parameters", "pid_step"]

P_DT, P_KP, P_KI, P_KD, P_TF, P_B, P_FF, P_LIMIT, P_ANTI_WINDUP = range(9)
N_PARAMS = 9
S_I, S_D, S_Y_PREV, S_HAS_Y_PREV = range(4)
N_STATE = 4
N_DIAG = 6


def pid_parameters(dt, K_p, K_i, K_d, T_f, b, feedforward, limit, anti_windup):
    """The constants array ``p`` of :func:`pid_step` (plain Python, no validation).

    Parameters
    ----------
    dt : float
        Controller step (s).
    K_p, K_i, K_d : float
        Gains.
    T_f : float
        Derivative filter time constant (s), ``> 0``.
    b : float
        Effectiveness of the feedforward ``ydot_d / b``.
    feedforward, anti_windup : bool
    limit : float
        Actuator position limit (input unit), ``inf`` for none.
    """
    p = np.empty(N_PARAMS)
    p[P_DT], p[P_KP], p[P_KI], p[P_KD], p[P_TF], p[P_B] = dt, K_p, K_i, K_d, T_f, b
    p[P_FF] = 1.0 if feedforward else 0.0
    p[P_LIMIT] = limit
    p[P_ANTI_WINDUP] = 1.0 if anti_windup else 0.0
    return p


@inline_kernel
def pid_step(p, st, diag, row, y, yd, ydotd):
    """One step of the PID law of row ``row`` of ``p`` (N, N_PARAMS), ``st`` (N, N_STATE) and
    ``diag`` (N, N_DIAG); returns the command (input unit).

    Parameters
    ----------
    y : float
        Measured output.
    yd, ydotd : float
        Desired output and its derivative.
    """
    pr = p[row]
    s = st[row]
    e = yd - y
    dt = pr[P_DT]
    K_d = pr[P_KD]
    if K_d != 0.0:
        dy = y - s[S_Y_PREV] if s[S_HAS_Y_PREV] != 0.0 else 0.0
        s[S_D] = (pr[P_TF] * s[S_D] - K_d * dy) / (pr[P_TF] + dt)
    s[S_Y_PREV] = y
    s[S_HAS_Y_PREV] = 1.0
    P = pr[P_KP] * e
    ff = ydotd / pr[P_B] if pr[P_FF] != 0.0 else 0.0
    raw = P + s[S_I] + s[S_D] + ff
    lim = pr[P_LIMIT]
    u = lim if raw > lim else (-lim if raw < -lim else raw)
    K_i = pr[P_KI]
    clamped = raw != u and pr[P_ANTI_WINDUP] != 0.0 and (raw > 0) == (K_i * e > 0)
    d = diag[row]
    d[0] = -e
    d[1] = s[S_I]
    d[2] = P
    d[3] = s[S_D]
    d[4] = ff
    d[5] = 1.0 if clamped else 0.0
    if not clamped:
        s[S_I] += K_i * dt * e
    return u
