"""How the kernels are compiled: ``numba.njit(cache=True)`` with numpy's float error model.

Owns :func:`kernel` (a plain compiled function) and :func:`parallel_kernel` (the same with
``numba.prange`` run over the cores).  The error model is numpy's: a division by zero gives
``inf``/``nan`` instead of an exception (the kernels test their divisors themselves and return a
status, so compiled code and plain Python, under ``NUMBA_DISABLE_JIT=1``, behave alike).  No
``fastmath``: every float operation is the IEEE one the Python code does, in the same order, so
compiled and interpreted results are equal bit for bit.
"""
from __future__ import annotations

import numba

__all__ = ["JIT_DISABLED", "kernel", "parallel_kernel", "prange"]

JIT_DISABLED = bool(numba.config.DISABLE_JIT)
"""True when ``NUMBA_DISABLE_JIT=1``: every kernel is the plain Python function."""

prange = numba.prange


def kernel(fn):
    """``fn`` compiled with ``numba.njit(cache=True, error_model="numpy")`` (the function itself without JIT)."""
    return numba.njit(cache=True, error_model="numpy")(fn)


def parallel_kernel(fn):
    """As :func:`kernel`, with ``parallel=True``: its ``prange`` loops run over the cores."""
    return numba.njit(cache=True, error_model="numpy", parallel=True)(fn)
