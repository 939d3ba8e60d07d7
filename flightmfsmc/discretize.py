"""Exact zero-order-hold discretization of continuous LTI systems.

Owns the one function that turns continuous ``(A, B)`` into discrete
``(Ad, Bd)`` for an input held constant over each step, and the context that
runs such small LAPACK work on one BLAS thread (:func:`one_blas_thread`), and the memo of its
results (:data:`ZOH_MEMO_SIZE`).  Plants and command filters call it; it must not know about either.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm


__all__ = ["one_blas_thread", "zoh", "ZOH_MEMO_SIZE"]

_CONTROLLER = None

#: results of :func:`zoh` kept by their exact inputs (the bytes of ``A`` and ``B``, their shapes, ``dt``), at most
#: this many (the least recently used dropped first)
ZOH_MEMO_SIZE = 512


def one_blas_thread():
    """Context manager: the BLAS libraries of this process (numpy's, scipy's) on one thread, restored after.

    A matrix exponential of a few states is a handful of tiny LAPACK calls; with OpenBLAS threaded,
    they wake its worker threads, which then spin for about 0.1 s of CPU on the other cores (measured:
    one 6x6 ``expm`` cost 0.1 s of CPU on a 2-core machine after it returned), so every run's set-up
    took a core from whatever else ran.  threadpoolctl finds the libraries (OpenBLAS, MKL, BLIS) and
    sets their thread counts; its controller is made once, at the first call (about 10 ms), and each
    use costs about 25 us.  The results are the threaded ones bit for bit (checked in the tests on
    a lateral model of 4 states and 2 inputs).
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def zoh(A, B, dt):
    """Discretize ``xdot = A x + B u`` exactly for ``u`` held over each step.

    Uses the matrix exponential of the augmented matrix
    ``[[A, B], [0, 0]] * dt`` (Van Loan), so ``x[k+1] = Ad x[k] + Bd u[k]`` is
    exact at the sample instants.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous state matrix (1/s).
    B : array_like, shape (n, m)
        Continuous input matrix.
    dt : float
        Step (s), positive.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
        New arrays at every call (the caller may write into them).

    Notes
    -----
    A run's set-up discretizes the same few systems again and again (the plant, each command filter,
    once when the scenario is built and once more for the compiled loop; every run of a sweep or a
    notebook loop the same again).  The results are kept by the exact bytes of their inputs, so a
    repeated call returns copies of the arrays the first computed: the same bits, as ``expm`` on one
    BLAS thread is deterministic.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    if B.shape[0] != n:
        raise ValueError(f"B must have {n} rows to match A, got shape {B.shape}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    Ad, Bd = _zoh_kept(A.shape, B.shape, A.tobytes(), B.tobytes(), float(dt))
    return Ad.copy(), Bd.copy()


@functools.lru_cache(maxsize=ZOH_MEMO_SIZE)
def _zoh_kept(a_shape, b_shape, a_bytes, b_bytes, dt):
    """:func:`zoh` of the exact ``A`` and ``B`` given as bytes (float64, C order); its arrays are the memo's own."""
    n, m = b_shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = np.frombuffer(a_bytes).reshape(a_shape)
    M[:n, n:] = np.frombuffer(b_bytes).reshape(b_shape)
    with one_blas_thread():
        E = expm(M * dt)
    return E[:n, :n].copy(), E[:n, n:].copy()
