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

__all__ = ["JIT_DISABLED", "kernel", "inline_kernel", "parallel_kernel", "prange"]

JIT_DISABLED = bool(numba.config.DISABLE_JIT)
"""True when ``NUMBA_DISABLE_JIT=1``: every kernel is the plain Python function."""

prange = numba.prange


def kernel(fn):
    """``fn`` compiled with ``numba.njit(cache=True, error_model="numpy")`` (the function itself without JIT)."""
    return numba.njit(cache=True, error_model="numpy")(fn)


def inline_kernel(fn):
    """As :func:`kernel`, with ``inline="always"``: a kernel calling it gets its body (numba IR inlining), not
    a call.  For the small step functions of the closed loop: a call passes every array as its exploded
    struct (pointer, shape, strides...) through the stack and stops the compiler from keeping values in
    registers across it.  The float operations are the same, in the same order (no numeric change)."""
    return numba.njit(cache=True, error_model="numpy", inline="always")(fn)


def parallel_kernel(fn):
    """As :func:`kernel`, with ``parallel=True``: its ``prange`` loops run over the cores."""
    return numba.njit(cache=True, error_model="numpy", parallel=True)(fn)
