"""The linear plant step: ``x <- Ad x + Bd d``, ``y = C x + D d`` (plain functions, compiled).

``Ad, Bd`` are the exact zero-order-hold discretization of the continuous ``A, B`` at the plant step
(computed once, outside, by ``flightmfsmc.discretize.zoh``); ``C, D`` are the continuous output
matrices, so an output row equal to a state's rows of ``A`` and ``B`` (``pdot_radps2``) is that
state's time derivative.  Each row is summed left to right, the state terms first, exact zero
coefficients skipped and the first term not added to ``0.0`` (the sign of a zero result and a
``0 * inf`` are then those of the terms that are there).  Units: the model's (SI, radians).
Imports nothing of the package.
"""
from __future__ import annotations

from .jit import kernel

__all__ = ["affine", "linear_step", "linear_output"]


@kernel
def affine(M, N, x, d, out):
    """``out = M x + N d`` row by row, left to right, exact zero coefficients skipped.

    Parameters
    ----------
    M : ndarray, shape (r, n)
    N : ndarray, shape (r, m)
    x : ndarray, shape (n,)
    d : ndarray, shape (m,)
    out : ndarray, shape (r,)
        Written; must not be ``x`` or ``d``.
    """
    for i in range(M.shape[0]):
        acc = 0.0
        first = True
        for j in range(M.shape[1]):
            c = M[i, j]
            if c != 0.0:
                if first:
                    acc = c * x[j]
                    first = False
                else:
                    acc = acc + c * x[j]
        for j in range(N.shape[1]):
            c = N[i, j]
            if c != 0.0:
                if first:
                    acc = c * d[j]
                    first = False
                else:
                    acc = acc + c * d[j]
        out[i] = acc


@kernel
def linear_step(Ad, Bd, C, D, x, d, x_next, y):
    """One plant step: ``x_next = Ad x + Bd d``, then ``y = C x_next + D d``.

    Parameters
    ----------
    Ad, Bd : ndarray, shapes (n, n), (n, m)
        Discrete state and input matrices.
    C, D : ndarray, shapes (q, n), (q, m)
        Output matrices.
    x : ndarray, shape (n,)
        State at ``t_k`` (model units).
    d : ndarray, shape (m,)
        Input held over ``[t_k, t_{k+1}]`` (the actuator positions ``d[k+1]``).
    x_next, y : ndarray, shapes (n,), (q,)
        Written: state and outputs at ``t_{k+1}``.
    """
    affine(Ad, Bd, x, d, x_next)
    affine(C, D, x_next, d, y)


@kernel
def linear_output(C, D, x, d, y):
    """``y = C x + D d`` (the outputs of a state, e.g. at reset with ``d = 0``)."""
    affine(C, D, x, d, y)
