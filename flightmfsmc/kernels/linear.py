"""The linear plant step: ``x <- Ad x + Bd d``, ``y = C x + D d`` (plain functions, compiled).

``Ad, Bd`` are the exact zero-order-hold discretization of the continuous ``A, B`` at the plant step
(computed once, outside, by ``flightmfsmc.discretize.zoh``); ``C, D`` are the continuous output
matrices, so an output row equal to a state's rows of ``A`` and ``B`` (``pdot_radps2``) is that
state's time derivative.  Each row is summed left to right, the state terms first, exact zero
coefficients skipped and the first term not added to ``0.0`` (the sign of a zero result and a
``0 * inf`` are then those of the terms that are there).  The maps are kept as their non-zero
terms (:func:`affine_terms`, once per model), so a step touches only those.  Units: the model's
(SI, radians).  Imports nothing of the package.
"""
from __future__ import annotations

import numpy as np

from .jit import inline_kernel, kernel

__all__ = ["affine_terms", "affine", "linear_step", "linear_output"]


def affine_terms(M, N):
    """The non-zero terms of the maps ``x, d -> M x + N d`` of R models, row by row in summation order.

    Parameters
    ----------
    M : array_like, shape (R, rows, n)
    N : array_like, shape (R, rows, m)

    Returns
    -------
    cnt : ndarray of int64, shape (R, rows, 2)
        Per row, the number of its state terms (``[..., 0]``) and of all its terms (``[..., 1]``).
    src : ndarray of int64, shape (R, rows, n + m)
        Each term's source: the state terms' ``x`` index first, then the input terms' ``d`` index.
    coef : ndarray, shape (R, rows, n + m)
        Each term's coefficient.
    """
    M = np.asarray(M, dtype=float)
    N = np.asarray(N, dtype=float)
    R, rows, n = M.shape
    MN = np.concatenate([M, N], axis=2)
    nz = MN != 0.0
    cnt = np.stack([nz[:, :, :n].sum(axis=2), nz.sum(axis=2)], axis=2).astype(np.int64)
    order = np.argsort(~nz, axis=2, kind="stable")          # the non-zero columns first, in column order
    src = np.where(order < n, order, order - n).astype(np.int64)
    coef = np.ascontiguousarray(np.take_along_axis(MN, order, axis=2))
    return cnt, np.ascontiguousarray(src), coef


@inline_kernel
def affine(cnt, src, coef, x, d, out, r):
    """``out[r] = M x[r] + N d[r]`` of model ``r`` (:func:`affine_terms`), row by row, left to right.

    ``x``: (R, n), ``d``: (R, m), ``out``: (R, rows), row ``r`` written (must not be ``x`` or ``d``);
    one model: arrays with a leading axis of one and ``r = 0``.  A row without terms is ``0.0``.  The
    state terms and the input terms are two loops (no test of a term's source per term).
    """
    for i in range(cnt.shape[1]):
        t_x = cnt[r, i, 0]
        t_n = cnt[r, i, 1]
        if t_n == 0:
            out[r, i] = 0.0
            continue
        if t_x > 0:
            acc = coef[r, i, 0] * x[r, src[r, i, 0]]
            for t in range(1, t_x):
                acc = acc + coef[r, i, t] * x[r, src[r, i, t]]
            for t in range(t_x, t_n):
                acc = acc + coef[r, i, t] * d[r, src[r, i, t]]
        else:
            acc = coef[r, i, 0] * d[r, src[r, i, 0]]
            for t in range(1, t_n):
                acc = acc + coef[r, i, t] * d[r, src[r, i, t]]
        out[r, i] = acc


@inline_kernel
def linear_step(step_cnt, step_src, step_coef, out_cnt, out_src, out_coef, x, d, x_next, y, r):
    """One step of plant ``r``: ``x_next = Ad x + Bd d``, then ``y = C x_next + D d``.

    Parameters (R plants along the leading axis; one plant: R = 1, r = 0)
    ----------
    step_cnt, step_src, step_coef : ndarray
        :func:`affine_terms` of ``Ad, Bd`` (the discrete state and input matrices).
    out_cnt, out_src, out_coef : ndarray
        :func:`affine_terms` of ``C, D`` (the output matrices).
    x : ndarray, shape (R, n)
        State at ``t_k`` (model units).
    d : ndarray, shape (R, m)
        Input held over ``[t_k, t_{k+1}]`` (the actuator positions ``d[k+1]``).
    x_next, y : ndarray, shapes (R, n), (R, q)
        Row ``r`` written: state and outputs at ``t_{k+1}``.
    r : int
    """
    affine(step_cnt, step_src, step_coef, x, d, x_next, r)
    affine(out_cnt, out_src, out_coef, x_next, d, y, r)


@kernel
def linear_output(out_cnt, out_src, out_coef, x, d, y, r):
    """``y[r] = C x[r] + D d[r]`` (the outputs of a state, e.g. at reset with ``d = 0``)."""
    affine(out_cnt, out_src, out_coef, x, d, y, r)
