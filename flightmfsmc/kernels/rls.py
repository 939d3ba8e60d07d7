"""The incremental recursive-least-squares step of the online identification, compiled.

One sample of the multi-output RLS of ``flightmfsmc.identification.IncrementalRLS`` on float
arrays: the parameters ``theta = [B_hat | A_hat]`` (m, n) and covariance ``P`` (n, n), advanced in
place; the previous sample ``prev`` and the current one ``cur`` (``ydot`` of the m outputs, then
the n regressors: the applied positions ``d``, then the measured states ``x``); the scalar state
``sc`` (``S_*``: forgetting factor, update flag, whether a previous sample exists); the a-priori
prediction errors ``err`` (m) and the scratch arrays ``inc`` (m + n: the increments over the step
divided by ``dt``, target then regressor), ``Pphi`` and ``gain`` (n).  With ``z, phi`` the
target and regressor increments::

    e     = z - theta phi                                   (a-priori error)
    lam   = clip(1 - (1 - lam_min)(1 - tr P / trace_max), lam_min, 1)   (bounded-gain forgetting)
    k     = P phi / (lam + phi^T P phi)
    theta = theta + e k^T,   P = sym((P - k (P phi)^T) / lam)

then the elementwise bounds and sign constraints on ``B_hat`` (the first ``m_in`` columns).  No
update in the dead zone (``|phi_d|_inf < min_excitation``) or on the first sample.  The float
operations are those of the numpy code it replaced, except that the matrix-vector products are
summed in index order here (numpy hands them to BLAS, whose order and fused multiply-adds may
differ in the last bit), and so is ``tr P`` (numpy sums 8 or more terms pairwise, another order,
from 8 regressors on).  Units: those of the identified derivatives and regressors, seconds.
Imports nothing of the package.
"""
from __future__ import annotations

import math

from .jit import kernel

__all__ = ["S_LAM", "S_UPDATED", "S_HAS_PREV", "N_SCALARS", "RLS_NO_SAMPLE", "RLS_DEAD_ZONE", "RLS_UPDATED",
           "RLS_NOT_FINITE", "rls_update", "project"]

S_LAM, S_UPDATED, S_HAS_PREV = range(3)
N_SCALARS = 3
RLS_NO_SAMPLE, RLS_DEAD_ZONE, RLS_UPDATED, RLS_NOT_FINITE = range(4)


@kernel
def project(theta, m_in, max_abs, signs, min_abs):
    """The bounds ``|B_ij| <= max_abs_ij`` and the sign constraints (``signs_ij`` of +1/-1: at least
    ``min_abs`` on that side of zero) on the first ``m_in`` columns of ``theta``, in place (``nan``
    stays ``nan``, as ``numpy.clip``/``maximum``/``minimum`` keep it)."""
    for i in range(theta.shape[0]):
        for j in range(m_in):
            v = theta[i, j]
            hi = max_abs[i, j]
            if v < -hi:
                v = -hi
            elif v > hi:
                v = hi
            s = signs[i, j]
            if s > 0 and v < min_abs:
                v = min_abs
            elif s < 0 and v > -min_abs:
                v = -min_abs
            theta[i, j] = v


@kernel
def rls_update(theta, P, prev, cur, sc, err, inc, Pphi, gain, m_in, dt, lam_min, trace_max, min_excitation,
               max_abs, signs, min_abs):
    """Take one sample; returns ``RLS_NO_SAMPLE`` (the first), ``RLS_DEAD_ZONE``, ``RLS_UPDATED`` or
    ``RLS_NOT_FINITE`` (the update made ``theta`` non-finite; it is kept, for the message).

    Parameters
    ----------
    theta, P : (m, n), (n, n) float
        Parameters and covariance (advanced in place).
    prev, cur : (m + n,) float
        The previous sample (replaced by ``cur``) and the current one.
    sc : (N_SCALARS,) float
        ``lam``, the update flag, 1.0 once a previous sample exists.
    err : (m,) float
        A-priori prediction errors (written when a previous sample exists).
    inc, Pphi, gain : (m + n,), (n,), (n,) float
        Scratch (``inc`` holds the sample's target and regressor afterwards).
    m_in : int
        Columns of ``theta`` that are ``B_hat``.
    dt, lam_min, trace_max, min_excitation : float
        Sample period (s), smallest forgetting factor, bound of ``tr P``, dead zone (input unit/s).
    max_abs, signs : (m, m_in) float
        Bounds and sign constraints of :func:`project`; ``min_abs`` their margin.
    """
    m = err.shape[0]
    n = P.shape[0]
    first = sc[S_HAS_PREV] == 0.0
    for i in range(cur.shape[0]):
        if not first:
            inc[i] = (cur[i] - prev[i]) / dt
        prev[i] = cur[i]
    sc[S_HAS_PREV] = 1.0
    sc[S_UPDATED] = 0.0
    if first:
        return RLS_NO_SAMPLE
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += theta[i, j] * inc[m + j]
        err[i] = inc[i] - acc
    amax = abs(inc[m])
    for j in range(1, m_in):
        a = abs(inc[m + j])
        if a != a or a > amax:
            amax = a
        if amax != amax:
            break
    if amax < min_excitation:
        return RLS_DEAD_ZONE
    tr = P[0, 0]
    for i in range(1, n):
        tr += P[i, i]
    lam = 1.0 - (1.0 - lam_min) * (1.0 - tr / trace_max)
    # max(lam_min, lam), lam_min for nan (tr P >= 0 keeps lam >= lam_min anyway)
    lam = lam if lam > lam_min else lam_min
    lam = lam if lam < 1.0 else 1.0                   # min(1, lam)
    den = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * inc[m + j]
        Pphi[i] = acc
        den += inc[m + i] * acc
    den = lam + den
    for j in range(n):
        gain[j] = Pphi[j] / den
    for i in range(m):
        for j in range(n):
            theta[i, j] += err[i] * gain[j]
    for i in range(n):
        for j in range(i, n):
            a = (P[i, j] - gain[i] * Pphi[j]) / lam
            b = (P[j, i] - gain[j] * Pphi[i]) / lam
            v = 0.5 * (a + b)                          # symmetric against round-off
            P[i, j] = v
            P[j, i] = v
    project(theta, m_in, max_abs, signs, min_abs)
    sc[S_LAM] = lam
    sc[S_UPDATED] = 1.0
    for i in range(m):
        for j in range(n):
            if not math.isfinite(theta[i, j]):
                return RLS_NOT_FINITE
    return RLS_UPDATED
