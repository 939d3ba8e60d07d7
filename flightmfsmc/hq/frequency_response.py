"""Frequency responses: of a continuous state-space model, and from a sweep run's time history.

Owns :func:`frequency_response_from_ss` and :func:`frequency_response_from_log`, pure array
functions (numpy only).  It knows nothing of the Level tables or of the LOES fits that use its
results, and must not import the other :mod:`flightmfsmc.hq` modules, a scenario or a run.
"""
from __future__ import annotations

import numpy as np

__all__ = ["frequency_response_from_ss", "frequency_response_from_log"]


def frequency_response_from_ss(A, B, C, D, w, input=None, output=None):
    """``H(jw) = C (jw I - A)^-1 B + D`` of a continuous state-space model.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time matrices (n x n, n x m, q x n, q x m), e.g. a closed loop.
    w : array_like
        Frequencies (rad/s).
    input, output : int, optional
        Column of ``B`` and row of ``C``; when both are given the result is the
        single transfer function.

    Returns
    -------
    ndarray of complex
        Shape ``(q, m, len(w))``, or ``(len(w),)`` for one input and output.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if input is not None:
        B, D = B[:, [input]], D[:, [input]]
    if output is not None:
        C, D = C[[output], :], D[[output], :]
    n = A.shape[0]
    H = np.empty((C.shape[0], B.shape[1], w.size), dtype=complex)
    eye = np.eye(n)
    for i, wi in enumerate(w):
        H[:, :, i] = C @ np.linalg.solve(1j * wi * eye - A, B) + D
    if input is not None and output is not None:
        return H[0, 0]
    return H


def frequency_response_from_log(t, u, y, w, detrend="initial"):
    """Frequency response ``H(jw) = Y(jw) / U(jw)`` from a sweep's time history.

    ``U`` and ``Y`` are the Fourier transforms of the whole records evaluated
    at each requested frequency by a direct sum (no FFT grid, no window):
    ``X(jw) = sum_k x_k exp(-j w t_k) dt_k``.  For a linear system at rest at
    both ends of the record (a sweep followed by a quiet tail long enough for
    the response to settle) the ratio is the system's response at ``w`` up to
    sampling effects, however short the record is against ``1/w``.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    u : array_like
        Input (e.g. the pilot command), same length.
    y : array_like
        Output (e.g. the roll rate), same length.
    w : array_like
        Frequencies (rad/s) at which to estimate ``H``.
    detrend : {"initial", None}
        ``"initial"`` subtracts the first sample of ``u`` and of ``y`` (a record
        starting at a trim point); ``None`` uses the signals as they are.

    Returns
    -------
    ndarray of complex
        ``H`` at each ``w`` (output unit per input unit).

    Raises
    ------
    ValueError
        Mismatched lengths, fewer than 3 samples, non-finite samples, or an
        unknown ``detrend``.
    """
    t = np.asarray(t, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if not (t.size == u.size == y.size) or t.size < 3:
        raise ValueError(f"t, u and y must have the same length (>= 3), got {t.size}, {u.size}, {y.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError("t, u and y must be finite")
    if detrend == "initial":
        u, y = u - u[0], y - y[0]
    elif detrend is not None:
        raise ValueError(f"detrend must be 'initial' or None, got {detrend!r}")
    dt = np.diff(t)
    weights = np.gradient(t) if np.ptp(dt) > 1e-9 * abs(dt.mean()) else np.ones_like(t)
    uw, yw = u * weights, y * weights
    H = np.empty(w.size, dtype=complex)
    for i, wi in enumerate(w):
        e = np.exp(-1j * wi * t)
        H[i] = (e @ yw) / (e @ uw)
    return H
