"""The incremental nonlinear dynamic inversion (INDI) rate-law step (``flightmfsmc.controllers.indi``), compiled.

``m`` channels, one controller step, with ``e = y - y_d`` and its integral ``e_int`` (forward
Euler at the step ``dt``)::

    nu = ydot_d - K_p e - K_i e_int              (virtual control, per channel)
    u  = d + B_hat^-1 (nu - ydot_meas)           (d: the applied actuator positions)

on float arrays: the gains ``K`` (2, m: ``K_p`` 1/s, ``K_i`` 1/s^2), ``B_hat`` and its inverse
(m, m; written by the caller, an online identification changes them between steps), the state
``e_int`` (m), the step's inputs ``inp`` (``I_*`` rows), the commands ``u`` and the per-channel
diagnostics ``diag`` (``e``, ``e_int``, ``nu``, ``B_hat_ii``).  The float operations are those of
the plain-Python law it replaced, in the same order.  Units: the channels'.  Imports nothing of
the package.
"""
from __future__ import annotations

from .jit import kernel

__all__ = ["I_Y", "I_YD", "I_YDOTD", "I_YDOT", "I_D", "N_INPUT", "N_DIAG", "indi_step"]

I_Y, I_YD, I_YDOTD, I_YDOT, I_D = range(5)
N_INPUT = 5
N_DIAG = 4


@kernel
def indi_step(K, B, Binv, dt, e_int, inp, u, diag):
    """One INDI step; ``e_int`` advanced in place, ``u`` and ``diag`` written.

    Parameters
    ----------
    K : (2, m) float
        ``K_p`` (1/s) and ``K_i`` (1/s^2) per channel.
    B, Binv : (m, m) float
        ``B_hat`` (rows: channel derivatives, columns: channel inputs) and its inverse.
    dt : float
        Controller step (s).
    e_int : (m,) float
        Integrals of ``y - y_d``.
    inp : (N_INPUT, m) float
        ``y``, ``y_d``, ``ydot_d``, the measured ``ydot`` and the applied positions ``d``.
    u : (m,) float
        Commands (written).
    diag : (N_DIAG m,) float
        Per channel ``e, e_int, nu, B_hat_ii`` (written).
    """
    m = u.shape[0]
    for i in range(m):
        e = inp[I_Y, i] - inp[I_YD, i]                  # tracking error y - y_d
        nu = inp[I_YDOTD, i] - K[0, i] * e - K[1, i] * e_int[i]
        b = N_DIAG * i
        diag[b] = e
        diag[b + 1] = e_int[i]
        diag[b + 2] = nu
        diag[b + 3] = B[i, i]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += Binv[i, j] * (diag[N_DIAG * j + 2] - inp[I_YDOT, j])
        u[i] = inp[I_D, i] + acc
    for i in range(m):
        e_int[i] = e_int[i] + dt * diag[N_DIAG * i]
