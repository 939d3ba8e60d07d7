"""The sensor models' steps, as plain functions over state arrays (compiled).

A run's sensors are a list of stages applied in order to its measurement vector (the plant's outputs,
then its inputs) once per plant step (:func:`sensors_measure`): ``ST_CHAIN`` (a signal's chain of
bias, white noise, bias walk, quantization, sample-and-hold and delay, fed with the true value),
then the derived rate derivatives fed with the measured rate -- ``ST_DIFF`` (backward difference),
``ST_FDIFF`` (the difference through a unity-gain low-pass) and ``ST_LEVANT`` (Levant's first-order
differentiator, explicit Euler) -- then ``ST_SYNC`` (an actuator position given the delay of an
acceleration source: the mean over its sample period, its delay, its filter).  Each stage runs at
the sample instants of its rate (every ``every`` plant steps, the first call included) and holds its
output in between.  White noise is read from a buffer of standard normal draws the caller fills
from the stage's own seeded generator (two draws at most per sample: the noise, then the bias
walk).  The definitions, parameters and validation are :mod:`flightmfsmc.sensors`'s; these are its
steps, written once for the per-step loop (through its classes) and the compiled closed loop.
Units: the signals' own, seconds.  Imports nothing of the package.
"""
from __future__ import annotations

import math

from .jit import inline_kernel, kernel
from .ring import ring_push_pop

__all__ = ["ST_CHAIN", "ST_DIFF", "ST_FDIFF", "ST_LEVANT", "ST_SYNC", "IP_EVERY", "IP_DELAY", "IP_ORDER", "N_IP",
           "FP_SIGMA", "FP_WALK", "FP_QUANTUM", "FP_TS", "FP_C0", "FP_C1", "FP_A00", "FP_A01", "FP_A10", "FP_A11",
           "FP_B0", "FP_B1", "N_FP", "IS_K", "IS_HEAD", "IS_STARTED", "IS_SET", "IS_WHEAD", "N_IS", "FS_HELD",
           "FS_B", "FS_PREV", "FS_S0", "FS_S1", "FS_Z0", "FS_Z1", "N_FS", "SENSOR_OK", "SENSOR_FLOOR_INF",
           "SENSOR_FLOOR_NAN", "stage_step", "sensors_measure", "stage_call", "measure_call"]

ST_CHAIN, ST_DIFF, ST_FDIFF, ST_LEVANT, ST_SYNC = 0, 1, 2, 3, 4
# integer parameters per stage: sample period (plant steps), delay (samples), low-pass order (0: none)
IP_EVERY, IP_DELAY, IP_ORDER = 0, 1, 2
N_IP = 3
# float parameters per stage (and run): noise and bias-walk sigma per sample, quantum, sample period,
# Levant's lambda0 L and lambda1 sqrt(L), the low-pass's discrete Ad (row-major) and Bd
FP_SIGMA, FP_WALK, FP_QUANTUM, FP_TS, FP_C0, FP_C1, FP_A00, FP_A01, FP_A10, FP_A11, FP_B0, FP_B1 = range(12)
N_FP = 12
# integer state per stage: calls so far, delay-line head, delay line started, previous sample / Levant
# state set (or the synchroniser's window filled), the window's head
IS_K, IS_HEAD, IS_STARTED, IS_SET, IS_WHEAD = range(5)
N_IS = 5
# float state: held output, bias, previous sample, low-pass state, Levant's z0, z1
FS_HELD, FS_B, FS_PREV, FS_S0, FS_S1, FS_Z0, FS_Z1 = range(7)
N_FS = 7
# what a measurement step returns: ok, or a quantized value that is not finite (Python's math.floor raises
# OverflowError on an infinity, ValueError on a nan: the per-step loop stops the run there)
SENSOR_OK, SENSOR_FLOOR_INF, SENSOR_FLOOR_NAN = 0, 1, 2


@inline_kernel
def _delay(x, n, line, ist, r, s):
    """``x`` through stage ``s``'s delay line of ``n`` samples (:func:`~.ring.ring_push_pop`, filled with the
    first sample it sees)."""
    if ist[r, s, IS_STARTED] == 0:
        for t in range(n):
            line[r, s, t] = x
        ist[r, s, IS_HEAD] = 0
        ist[r, s, IS_STARTED] = 1
    out, ist[r, s, IS_HEAD] = ring_push_pop(line[r, s], ist[r, s, IS_HEAD], n, x)
    return out


@inline_kernel
def _lowpass(x, order, fp, fst, r, s):
    """One sample of stage ``s``'s low-pass (``flightmfsmc.sensors.LowPass``): the state advanced with ``x``,
    the output read after the update."""
    if order == 1:
        y = fp[r, s, FP_A00] * fst[r, s, FS_S0] + fp[r, s, FP_B0] * x
        fst[r, s, FS_S0] = y
        return y
    s0, s1 = fst[r, s, FS_S0], fst[r, s, FS_S1]
    n0 = fp[r, s, FP_A00] * s0 + fp[r, s, FP_A01] * s1 + fp[r, s, FP_B0] * x
    n1 = fp[r, s, FP_A10] * s0 + fp[r, s, FP_A11] * s1 + fp[r, s, FP_B1] * x
    fst[r, s, FS_S0] = n0
    fst[r, s, FS_S1] = n1
    return n0


@inline_kernel
def stage_step(kind, v, ip, fp, ist, fst, line, win, nb, ni, r, s):
    """Stage ``s`` of run ``r`` fed with ``v``: ``(output, SENSOR_*)``.

    Parameters (R runs, S stages)
    ----------
    kind : int
        ``ST_*``.
    v : float
        The true value (``ST_CHAIN``), the measured rate (derived stages) or the measured position
        (``ST_SYNC``).
    ip : ndarray, shape (S, N_IP) int64
    fp : ndarray, shape (R, S, N_FP)
    ist, fst : ndarray, shapes (R, S, N_IS) int64 and (R, S, N_FS)
        State (``IS_*``, ``FS_*``).
    line, win : ndarray, shapes (R, S, delay + 1) and (R, S, every)
        Delay lines and the synchronisers' windows of the last ``every`` positions.
    nb, ni : ndarray, shapes (R, S, n) and (R, S) int64
        Standard normal draws of each stage and the next one to read.
    """
    every = ip[s, IP_EVERY]
    k = ist[r, s, IS_K]
    if kind == ST_SYNC:
        # the window of the last `every` positions (before t = 0 the position was where it is now)
        if ist[r, s, IS_SET] == 0:
            for t in range(every):
                win[r, s, t] = v
            ist[r, s, IS_WHEAD] = 0
            ist[r, s, IS_SET] = 1
        wh = ist[r, s, IS_WHEAD]
        win[r, s, wh] = v           # append: the oldest dropped
        wh = (wh + 1) % every
        ist[r, s, IS_WHEAD] = wh
    ist[r, s, IS_K] = k + 1
    if k % every != 0:
        return fst[r, s, FS_HELD], SENSOR_OK
    code = SENSOR_OK
    if kind == ST_CHAIN:
        x = v + fst[r, s, FS_B]
        sigma = fp[r, s, FP_SIGMA]
        if sigma != 0.0:
            x += sigma * nb[r, s, ni[r, s]]
            ni[r, s] += 1
        walk = fp[r, s, FP_WALK]
        if walk != 0.0:
            fst[r, s, FS_B] += walk * nb[r, s, ni[r, s]]
            ni[r, s] += 1
        q = fp[r, s, FP_QUANTUM]
        if q != 0.0:
            y = x / q + 0.5
            if math.isinf(y):
                code = SENSOR_FLOOR_INF
            elif y != y:
                code = SENSOR_FLOOR_NAN
            x = q * math.floor(y) if code == SENSOR_OK else y
        n = ip[s, IP_DELAY]
        if n > 0:
            x = _delay(x, n, line, ist, r, s)
    elif kind == ST_SYNC:
        if every > 1:
            wh = ist[r, s, IS_WHEAD]
            acc = 0.0                 # Python's sum from 0, oldest first
            for t in range(every):
                acc = acc + win[r, s, (wh + t) % every]
            x = acc / every
        else:
            x = v
        n = ip[s, IP_DELAY]
        if n > 0:
            x = _delay(x, n, line, ist, r, s)
        order = ip[s, IP_ORDER]
        if order > 0:
            if k == 0:       # start at steady state on the first position (the filter starts at rest)
                fst[r, s, FS_S0] = x
                fst[r, s, FS_S1] = 0.0
            x = _lowpass(x, order, fp, fst, r, s)
    elif kind == ST_LEVANT:
        if ist[r, s, IS_SET] == 0:
            fst[r, s, FS_Z0] = v
            fst[r, s, FS_Z1] = 0.0
            ist[r, s, IS_SET] = 1
            x = 0.0
        else:
            e = fst[r, s, FS_Z0] - v
            sgn = 1.0 if e > 0 else (-1.0 if e < 0 else 0.0)
            z1 = fst[r, s, FS_Z1]
            ts = fp[r, s, FP_TS]
            fst[r, s, FS_Z0] += ts * (z1 - fp[r, s, FP_C1] * math.sqrt(abs(e)) * sgn)
            x = z1 - ts * fp[r, s, FP_C0] * sgn
            fst[r, s, FS_Z1] = x
    else:       # the backward difference, then (ST_FDIFF) the low-pass
        if ist[r, s, IS_SET] == 0:
            x = 0.0
            ist[r, s, IS_SET] = 1
        else:
            x = (v - fst[r, s, FS_PREV]) / fp[r, s, FP_TS]
        fst[r, s, FS_PREV] = v
        if kind == ST_FDIFF:
            x = _lowpass(x, ip[s, IP_ORDER], fp, fst, r, s)
    fst[r, s, FS_HELD] = x
    return x, code


@inline_kernel
def sensors_measure(Y, Dp, Ym, Dm, sk, sti, ssrc, ip, fp, ist, fst, line, win, nb, ni, r):
    """Run ``r``'s measured outputs ``Ym[r]`` and positions ``Dm[r]`` from its true ones ``Y[r]``, ``Dp[r]``
    through its stages in order (``flightmfsmc.sensors.SensorSuite.measure``); ``SENSOR_*``.

    ``sk, sti, ssrc`` (S,) int64: each stage's kind, the measurement it writes and the one a derived stage
    reads (an index below ``q`` is an output, else ``q`` + an input); other arrays as :func:`stage_step`.
    """
    q = Y.shape[1]
    for i in range(q):
        Ym[r, i] = Y[r, i]
    for i in range(Dp.shape[1]):
        Dm[r, i] = Dp[r, i]
    for s in range(sk.shape[0]):
        kind = sk[s]
        i = sti[s]
        j = i if kind == ST_CHAIN or kind == ST_SYNC else ssrc[s]
        if kind == ST_CHAIN:
            v = Y[r, j] if j < q else Dp[r, j - q]
        else:
            v = Ym[r, j] if j < q else Dm[r, j - q]
        x, code = stage_step(kind, v, ip, fp, ist, fst, line, win, nb, ni, r, s)
        if code != SENSOR_OK:
            return code
        if i < q:
            Ym[r, i] = x
        else:
            Dm[r, i - q] = x
    return SENSOR_OK


@kernel
def stage_call(kind, v, ip, fp, ist, fst, line, win, nb, ni):
    """:func:`stage_step` of the one stage and run of the arrays (the sensor classes' call)."""
    return stage_step(kind, v, ip, fp, ist, fst, line, win, nb, ni, 0, 0)


@kernel
def measure_call(Y, Dp, Ym, Dm, sk, sti, ssrc, ip, fp, ist, fst, line, win, nb, ni, r):
    """:func:`sensors_measure` of run ``r`` (a sensor suite's step, the closed loop's start)."""
    return sensors_measure(Y, Dp, Ym, Dm, sk, sti, ssrc, ip, fp, ist, fst, line, win, nb, ni, r)
